"""No verb that writes one file replaces an existing one unless told (`--overwrite`; docs/cli.md "Output
folders and run folders"): the refusal is one line before any work, the user's file stays byte for byte,
and `--overwrite` replaces it. Exceptions: the `vocab` verbs regenerate their committed default, and
`derive` may rewrite its default file in the data dir with the same bytes (a rerun)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from conftest import run_cli

from syfis.errors import SyfisError

NOTES = b"# my notes, not a syfis file\n"


def _refused(result, target: Path, option: str) -> None:
    assert result.exit_code == 1, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert lines == [f"error: {target} exists and is not replaced: pass --overwrite to replace it, or choose "
                     f"another {option}"], result.output
    assert target.read_bytes() == NOTES


def _r2r(path: Path) -> Path:
    texts = ["Walk past the kitchen table and wait by the fridge.", "Turn left and stop at the door."]
    path.write_text(json.dumps([{"scan": "s", "path_id": i, "path": ["a", "b"], "heading": 0.0,
                                 "distance": 1.0, "instructions": [t]} for i, t in enumerate(texts)]))
    return path


# (verb words, the option, its file name, more arguments): each refused before it reads anything, so the
# other arguments need not exist
REFUSED = [
    (("paths", "--num", "2"), "--out", "paths.json", ()),
    (("derive", "r4r", "--split", "val_seen"), "--out", "R4R.json", ()),
    (("derive", "r4r", "--split", "val_seen"), "--fg-out", "FGR4R.json", ()),
    (("derive", "r2r-last", "--split", "val_seen"), "--out", "last.json", ()),
    (("features", "--out", "/nonexistent-syfis/f.h5"), "--tsv", "f.tsv", ()),
    (("validate", "--data-dir", "/nonexistent-syfis"), "--json", "report.json", ()),
    (("inspect", "/nonexistent-syfis"), "--json", "report.json", ()),
    (("inspect", "/nonexistent-syfis"), "--html", "report.html", ()),
    (("eval-motion", "--data-dir", "/nonexistent-syfis"), "--json", "m.json", ()),
    (("eval-motion", "--data-dir", "/nonexistent-syfis"), "--png", "m.png", ()),
    (("eval-agent", "--predictions", "/nonexistent-syfis.json"), "--json", "m.json", ()),
    (("eval-agent", "/nonexistent-syfis.pt"), "--out", "preds.json", ()),
    (("eval-translator", "/nonexistent-syfis.pt", "--data", "/nonexistent-syfis"), "--json", "m.json", ()),
    (("vocab", "landmarks", "--instructions", "/nonexistent-syfis.json"), "--out", "landmarks.txt", ()),
    (("vocab", "motion", "--instructions", "/nonexistent-syfis.json"), "--out", "motion_verbs.json", ()),
    (("vocab", "spatial", "--instructions", "/nonexistent-syfis.json"), "--out", "spatial.json", ()),
    (("vocab", "nameability", "--instructions", "/nonexistent-syfis.json"), "--out", "names.json", ()),
    (("vocab", "rooms", "--instructions", "/nonexistent-syfis.json"), "--out", "rooms.json", ()),
    (("eval-landmarks", "/nonexistent-syfis", "--fgr2r", "/nonexistent-syfis.json"), "--json", "l.json", ()),
]


@pytest.mark.parametrize(("words", "option", "name", "extra"), REFUSED,
                         ids=[f"{' '.join(w[:2])} {o}" for w, o, _n, _e in REFUSED])
def test_an_existing_file_is_refused_in_one_line_and_kept(words, option, name, extra, tmp_path):
    target = tmp_path / name
    target.write_bytes(NOTES)
    _refused(run_cli(*words, option, target, *extra), target, option)


def test_export_refuses_other_bytes_in_its_own_earlier_file_without_overwrite(sample_world, tmp_path):
    args = ("export", "fgr2r", "--data-dir", sample_world.root, "--dataset", "r2r-last", "--split",
            "val_seen", "--out", tmp_path)
    assert run_cli(*args).exit_code == 0
    (written,) = [p for p in tmp_path.iterdir() if p.suffix == ".json" and not p.name.startswith(".")]
    first = written.read_bytes()
    assert run_cli(*args).exit_code == 0 and written.read_bytes() == first  # a rerun: the same bytes
    written.write_bytes(NOTES)  # the earlier result, as the next run finds it
    _refused(run_cli(*args), written, "--out")
    assert not [p for p in tmp_path.iterdir() if p.name.endswith((".new", ".tmp"))]
    assert run_cli(*args, "--overwrite").exit_code == 0 and written.read_bytes() == first


def test_overwrite_replaces_the_file_of_paths_and_derive(sample_world, tmp_path):
    runs = [(("paths", "--num", "3", "--data-dir", sample_world.root), "--out"),
            (("derive", "r2r-last", "--split", "val_seen", "--data-dir", sample_world.root), "--out"),
            (("derive", "r4r", "--split", "val_seen", "--data-dir", sample_world.root), "--out")]
    for words, option in runs:
        target = tmp_path / f"{words[1]}.json"
        target.write_bytes(NOTES)
        result = run_cli(*words, option, target, "--overwrite")
        assert result.exit_code == 0, result.output
        assert isinstance(json.loads(target.read_text()), list) and target.read_bytes() != NOTES


def test_derive_r4r_refuses_the_fg_file_beside_a_named_out(sample_world, tmp_path):
    out = tmp_path / "R4R_mine.json"
    fg = tmp_path / "FGR4R_mine.json"
    fg.write_bytes(NOTES)
    args = ("derive", "r4r", "--split", "val_seen", "--data-dir", sample_world.root, "--out", out)
    _refused(run_cli(*args), fg, "--fg-out")
    assert not out.exists()  # refused before any work
    assert run_cli(*args, "--overwrite").exit_code == 0 and fg.read_bytes() != NOTES


def test_derive_rewrites_its_default_file_with_the_same_bytes_and_refuses_other_bytes(sample_world, tmp_path):
    root = Path(shutil.copytree(sample_world.root, tmp_path / "world"))
    for words, default in ((("r2r-last",), root / "r2r_last" / "R2R-Last_val_seen.json"),
                           (("r4r",), root / "r4r" / "R4R_val_seen.json")):
        args = ("derive", *words, "--split", "val_seen", "--data-dir", root)
        assert run_cli(*args, "--overwrite").exit_code == 0
        derived = default.read_bytes()
        assert run_cli(*args).exit_code == 0 and default.read_bytes() == derived  # a rerun: same bytes
        default.write_bytes(NOTES)  # the user's edit of the data dir's file
        _refused(run_cli(*args), default, "--out")
        assert not list(default.parent.glob(".*.new*"))  # no stray temporary file
        assert run_cli(*args, "--overwrite").exit_code == 0 and default.read_bytes() == derived


def test_overwrite_replaces_the_report_files(sample_world, tmp_path):
    from syfis.world.episodes import read_episodes

    preds = tmp_path / "preds.json"
    preds.write_text(json.dumps([{"instr_id": i, "trajectory": [[v, 0, 0] for v in ep.path]}
                                 for ep in read_episodes(sample_world.r2r_file("val_seen"))
                                 for i in ep.instr_ids]))
    runs = [("validate", "--data-dir", sample_world.root, "--json"),
            ("eval-motion", "--data-dir", sample_world.root, "--split", "val_seen", "--json"),
            ("eval-agent", "--predictions", preds, "--data-dir", sample_world.root, "--split", "val_seen",
             "--json")]
    for args in runs:
        target = tmp_path / f"{args[0]}.json"
        target.write_bytes(NOTES)
        result = run_cli(*args, target, "--overwrite")
        assert result.exit_code in (0, 1) and "not replaced" not in result.output, result.output
        assert isinstance(json.loads(target.read_text()), dict)


def test_inspect_overwrite_replaces_the_json(tmp_path):
    from test_inspect_fixtures import write_fake_dataset

    data = write_fake_dataset(tmp_path / "ds")
    target = tmp_path / "report.json"
    target.write_bytes(NOTES)
    result = run_cli("inspect", data, "--json", target, "--overwrite")
    assert result.exit_code == 0, result.output
    assert isinstance(json.loads(target.read_text()), dict)


def test_vocab_overwrite_replaces_an_explicit_out(tmp_path):
    src = _r2r(tmp_path / "R2R_train.json")
    for verb, name in (("motion", "motion_verbs.json"), ("landmarks", "landmarks.txt")):
        target = tmp_path / name
        target.write_bytes(NOTES)
        result = run_cli("vocab", verb, "--instructions", src, "--min-count", "1", "--out", target,
                         "--overwrite")
        assert result.exit_code == 0, result.output
        assert target.read_bytes() != NOTES


def test_a_verbs_regenerated_default_is_no_refusal(tmp_path):
    from syfis.io.owners import new_file

    committed = tmp_path / "vocab" / "landmarks.txt"
    committed.parent.mkdir()
    committed.write_bytes(NOTES)
    # the default (also reached by another spelling of the same path) is regenerated; any other file not
    assert new_file(committed, "--out", "x.txt", overwrite=False, regenerates=committed) == committed
    same = tmp_path / "vocab" / ".." / "vocab" / "landmarks.txt"
    assert new_file(same, "--out", "x.txt", overwrite=False, regenerates=committed) == same
    other = tmp_path / "mine.txt"
    other.write_bytes(NOTES)
    with pytest.raises(SyfisError, match="pass --overwrite"):
        new_file(other, "--out", "x.txt", overwrite=False, regenerates=committed)
    assert new_file(other, "--out", "x.txt", overwrite=True, regenerates=committed) == other
