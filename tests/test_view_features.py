"""`syfis features` (issue 20 item 16): view images -> the HDF5 / R2R TSV files --features and
--image-embeddings read, with a tiny random open_clip model and torchvision's ResNet-152 (random weights),
through real processes; resume, and two ranks under torchrun."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from conftest import REPO
from test_landmarks_clip import VOCAB, tiny_model  # noqa: F401 (a fixture)

from syfis.encode.images import clip_encoder, make_features
from syfis.errors import DataError
from syfis.features.stores import open_features
from syfis.landmarks import detect, make_detector

open_clip = pytest.importorskip("open_clip")
torch.set_num_threads(1)


def syfis(*args, torchrun: int = 0, timeout: int = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO), "COLUMNS": "200"}
    launcher = ([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node",
                 str(torchrun)] if torchrun else [sys.executable])
    return subprocess.run([*launcher, "-m", "syfis.cli.app", *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=timeout, cwd=REPO)


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    """Two scans: sa with viewpoints p1, p2 (PNG), sb with q1 (JPEG, under ``q1_rgb``); 32×24 images;
    sa/p2 view 5 is missing."""
    from PIL import Image

    root = tmp_path_factory.mktemp("views")
    rng = np.random.default_rng(3)
    for scan, folder, suffix in (("sa", "p1", ".png"), ("sa", "p2", ".png"), ("sb", "q1_rgb", ".jpg")):
        (root / scan / folder).mkdir(parents=True)
        for ix in range(36):
            if (scan, folder, ix) == ("sa", "p2", 5):
                continue
            Image.fromarray(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)).save(
                root / scan / folder / f"{ix}{suffix}")
    return root


def _direct_clip(tiny_model, image: Path, pre_proj: bool = False) -> np.ndarray:  # noqa: F811
    from PIL import Image

    model, _, preprocess = open_clip.create_model_and_transforms("syfis-test-tiny",
                                                                 pretrained=str(tiny_model[1]))
    model.eval()
    if pre_proj:
        model.visual.proj = None
    with torch.no_grad():
        return model.encode_image(preprocess(Image.open(image).convert("RGB"))[None]).numpy()[0]


def test_clip_features_match_the_model_and_feed_the_detector(tiny_model, views, tmp_path):  # noqa: F811
    config, ckpt = tiny_model
    out, tsv = tmp_path / "clip.h5", tmp_path / "clip.tsv"
    proc = syfis("features", "--views", views, "--out", out, "--tsv", tsv, "--model", config,
                 "--pretrained", ckpt, "--device", "cpu", "--workers", "0", "--batch-size", "16")
    assert proc.returncode == 0, proc.stderr
    assert "1 views skipped: missing image" in proc.stderr.replace("\n", " ")
    assert "107 views encoded" in proc.stdout
    with h5py.File(out) as f:
        assert sorted(f) == ["sa_p1", "sa_p2", "sb_q1"]
        assert f.attrs["model"] == "syfis-test-tiny" and f.attrs["encoder_stage"] == "joint"
        assert f["sa_p1"].shape == (36, 32)
        assert np.isnan(f["sa_p2"][5]).all() and not np.isnan(f["sa_p2"][6]).any()
        got = np.asarray(f["sb_q1"][7])
    np.testing.assert_allclose(got, _direct_clip(tiny_model, views / "sb" / "q1_rgb" / "7.jpg"), atol=1e-5)
    # the R2R TSV holds the same rows
    store = open_features(tsv)
    np.testing.assert_array_equal(store.get("sb", "q1")[7], got)
    # the CLIP detector takes the file as --image-embeddings: the same labels as from the images
    det = dict(model=str(config), pretrained=str(ckpt), device="cpu", vocab=VOCAB)
    keys = [("sa", "p1", ix) for ix in range(4)]
    from_images, _ = detect(keys, make_detector("clip", views=views, **det), tmp_path / "a.parquet",
                            workers=0, progress=False)
    from_file, _ = detect(keys, make_detector("clip", image_embeddings=out, **det), tmp_path / "b.parquet",
                          workers=0, progress=False)
    for key in keys:
        assert from_file.lookup(*key)[0] == from_images.lookup(*key)[0]
        assert from_file.lookup(*key)[1] == pytest.approx(from_images.lookup(*key)[1], abs=1e-5)


def test_pre_projection_width_is_recorded_and_not_mixed(tiny_model, views, tmp_path):  # noqa: F811
    config, ckpt = tiny_model
    enc = clip_encoder(str(config), str(ckpt), "pre-proj", "cpu")
    run = make_features(views, tmp_path / "pre.h5", enc, workers=0, progress=False)
    assert run.encoded == 107
    with h5py.File(tmp_path / "pre.h5") as f:
        assert f.attrs["encoder_stage"] == "pre-proj"
        got = np.asarray(f["sa_p1"][0])
    np.testing.assert_allclose(got, _direct_clip(tiny_model, views / "sa" / "p1" / "0.png", pre_proj=True),
                               atol=1e-5)
    joint = clip_encoder(str(config), str(ckpt), "joint", "cpu")
    with pytest.raises(DataError, match="holds pre-proj vectors, this run makes joint ones"):
        make_features(views, tmp_path / "pre.h5", joint, workers=0, progress=False)


def test_an_interrupted_run_resumes_with_the_views_it_lacks(tiny_model, views, tmp_path):  # noqa: F811
    config, ckpt = tiny_model
    enc = clip_encoder(str(config), str(ckpt), "joint", "cpu")
    encode, calls = enc.encode, []

    def dies_on_the_third_batch(batch):
        calls.append(len(batch))
        if len(calls) == 3:
            raise KeyboardInterrupt
        return encode(batch)

    enc.encode = dies_on_the_third_batch
    with pytest.raises(KeyboardInterrupt):
        make_features(views, tmp_path / "r.h5", enc, batch_size=20, workers=0, progress=False)
    enc.encode = encode
    run = make_features(views, tmp_path / "r.h5", enc, batch_size=20, workers=0, progress=False)
    assert (run.present, run.encoded) == (40, 107 - 40)  # two batches of 20 were kept
    whole = make_features(views, tmp_path / "w.h5", enc, batch_size=20, workers=0, progress=False)
    assert whole.encoded == 107
    with h5py.File(tmp_path / "r.h5") as a, h5py.File(tmp_path / "w.h5") as b:
        for key in b:
            np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]))


def test_resnet152_pool5_features(views, tmp_path):
    out = tmp_path / "resnet.h5"
    proc = syfis("features", "--encoder", "resnet152", "--pretrained", "none", "--image-size", "32x32",
                 "--views", views, "--out", out, "--device", "cpu", "--workers", "0", "--batch-size", "36")
    assert proc.returncode == 0, proc.stderr
    store = open_features(out)
    assert store.dim == 2048 and store.provenance.get("model") == "resnet152"
    # by hand: torchvision's ResNet-152 (seed 0, random) without fc, ImageNet normalisation of the view
    import torchvision
    from PIL import Image
    from torchvision import transforms

    torch.manual_seed(0)
    net = torchvision.models.resnet152(weights=None)
    net.fc = torch.nn.Identity()
    net.eval()
    image = Image.open(views / "sa" / "p1" / "3.png").convert("RGB").resize((32, 32), Image.BILINEAR)
    x = transforms.Normalize((0.485, 0.456, 0.406), (0.229, 0.224, 0.225))(transforms.ToTensor()(image))
    with torch.no_grad():
        expected = net(x[None]).numpy()[0]
    np.testing.assert_allclose(store.get("sa", "p1")[3], expected, rtol=1e-3, atol=1e-4)


def test_two_ranks_split_the_scans_and_merge_one_file(tiny_model, views, tmp_path):  # noqa: F811
    config, ckpt = tiny_model
    out = tmp_path / "ddp.h5"
    proc = syfis("features", "--views", views, "--out", out, "--model", config, "--pretrained", ckpt,
                 "--device", "cpu", "--workers", "0", torchrun=2)
    assert proc.returncode == 0, proc.stderr[-3000:]
    single = tmp_path / "single.h5"
    make_features(views, single, clip_encoder(str(config), str(ckpt), "joint", "cpu"), workers=0,
                  progress=False)
    with h5py.File(out) as a, h5py.File(single) as b:
        assert sorted(a) == sorted(b) == ["sa_p1", "sa_p2", "sb_q1"]
        for key in b:
            np.testing.assert_allclose(np.asarray(a[key]), np.asarray(b[key]), atol=1e-6)
    assert not (tmp_path / "ddp.h5.parts").exists() or not list((tmp_path / "ddp.h5.parts").glob("*.npz"))
