"""CLIP set-up: a checkpoint loads into a model built without random init, and the label embeddings are
cached beside the landmark table (keyed by model, weights, vocabulary and prompt)."""

from __future__ import annotations

import numpy as np
import pytest
import test_landmarks_clip as base

from syfis.errors import DataError
from syfis.landmarks import detect, label_cache
from syfis.landmarks.clip_model import load, resolve, skipped_random_init

torch = pytest.importorskip("torch")
open_clip = pytest.importorskip("open_clip")
# The tiny random open_clip model (saved as a local checkpoint) and the generated views of those tests.
tiny_model, generated_views = base.tiny_model, base.generated_views
VOCAB, clip, gen_keys = base.VOCAB, base.clip, base.gen_keys


def test_skipped_init_leaves_tensors_alone_and_restores_torch():
    before = torch.nn.init.normal_
    t = torch.full((3,), 7.0)
    with skipped_random_init():
        assert torch.nn.init.normal_(t, std=1.0) is t and t.tolist() == [7.0, 7.0, 7.0]
        assert torch.nn.Linear(2, 2) is not None  # constructors still run
    assert torch.nn.init.normal_ is before
    torch.nn.init.normal_(t)
    assert t.tolist() != [7.0, 7.0, 7.0]


def test_a_checkpoint_loads_into_the_uninitialised_model_exactly(tiny_model):
    config, checkpoint = tiny_model
    model, _, _ = load(resolve(str(config), str(checkpoint)), "cpu")
    saved = torch.load(checkpoint, weights_only=True)
    mine = model.state_dict()
    assert set(mine) == set(saved)
    for name, value in saved.items():
        assert torch.equal(mine[name], value), name
    # The non-persistent attention mask is computed, not loaded: causal (−inf above the diagonal).
    mask = model.attn_mask
    assert torch.isinf(mask.triu(1)[0, 1]) and mask.tril().abs().sum() == 0


def test_a_checkpoint_missing_a_parameter_is_refused(tiny_model, tmp_path):
    config, checkpoint = tiny_model
    state = torch.load(checkpoint, weights_only=True)
    state.pop("logit_scale")
    partial = tmp_path / "partial.pt"
    torch.save(state, partial)
    with pytest.raises(DataError, match="partial.pt.*cannot load this checkpoint"):
        load(resolve(str(config), str(partial)), "cpu")


def test_label_embeddings_are_cached_beside_the_table_and_reused(tiny_model, generated_views, tmp_path,
                                                                monkeypatch):
    table = tmp_path / "landmarks" / "clip.parquet"
    first = clip(tiny_model, views=generated_views)
    cold, _ = detect(gen_keys(("v1",)), first, table, workers=0, progress=False)
    files = sorted(label_cache.cache_dir(table).glob("*.npz"))
    assert len(files) == 1
    with np.load(files[0]) as f:
        assert np.allclose(f["embeddings"], first.embed_vocabulary().numpy())
        assert f["embeddings"].shape == (len(VOCAB), 32)

    # A new detector (a later run, more views into the same table) reads them: the text tower never runs.
    second = clip(tiny_model, views=generated_views)
    monkeypatch.setattr(type(second), "embed_vocabulary", lambda self, batch=256: pytest.fail("re-encoded"))
    warm, counts = detect(gen_keys(), second, table, workers=0, progress=False)
    assert counts["computed"] == 36 and torch.equal(second.text, first.text)
    monkeypatch.undo()
    # ... and labels exactly as computing them afresh does (a table without a cache: another name).
    fresh, _ = detect(gen_keys(("v2",)), clip(tiny_model, views=generated_views), tmp_path / "fresh.parquet",
                      workers=0, progress=False)
    for key in fresh.rows:
        assert warm.lookup(*key) == fresh.lookup(*key)
    assert cold.keys() == gen_keys(("v1",))

    # Another prompt is another key (its own file); a damaged file is recomputed and rewritten.
    other = clip(tiny_model, views=generated_views, prompt="a {label} in a house")
    detect(gen_keys(("v1",))[:2], other, tmp_path / "landmarks" / "other.parquet", workers=0, progress=False)
    files = sorted(label_cache.cache_dir(tmp_path / "landmarks" / "other.parquet").glob("*.npz"))
    assert len(files) == 1
    files[0].write_bytes(b"not an npz")
    again = clip(tiny_model, views=generated_views, prompt="a {label} in a house")
    detect(gen_keys(("v1",))[2:4], again, tmp_path / "landmarks" / "other.parquet", workers=0,
           progress=False)
    assert torch.allclose(again.text, other.text)
    with np.load(files[0]) as f:
        assert f["embeddings"].shape == (len(VOCAB), 32)


def test_a_cache_file_of_another_key_is_not_trusted(tmp_path):
    key = {"model": "m", "model_config": "c", "weights": "w", "vocabulary": "v", "prompt": "p {label}"}
    path = label_cache.cache_path(tmp_path / "t.parquet", key)
    label_cache.write(path, key, np.ones((3, 4), dtype=np.float32))
    assert label_cache.read(path, key, 3).tolist() == [[1.0] * 4] * 3
    assert label_cache.read(path, key, 2) is None  # another vocabulary size
    assert label_cache.read(path, {**key, "weights": "x"}, 3) is None  # a copied file of another key
    assert label_cache.cache_path(tmp_path / "t.parquet", {**key, "prompt": "q {label}"}) != path


def test_a_table_read_for_some_views_holds_exactly_their_rows(tmp_path):
    """What a build does with an all-views table: only the views it looks up become Python rows."""
    from syfis.landmarks.table import LandmarkTable, write_part

    rows = {("s1", "a", 0): (("door",), (0.5,)), ("s1", "a", 1): (("bed", "rug"), (0.25, 0.125)),
            ("s1", "b", 0): ((), ()), ("s2", "a", 0): (("sofa",), (0.75,))}
    path = tmp_path / "t.parquet"
    write_part(path, {"detector": "test"}, rows)  # a pending part: read like the main file
    wanted = [("s1", "a", 1), ("s2", "a", 0), ("s1", "b", 0), ("s9", "x", 3)]
    table = LandmarkTable.read(path, only=wanted)
    assert sorted(table.rows) == sorted(wanted[:3])
    assert all(table.lookup(*v) == rows[v] for v in wanted[:3]) and table.lookup("s9", "x", 3) is None
    assert len(LandmarkTable.read(path)) == 4 and len(LandmarkTable.read(path, only=[])) == 0
