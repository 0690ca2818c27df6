"""The clip detector on a tiny random open_clip model loaded from a local checkpoint (no network)."""

from __future__ import annotations

import hashlib
import json
import re

import numpy as np
import pytest

from syfis.errors import DataError, SyfisError
from syfis.landmarks import LandmarkTable, detect, make_detector
from syfis.landmarks.table import parts_dir

torch = pytest.importorskip("torch")
open_clip = pytest.importorskip("open_clip")

VOCAB = ["door", "stairs,staircase,stairway", "bed", "kitchen", "sofa,couch", "table", "window", "rug",
         "painting", "toilet", "sink", "mirror"]
TINY = {"embed_dim": 32,
        "vision_cfg": {"image_size": 32, "layers": 1, "width": 32, "head_width": 16, "patch_size": 8},
        "text_cfg": {"context_length": 16, "vocab_size": 49408, "width": 32, "heads": 2, "layers": 1}}
REAL_SCAN, REAL_VP = "17DRP5sb8fy", "10c252c90fa24ef3b698c6f54d984c5c"


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory):
    """(config json path, checkpoint path) of a random tiny ViT CLIP, saved like a user's checkpoint."""
    folder = tmp_path_factory.mktemp("tiny_clip")
    config = folder / "syfis-test-tiny.json"
    config.write_text(json.dumps(TINY))
    open_clip.add_model_config(config)
    torch.manual_seed(123)
    model = open_clip.create_model("syfis-test-tiny")
    checkpoint = folder / "tiny.pt"
    torch.save(model.state_dict(), checkpoint)
    return config, checkpoint


@pytest.fixture(scope="session")
def generated_views(tmp_path_factory):
    """Two viewpoints of coloured 64×48 images (PNG and JPEG, one under ``<vp>_rgb``)."""
    from PIL import Image

    root = tmp_path_factory.mktemp("views")
    rng = np.random.default_rng(0)
    for _vp, folder, suffix in (("v1", "v1", ".png"), ("v2", "v2_rgb", ".jpg")):
        (root / "sx" / folder).mkdir(parents=True)
        for ix in range(36):
            pixels = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
            Image.fromarray(pixels).save(root / "sx" / folder / f"{ix}{suffix}")
    return root


def clip(tiny_model, **options):
    config, checkpoint = tiny_model
    options.setdefault("vocab", VOCAB)
    return make_detector("clip", model=str(config), pretrained=str(checkpoint), device="cpu", **options)


def gen_keys(vps=("v1", "v2")):
    return [("sx", vp, ix) for vp in vps for ix in range(36)]


def test_real_views_through_the_checkpoint_path_match_a_direct_computation(tiny_model, shared_data, tmp_path):
    views_dir = shared_data / "mp3d_views" / "views36"
    det = clip(tiny_model, views=views_dir)
    keys = [(REAL_SCAN, REAL_VP, ix) for ix in range(36)]
    table, counts = detect(keys, det, tmp_path / "t.parquet", batch_size=16, workers=1, progress=False)
    assert counts["computed"] == 36 and len(table) == 36
    assert table.detector_id["weights"] == "sha256:" + hashlib.sha256(tiny_model[1].read_bytes()).hexdigest()
    assert table.detector_id["model"] == "syfis-test-tiny" and table.detector_id["k"] == 5
    for key in keys:
        labels, scores = table.lookup(*key)
        assert len(labels) == 5 == len(set(labels))
        assert set(labels) <= {line.split(",")[0] for line in VOCAB}
        assert all(0.0 <= s <= 1.0 for s in scores) and sum(scores) <= 1.0 + 1e-5
        assert list(scores) == sorted(scores, reverse=True)

    # Independently: open_clip's own entry points, the paper's formula, the synonym mean, for view 14.
    from PIL import Image

    model, _, preprocess = open_clip.create_model_and_transforms("syfis-test-tiny",
                                                                 pretrained=str(tiny_model[1]))
    tokenizer = open_clip.get_tokenizer("syfis-test-tiny")
    model.eval()
    with torch.no_grad():
        image = preprocess(Image.open(views_dir / REAL_SCAN / f"{REAL_VP}_rgb" / "14.jpg").convert("RGB"))
        b = model.encode_image(image[None]).float()
        b = b / b.norm(dim=-1, keepdim=True)
        rows = []
        for line in VOCAB:
            t = model.encode_text(tokenizer([f"a photo of a {n}" for n in line.split(",")])).float()
            t = (t / t.norm(dim=-1, keepdim=True)).mean(0)
            rows.append(t / t.norm())
        p = torch.softmax((b @ torch.stack(rows).T)[0] / 0.01, dim=0)
    top = torch.topk(p, 5)
    labels, scores = table.lookup(REAL_SCAN, REAL_VP, 14)
    assert labels == tuple(VOCAB[i].split(",")[0] for i in top.indices.tolist())
    assert scores == pytest.approx(top.values.tolist(), abs=1e-5)


def test_a_view_gets_the_same_result_alone_and_in_a_batch(tiny_model, generated_views, tmp_path):
    det = clip(tiny_model, views=generated_views)
    alone, _ = detect([("sx", "v2", 7)], det, tmp_path / "alone.parquet", batch_size=1, workers=0,
                      progress=False)
    batch, _ = detect(gen_keys(), det, tmp_path / "batch.parquet", batch_size=24, workers=0, progress=False)
    a, b = alone.lookup("sx", "v2", 7), batch.lookup("sx", "v2", 7)
    assert a[0] == b[0] and a[1] == pytest.approx(b[1], abs=1e-5)


def test_cache_is_reused_and_an_interrupted_run_resumes(tiny_model, generated_views, tmp_path, monkeypatch):
    det = clip(tiny_model, views=generated_views)
    full, _ = detect(gen_keys(), det, tmp_path / "full.parquet", batch_size=8, workers=0, progress=False)

    path = tmp_path / "t.parquet"
    real_run = det.run
    calls = {"n": 0}

    def interrupted(views, **kw):
        for chunk in real_run(views, **kw):
            calls["n"] += 1
            if calls["n"] == 3:
                raise KeyboardInterrupt
            yield chunk

    monkeypatch.setattr(det, "run", interrupted)
    with pytest.raises(KeyboardInterrupt):
        detect(gen_keys(), det, path, batch_size=8, workers=0, progress=False, chunk_views=8)
    assert not path.exists() and len(list(parts_dir(path).glob("*.parquet"))) == 2
    assert len(LandmarkTable.read(path)) == 16  # the two finished batches survived
    monkeypatch.setattr(det, "run", real_run)
    table, counts = detect(gen_keys(), det, path, batch_size=8, workers=0, progress=False)
    assert (counts["cached"], counts["computed"]) == (16, 72 - 16)
    _, again = detect(gen_keys(), det, path, batch_size=8, workers=0, progress=False)
    assert (again["cached"], again["computed"]) == (72, 0)
    assert table.keys() == full.keys()
    for key in full.rows:
        assert table.lookup(*key)[0] == full.lookup(*key)[0]


def test_changed_settings_refuse_the_old_table(tiny_model, generated_views, tmp_path):
    path = tmp_path / "t.parquet"
    detect(gen_keys(("v1",))[:4], clip(tiny_model, views=generated_views), path, workers=0, progress=False)
    with pytest.raises(DataError, match="different detector: tau 0.01 there, 0.05 here"):
        detect(gen_keys(("v1",))[:4], clip(tiny_model, views=generated_views, tau=0.05), path, workers=0,
               progress=False)


def test_missing_and_corrupt_images_are_counted_named_and_retried(tiny_model, generated_views, tmp_path):
    import shutil

    views = tmp_path / "views"
    shutil.copytree(generated_views / "sx" / "v1", views / "sx" / "v1")
    (views / "sx" / "v1" / "3.png").unlink()
    (views / "sx" / "v1" / "4.png").write_bytes(b"not a png at all")
    table, counts = detect(gen_keys(("v1",))[:6], clip(tiny_model, views=views), tmp_path / "t.parquet",
                           batch_size=4, workers=0, progress=False)
    assert (counts["computed"], counts["missing image"], counts["corrupt image"]) == (4, 1, 1)
    assert "sx/v1/3" in counts.examples["missing image"][0]
    assert "4.png" in counts.examples["corrupt image"][0]
    assert table.lookup("sx", "v1", 3) is None and table.lookup("sx", "v1", 4) is None
    assert table.lookup("sx", "v1", 5) is not None


def test_embeddings_written_then_used_as_input_give_the_same_table(tiny_model, generated_views, tmp_path):
    import h5py

    emb = tmp_path / "emb.h5"
    keys = gen_keys(("v1",))[:10]
    from_images, _ = detect(keys, clip(tiny_model, views=generated_views, write_embeddings=emb),
                            tmp_path / "a.parquet", batch_size=4, workers=0, progress=False)
    with h5py.File(emb) as f:
        block = np.asarray(f["sx_v1"])
        assert block.shape == (36, 32) and f.attrs["model"] == "syfis-test-tiny"
    assert not np.isnan(block[:10]).any() and np.isnan(block[10:]).all()
    from_embeddings, counts = detect(keys + [("sx", "v2", 0)], clip(tiny_model, image_embeddings=emb),
                                     tmp_path / "b.parquet", batch_size=4, progress=False)
    assert counts["missing embedding"] == 1
    for key in keys:
        assert from_embeddings.lookup(*key)[0] == from_images.lookup(*key)[0]
        assert from_embeddings.lookup(*key)[1] == pytest.approx(from_images.lookup(*key)[1], abs=1e-6)
    # A cached table still gets the embeddings it lacks written out.
    _, again = detect(gen_keys(("v1",))[:12], clip(tiny_model, views=generated_views, write_embeddings=emb),
                      tmp_path / "a.parquet", batch_size=4, workers=0, progress=False)
    with h5py.File(emb) as f:
        assert not np.isnan(np.asarray(f["sx_v1"])[:12]).any()


def test_embeddings_of_the_wrong_width_are_refused(tiny_model, tmp_path):
    import h5py

    emb = tmp_path / "wrong.h5"
    with h5py.File(emb, "w") as f:
        f["sx_v1"] = np.zeros((36, 512), np.float32)
    with pytest.raises(DataError, match=r"512-wide vectors, but syfis-test-tiny has embed width 32"):
        detect([("sx", "v1", 0)], clip(tiny_model, image_embeddings=emb), tmp_path / "t.parquet",
               progress=False)


def test_unknown_model_lists_close_names():
    with pytest.raises(SyfisError, match="ViT-B-32"):
        make_detector("clip", model="ViT-B-33", pretrained="openai", vocab=VOCAB, views=".")


def test_unknown_tag_lists_the_model_tags():
    with pytest.raises(SyfisError, match="openai"):
        make_detector("clip", model="ViT-B-32", pretrained="openia", vocab=VOCAB, views=".")


def test_unreadable_checkpoint_is_a_data_error(tiny_model, generated_views, tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00garbage")
    det = make_detector("clip", model=str(tiny_model[0]), pretrained=str(bad), vocab=VOCAB,
                        views=generated_views, device="cpu")
    with pytest.raises(DataError, match="bad.pt.*cannot load this checkpoint"):
        detect([("sx", "v1", 0)], det, tmp_path / "t.parquet", progress=False)
    with pytest.raises(DataError, match="checkpoint file not found"):
        make_detector("clip", model=str(tiny_model[0]), pretrained=str(tmp_path / "nope.pt"), vocab=VOCAB,
                      views=generated_views)


def test_empty_vocabulary_is_an_error(tiny_model, generated_views, tmp_path):
    empty = tmp_path / "empty.txt"
    empty.write_text("# only a comment\n\n")
    with pytest.raises(DataError, match="empty.txt.*vocabulary is empty"):
        clip(tiny_model, views=generated_views, vocab=empty)


def test_prompt_without_placeholder_is_an_error(tiny_model, generated_views):
    with pytest.raises(DataError, match="no \\{label\\} placeholder"):
        clip(tiny_model, views=generated_views, prompt="a photo")



def _rank_main(rank: int, port: int, config: str, checkpoint: str, views: str, table: str) -> None:
    """One torchrun-style rank: the environment torchrun sets, then the same code the CLI runs."""
    import os

    import torch.distributed as dist

    from syfis.landmarks.distributed import dist_context

    # A forked child must not enter the OpenMP pool its parent already started (it would hang).
    torch.set_num_threads(1)
    os.environ.update({"RANK": str(rank), "LOCAL_RANK": str(rank), "WORLD_SIZE": "2",
                       "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port)})
    try:
        ctx = dist_context("cpu")
        det = make_detector("clip", model=config, pretrained=checkpoint, vocab=VOCAB, views=views,
                            device="cpu")
        _, counts = detect(gen_keys(), det, table, batch_size=8, workers=0, progress=False, ctx=ctx)
        assert counts["computed"] == 72, dict(counts)  # rank counts are gathered: both see the total
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()


def test_two_gloo_ranks_write_the_single_process_table(tiny_model, generated_views, tmp_path):
    import socket

    import torch.multiprocessing as mp

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    table = tmp_path / "dist.parquet"
    # fork: the ranks reuse this process's imports, which keeps the test fast.
    mp.start_processes(_rank_main, args=(port, str(tiny_model[0]), str(tiny_model[1]), str(generated_views),
                                         str(table)), nprocs=2, start_method="fork")
    assert not parts_dir(table).exists()  # rank 0 merged the parts of both ranks

    single, _ = detect(gen_keys(), clip(tiny_model, views=generated_views), tmp_path / "single.parquet",
                       batch_size=8, workers=0, progress=False)
    merged = LandmarkTable.read(table)
    assert merged.detector_id == single.detector_id
    assert merged.keys() == single.keys() and len(merged) == 72
    for key in single.rows:
        assert merged.lookup(*key)[0] == single.lookup(*key)[0]
        assert merged.lookup(*key)[1] == pytest.approx(single.lookup(*key)[1], abs=1e-6)


def test_cli_on_sample_world_images(tiny_model, sample_world_full, tmp_path):
    from conftest import run_cli

    vocab = tmp_path / "vocab.txt"
    vocab.write_text("\n".join(VOCAB) + "\n")
    table, emb = tmp_path / "clip.parquet", tmp_path / "emb.h5"
    args = ["landmarks", "--data-dir", sample_world_full.root, "--split", "val_seen", "--detector", "clip",
            "--clip-model", tiny_model[0], "--clip-pretrained", tiny_model[1], "--vocab", vocab,
            "--table", table, "--write-embeddings", emb, "--workers", "0", "--device", "cpu", "--no-progress"]
    result = run_cli(*args)
    assert result.exit_code == 0, result.output
    landmarks = LandmarkTable.read(table)
    assert len(landmarks) > 0 and "computed now" in result.output and emb.is_file()
    for labels, scores in landmarks.rows.values():
        assert len(labels) == 5 and list(scores) == sorted(scores, reverse=True)
    again = run_cli(*args)
    assert again.exit_code == 0
    assert re.search(rf"already cached\W+{len(landmarks)}\b", again.output)
    assert re.search(r"computed now\W+0\b", again.output)

    bad = run_cli(*args, "--clip-model", "ViT-B-33")  # the last value of an option wins
    assert bad.exit_code == 1 and "unknown open_clip model 'ViT-B-33'" in bad.output


def test_with_every_view_in_the_table_neither_open_clip_nor_torch_is_imported(tiny_model, generated_views,
                                                                              tmp_path):
    # A build from a filled CLIP table used to import torch, torchvision and open_clip only to compute the
    # detector id (~6 s, 1.3 GB in the process its shard workers fork from): the id comes from the cache
    # beside the table (syfis.landmarks.spec_cache) after the first run, the checkpoint hashed each time.
    import json
    import subprocess
    import sys

    config, checkpoint = tiny_model
    table = tmp_path / "t.parquet"
    keys = gen_keys()
    first, _ = detect(keys, clip(tiny_model, views=generated_views, table=table), table, workers=1,
                      progress=False)
    code = (
        "import json, sys\n"
        "from syfis.landmarks import detect, make_detector\n"
        f"det = make_detector('clip', model={str(config)!r}, pretrained={str(checkpoint)!r},\n"
        f"                    vocab={VOCAB!r}, views={str(generated_views)!r}, device='cpu',\n"
        f"                    table={str(table)!r})\n"
        f"found, counts = detect({keys!r}, det, {str(table)!r}, workers=1, progress=False)\n"
        "assert 'torch' not in sys.modules and 'open_clip' not in sys.modules, 'imported'\n"
        "print(json.dumps([found.detector_id, dict(counts)]))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    detector_id, counts = json.loads(done.stdout.strip().splitlines()[-1])
    assert detector_id == first.detector_id  # the same id as resolved by open_clip
    assert counts == {"needed": len(keys), "cached": len(keys), "computed": 0}


def test_the_spec_cache_misses_on_another_config_file_or_tag_and_ignores_damage(tiny_model, tmp_path):
    from syfis.landmarks import clip_model, spec_cache

    config, checkpoint = tiny_model
    table = tmp_path / "t.parquet"
    assert clip_model.cached_spec(str(config), str(checkpoint), table) is None
    spec = clip_model.resolve(str(config), str(checkpoint))
    clip_model.remember_spec(str(config), str(checkpoint), table, spec)
    key = spec_cache.key_of(str(config), "file")
    assert spec_cache.read(table, key) == {"name": spec.name, "config_digest": spec.config_digest,
                                            "weights_id": ""}  # a checkpoint's id is never cached
    assert clip_model.cached_spec(str(config), str(checkpoint), table) == spec
    edited = tmp_path / "syfis-test-tiny.json"
    edited.write_text(config.read_text().replace("}", ', "custom_text": false}', 1))
    assert spec_cache.key_of(str(edited), "file") != key  # another file content, another entry
    assert spec_cache.key_of(str(config), "tag:openai") != key
    spec_cache.path_of(table, key).write_text("{not json")
    assert spec_cache.read(table, key) is None
    assert clip_model.cached_spec(str(config), str(checkpoint), table) is None
