"""Per-view feature readers: HDF5 and R2R TSV on generated files, slicing, workers, bad files."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from syfis.errors import DataError
from syfis.features.stores import (
    HDF5Features,
    TSVFeatures,
    open_features,
    view_angle_feature,
    write_hdf5_features,
    write_tsv_features,
)


def _features(dim: int = 8, n: int = 3) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    return {f"scan{i}_vp{i:02d}abc": rng.normal(size=(36, dim)).astype(np.float32) for i in range(n)}


@pytest.fixture(params=["h5", "tsv"])
def feature_file(request, tmp_path):
    feats = _features()
    path = tmp_path / f"feats.{request.param}"
    (write_hdf5_features if request.param == "h5" else write_tsv_features)(path, feats)
    return path, feats


def test_reader_returns_exact_values_and_keys(feature_file):
    path, feats = feature_file
    store = open_features(path)
    assert isinstance(store, HDF5Features if path.suffix == ".h5" else TSVFeatures)
    assert store.dim == store.file_dim == 8
    assert sorted(store.keys()) == sorted(feats) and len(store) == 3
    for key, value in feats.items():
        got = store[key]
        assert got.dtype == np.float32 and got.shape == (36, 8)
        np.testing.assert_array_equal(got, value)
    assert store.has("scan1", "vp01abc") and "scan9_vp" not in store
    with pytest.raises(KeyError, match="scan9_vp"):
        store["scan9_vp"]


def test_reader_slices_the_first_d_values(feature_file):
    path, feats = feature_file
    store = open_features(path, dim=5)
    np.testing.assert_array_equal(store["scan0_vp00abc"], feats["scan0_vp00abc"][:, :5])
    with pytest.raises(DataError, match="requested feature dimension 9"):
        open_features(path, dim=9)


def test_r2r_tsv_with_header_and_file_written_by_hand(tmp_path):
    import base64

    values = np.arange(36 * 4, dtype=np.float32).reshape(36, 4)
    encoded = base64.b64encode(values.tobytes()).decode()
    path = tmp_path / "ResNet.tsv"
    path.write_text("scanId\tviewpointId\timage_w\timage_h\tvfov\tfeatures\n"
                    f"S1\tV1\t640\t480\t60\t{encoded}\n")
    store = open_features(path)
    assert store.file_dim == 4
    np.testing.assert_array_equal(store.get("S1", "V1"), values)


def test_store_pickles_without_handles_and_reads_in_dataloader_workers(feature_file):
    import torch
    from torch.utils.data import DataLoader

    path, feats = feature_file
    store = open_features(path)
    store["scan0_vp00abc"]  # opens a handle in this process
    clone = pickle.loads(pickle.dumps(store))
    np.testing.assert_array_equal(clone["scan2_vp02abc"], feats["scan2_vp02abc"])
    keys = sorted(feats)

    class KeyData(torch.utils.data.Dataset):
        def __len__(self):
            return len(keys)

        def __getitem__(self, i):
            return torch.from_numpy(store[keys[i]])

    got = list(DataLoader(KeyData(), batch_size=None, num_workers=2))
    for key, tensor in zip(keys, got, strict=True):
        np.testing.assert_array_equal(tensor.numpy(), feats[key])


def test_bad_feature_files_are_clear_errors(tmp_path):
    with pytest.raises(DataError, match="feature file not found"):
        open_features(tmp_path / "nope.h5")
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"\x00\x01 nothing")
    with pytest.raises(DataError, match="neither HDF5 nor tab-separated"):
        open_features(junk)
    short = tmp_path / "short.tsv"
    short.write_text("S1\tV1\t640\n")
    with pytest.raises(DataError, match=r"line 1.*3 tab-separated fields"):
        open_features(short)
    import h5py

    wrong = tmp_path / "wrong.h5"
    with h5py.File(wrong, "w") as f:
        f.create_dataset("S_V", data=np.zeros((12, 4), dtype=np.float32))
    with pytest.raises(DataError, match=r"shape \(12, 4\), expected \(36, D\)"):
        open_features(wrong)


def test_view_angle_feature_is_relative_to_the_agent():
    # agent looks along view 14 (60°); view 12 is 60° to its left, one row up is +30° elevation
    feat = view_angle_feature(24, 14)
    assert feat.shape == (128,)
    expected = [math.sin(math.radians(-60)), math.cos(math.radians(-60)), math.sin(math.radians(30)),
                math.cos(math.radians(30))]
    np.testing.assert_allclose(feat[:4], expected, atol=1e-6)
    np.testing.assert_allclose(feat[4:8], expected, atol=1e-6)
    # wrap-around: view 0 (heading 0) seen from view 23 (330°) is 30° to the right
    np.testing.assert_allclose(view_angle_feature(0, 23)[:2], [0.5, math.cos(math.radians(30))], atol=1e-6)


def test_view_angle_table_matches_the_function():
    from syfis.features.stores import view_angle_table

    table = view_angle_table()
    assert table.shape == (36, 36, 128) and not table.flags.writeable
    for agent, view in [(0, 0), (14, 24), (23, 0), (35, 7)]:
        np.testing.assert_array_equal(table[agent, view], view_angle_feature(view, agent))


def test_hdf5_attributes_are_the_provenance_and_a_tsv_has_none(tmp_path):
    import h5py

    feats = _features()
    h5, tsv = tmp_path / "f.h5", tmp_path / "f.tsv"
    write_hdf5_features(h5, feats)
    write_tsv_features(tsv, feats)
    with h5py.File(h5, "a") as f:
        f.attrs.update({"model": "ViT-B-32", "weights": b"openai", "embed_dim": 8})
    assert open_features(h5).provenance == {"model": "ViT-B-32", "weights": "openai", "embed_dim": "8"}
    assert open_features(tsv).provenance == {}
