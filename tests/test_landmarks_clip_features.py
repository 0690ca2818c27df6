"""CLIP landmarks from precomputed view vectors (TSV, HDF5, joint or pre-projection) equal the image path.

A tiny random open_clip ViT whose embed width (24) differs from its visual width (48) labels the sample
world's rendered views from the images; its vectors of the same views, computed here with open_clip's own
entry points, are written in each layout a public release uses and read back through
``syfis landmarks --image-embeddings``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from syfis.errors import DataError, SyfisError
from syfis.features.stores import write_hdf5_features, write_tsv_features
from syfis.landmarks import LandmarkTable, make_detector

torch = pytest.importorskip("torch")
open_clip = pytest.importorskip("open_clip")

VOCAB = ["door", "stairs,staircase", "bed", "kitchen", "sofa,couch", "table", "window", "rug", "painting",
         "sink", "mirror", "plant"]
TINY_PROJ = {"embed_dim": 24,
             "vision_cfg": {"image_size": 32, "layers": 1, "width": 48, "head_width": 16, "patch_size": 8},
             "text_cfg": {"context_length": 16, "vocab_size": 49408, "width": 32, "heads": 2, "layers": 1}}
NAME = "syfis-test-tiny-proj"


@pytest.fixture(scope="module")
def tiny_proj(tmp_path_factory):
    """(config json, checkpoint) of a random tiny ViT CLIP with a real projection (48 → 24)."""
    folder = tmp_path_factory.mktemp("tiny_proj")
    config = folder / f"{NAME}.json"
    config.write_text(json.dumps(TINY_PROJ))
    open_clip.add_model_config(config)
    torch.manual_seed(7)
    model = open_clip.create_model(NAME)
    with torch.no_grad():  # a non-trivial ln_post, so applying it or not makes a difference
        model.visual.ln_post.weight.uniform_(0.5, 1.5)
        model.visual.ln_post.bias.uniform_(-0.3, 0.3)
    checkpoint = folder / "tiny_proj.pt"
    torch.save(model.state_dict(), checkpoint)
    return config, checkpoint


@pytest.fixture(scope="module")
def image_run(tiny_proj, sample_world_full, tmp_path_factory):
    """The image-path table of val_seen, and the three vectors of every view of its viewpoints."""
    from conftest import run_cli
    from PIL import Image

    tmp = tmp_path_factory.mktemp("image_run")
    vocab = tmp / "vocab.txt"
    vocab.write_text("\n".join(VOCAB) + "\n")
    table = tmp / "images.parquet"
    result = run_cli("landmarks", "--data-dir", sample_world_full.root, "--split", "val_seen", "--detector",
                     "clip", "--clip-model", tiny_proj[0], "--clip-pretrained", tiny_proj[1], "--vocab",
                     vocab, "--table", table, "--workers", "0", "--device", "cpu", "--no-progress")
    assert result.exit_code == 0, result.output
    landmarks = LandmarkTable.read(table)
    assert len(landmarks) > 50

    # Independently of syfis: open_clip's model, preprocess and encode_image, and a hook on ln_post.
    model, _, preprocess = open_clip.create_model_and_transforms(NAME, pretrained=str(tiny_proj[1]))
    model.eval()
    seen: dict[str, torch.Tensor] = {}
    model.visual.ln_post.register_forward_hook(
        lambda _m, inputs, output: seen.update(pre_ln=inputs[0][:, 0], pre_proj=output[:, 0]))
    views_dir = sample_world_full.root / "views"
    vectors: dict[str, dict[str, np.ndarray]] = {"joint": {}, "pre_ln": {}, "pre_proj": {}}
    for scan, vp in sorted({(s, v) for s, v, _ in landmarks.rows}):
        images = torch.stack([preprocess(Image.open(views_dir / scan / vp / f"{ix}.png").convert("RGB"))
                              for ix in range(36)])
        with torch.no_grad():
            joint = model.encode_image(images).float()
        vectors["joint"][f"{scan}_{vp}"] = joint.numpy()
        vectors["pre_ln"][f"{scan}_{vp}"] = seen["pre_ln"].float().numpy()
        vectors["pre_proj"][f"{scan}_{vp}"] = seen["pre_proj"].float().numpy()
    assert next(iter(vectors["pre_ln"].values())).shape == (36, 48)
    return {"table": landmarks, "vectors": vectors, "vocab": vocab, "tmp": tmp}


def _landmarks_from(path, tiny_proj, sample_world_full, run, *extra):
    from conftest import run_cli

    table = path.with_suffix(".parquet")
    result = run_cli("landmarks", "--data-dir", sample_world_full.root, "--split", "val_seen", "--detector",
                     "clip", "--clip-model", tiny_proj[0], "--clip-pretrained", tiny_proj[1], "--vocab",
                     run["vocab"], "--table", table, "--image-embeddings", path, "--device", "cpu",
                     "--no-progress", *extra)
    return result, table


@pytest.mark.parametrize("layout", ["joint.tsv", "joint.h5", "pre_ln.tsv", "pre_proj.h5"])
def test_feature_files_give_the_labels_and_scores_of_the_image_path(layout, tiny_proj, sample_world_full,
                                                                    image_run):
    kind, suffix = layout.split(".")
    path = image_run["tmp"] / f"{kind}_{suffix}.{suffix}"
    (write_tsv_features if suffix == "tsv" else write_hdf5_features)(path, image_run["vectors"][kind])
    result, table_path = _landmarks_from(path, tiny_proj, sample_world_full, image_run)
    assert result.exit_code == 0, result.output
    expected, got = image_run["table"], LandmarkTable.read(table_path)
    assert got.keys() == expected.keys()
    assert got.detector_id == expected.detector_id
    for key in expected.rows:
        labels, scores = got.lookup(*key)
        assert labels == expected.lookup(*key)[0], key
        assert scores == pytest.approx(expected.lookup(*key)[1], abs=1e-5)


@pytest.mark.parametrize(("kind", "stage"), [("joint", "joint"), ("pre_ln", "pre-ln-post"),
                                             ("pre_proj", "pre-proj")])
def test_auto_recognises_what_the_file_stores(kind, stage, tiny_proj, image_run, tmp_path):
    from syfis.landmarks.clip_features import ClipFeatureReader, open_clip_features

    path = tmp_path / "v.h5"
    write_hdf5_features(path, image_run["vectors"][kind])
    det = make_detector("clip", model=str(tiny_proj[0]), pretrained=str(tiny_proj[1]), vocab=VOCAB,
                        image_embeddings=path, device="cpu")
    det.load()
    store = open_clip_features(path, det.spec.name, det.spec.weights_id, explicit=True)
    reader = ClipFeatureReader(store, det.model, det.spec.name)
    assert reader.stage == stage
    key = sorted(image_run["vectors"]["joint"])[0]
    np.testing.assert_allclose(reader.block(*key.split("_", 1)), image_run["vectors"]["joint"][key],
                               atol=1e-5)


def test_a_file_of_the_wrong_width_gets_one_line_naming_widths_and_fix(tiny_proj, sample_world_full,
                                                                       image_run):
    path = image_run["tmp"] / "wrong.tsv"
    write_tsv_features(path, {k: np.zeros((36, 40), np.float32) for k in image_run["vectors"]["joint"]})
    result, _ = _landmarks_from(path, tiny_proj, sample_world_full, image_run)
    assert result.exit_code == 1
    message = result.output.strip()
    assert "40-wide vectors" in message and "embed width 24" in message and "visual width 48" in message
    assert "pass the --clip-model that made the file" in message
    assert len(" ".join(message.split()).splitlines()) == 1  # one line once the terminal wrapping is undone


def test_a_file_without_provenance_needs_the_model_named(sample_world_full, image_run):
    from conftest import run_cli

    path = image_run["tmp"] / "no_provenance.tsv"
    write_tsv_features(path, image_run["vectors"]["joint"])
    # No --clip-model/--clip-pretrained: the defaults would be a guess for a file that says nothing.
    result = run_cli("landmarks", "--data-dir", sample_world_full.root, "--split", "val_seen", "--detector",
                     "clip", "--vocab", image_run["vocab"], "--table", image_run["tmp"] / "np.parquet",
                     "--image-embeddings", path, "--device", "cpu", "--no-progress")
    assert result.exit_code == 1
    assert "does not say which CLIP model made it; pass --clip-model and --clip-pretrained explicitly" in \
        " ".join(result.output.split())


def test_a_file_recording_another_model_is_refused(tiny_proj, image_run, tmp_path):
    import h5py

    from syfis.landmarks import detect

    path = tmp_path / "other.h5"
    write_hdf5_features(path, image_run["vectors"]["joint"])
    with h5py.File(path, "a") as f:
        f.attrs.update({"model": "ViT-B-32", "weights": "openai"})
    det = make_detector("clip", model=str(tiny_proj[0]), pretrained=str(tiny_proj[1]), vocab=VOCAB,
                        image_embeddings=path, device="cpu")
    with pytest.raises(DataError, match="made with model 'ViT-B-32', but the detector uses "
                                        f"'{NAME}'"):
        detect([("x", "y", 0)], det, tmp_path / "t.parquet", progress=False)


def test_an_explicit_stage_must_fit_the_width(tiny_proj, image_run, tmp_path):
    from syfis.landmarks import detect

    path = tmp_path / "joint.h5"
    write_hdf5_features(path, image_run["vectors"]["joint"])
    det = make_detector("clip", model=str(tiny_proj[0]), pretrained=str(tiny_proj[1]), vocab=VOCAB,
                        image_embeddings=path, device="cpu", feature_stage="pre-proj")
    with pytest.raises(DataError, match="--feature-stage pre-proj needs 48-wide vectors for "
                                        f"{NAME}, the file holds 24-wide ones"):
        detect([("x", "y", 0)], det, tmp_path / "t.parquet", progress=False)
    with pytest.raises(SyfisError, match="--feature-stage 'post': expected one of auto, joint, pre-ln-post"):
        make_detector("clip", model=str(tiny_proj[0]), pretrained=str(tiny_proj[1]), vocab=VOCAB,
                      image_embeddings=path, feature_stage="post")
