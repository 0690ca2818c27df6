"""Nothing a user wrote is overwritten, and a path of the wrong kind is one line (issue 28 items 1, 2 and
4; docs/cli.md "Output folders and run folders"): build and export into folders holding the user's
files, training into a finished or another verb's run, a folder where a file is expected and the reverse."""

from __future__ import annotations

import json

import pytest
from conftest import run_cli

NOTES = "# my notes\n"


def _one_line_error(result) -> str:
    assert result.exit_code == 1, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    return lines[0]


def _build(out, *extra):
    return run_cli("build", "--split", "val_seen", "--out", out, *extra)


# --- item 1: build never replaces the user's README.md ----------------------------------------------------


def test_an_empty_out_is_an_error_not_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "README.md").write_text(NOTES)
    for args in (["--out", ""], ["--out="]):
        line = _one_line_error(run_cli("build", "--split", "val_seen", *args))
        assert line == ("error: --out is empty: name a file or folder (an empty path would mean the current "
                        "folder)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md"]
    assert (tmp_path / "README.md").read_text() == NOTES


def test_build_refuses_a_folder_of_the_users_files_and_overwrite_keeps_them(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "README.md").write_text(NOTES)
    line = _one_line_error(_build("."))
    assert line == (f"error: {tmp_path} holds files that `syfis build` did not write (README.md): choose a "
                    "new or empty --out, or pass --overwrite to write beside them (they are never replaced)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md"]  # nothing written, no record left
    result = _build(".", "--overwrite")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "README.md").read_text() == NOTES  # the user's, even with --overwrite
    assert "no dataset card (README.md is not the build's: kept)" in result.output.replace("\n", "")
    assert (tmp_path / "data").is_dir() and (tmp_path / "meta" / "info.json").is_file()
    # a second split beside them: the shards and info.json are the build's, README.md still the user's
    result = _build(".", "--overwrite", "--seed", "1")
    assert result.exit_code == 0 and (tmp_path / "README.md").read_text() == NOTES


def test_a_builds_own_card_is_rewritten_and_an_older_builds_folder_is_its_own(tmp_path):
    from syfis.io.owners import OWNERS_FILE

    out = tmp_path / "out"
    assert _build(out).exit_code == 0
    card = (out / "README.md").read_text()
    assert card.startswith("---\nconfigs:\n")
    assert json.loads((out / OWNERS_FILE).read_text())["entries"]["README.md"] == "build"
    (out / OWNERS_FILE).unlink()  # a folder built by a syfis that kept no record: still the build's
    result = _build(out)
    assert result.exit_code == 0, result.output
    assert (out / "README.md").read_text() == card
    # a README.md put into an older build's folder by its user is theirs
    (out / OWNERS_FILE).unlink()
    (out / "README.md").write_text(NOTES)
    assert "README.md" in _one_line_error(_build(out))
    assert _build(out, "--overwrite").exit_code == 0 and (out / "README.md").read_text() == NOTES


# --- item 4: a folder where a file is expected, and the reverse ------------------------------------------


def test_a_landmark_table_that_is_a_folder_is_refused(tmp_path):
    table = tmp_path / "tables"
    table.mkdir()
    line = _one_line_error(_build(tmp_path / "out", "--landmark-table", table))
    assert line == (f"error: --landmark-table {table}: is a folder, and a file is expected here: name a "
                    f"file, e.g. --landmark-table {table}/landmarks.parquet")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tables"] and not any(table.iterdir())


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("owned") / "syfis-out"
    assert _build(out).exit_code == 0
    return out


@pytest.mark.parametrize("option", ["--json", "--html"])
def test_inspect_into_a_folder_is_one_line_and_leaves_nothing(built, tmp_path, option):
    target = tmp_path / "reports"
    target.mkdir()
    line = _one_line_error(run_cli("inspect", built, option, target))
    assert line.startswith(f"error: {option} {target}: is a folder, and a file is expected here"), line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["reports"] and not any(target.iterdir())


def test_a_failed_atomic_write_leaves_no_temporary(tmp_path):
    from syfis.io.atomicfile import write_text_atomic

    (tmp_path / "report.json").mkdir()
    with pytest.raises(IsADirectoryError):
        write_text_atomic("{}", tmp_path / "report.json")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]


def test_export_to_a_file_and_over_the_users_file_is_refused(built, tmp_path):
    from syfis.io.owners import OWNERS_FILE

    file = tmp_path / "notes.txt"
    file.write_text(NOTES)
    line = _one_line_error(run_cli("export", "fgr2r", "--data", built, "--split", "val_seen", "--out", file))
    assert line == (f"error: --out {file}: is a file, and a folder is expected here: name a folder (it is "
                    "created when missing)")
    anno = tmp_path / "anno"
    anno.mkdir()
    (anno / "FGSyFiS_val_seen.json").write_text(NOTES)  # the user's file of the export's name
    line = _one_line_error(run_cli("export", "fgr2r", "--data", built, "--split", "val_seen", "--out", anno))
    assert line == (f"error: {anno}/FGSyFiS_val_seen.json exists and `syfis export` did not write it: it is "
                    "never replaced; move it away, or choose another --out")
    assert (anno / "FGSyFiS_val_seen.json").read_text() == NOTES
    # its own file it rewrites (a rerun), beside the annotation dir's other files
    (anno / "FGSyFiS_val_seen.json").unlink()
    for _ in range(2):
        result = run_cli("export", "fgr2r", "--data", built, "--split", "val_seen", "--out", anno)
        assert result.exit_code == 0, result.output
    assert json.loads((anno / OWNERS_FILE).read_text())["entries"] == {"FGSyFiS_val_seen.json": "export"}
    assert file.read_text() == NOTES


# --- item 2: one run per run folder ------------------------------------------------------------------------

TINY_TRANSLATOR = {"hidden": 16, "embed": 8, "batch_size": 4, "eval_every": 0, "checkpoint_every": 0,
                   "log_every": 1}
TINY_AGENT = {"hidden": 32, "heads": 4, "intermediate": 64, "la_layers": 1, "vl_layers": 1,
              "max_positions": 64, "batch_size": 2, "lr": 1e-3, "log_every": 1, "eval_every": 0,
              "checkpoint_every": 100000, "rl_weight": 0.0}


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    from test_translator_toy import make_toy_dataset

    root = tmp_path_factory.mktemp("toy")
    data, feats = make_toy_dataset(root)
    cfg = root / "tiny.yaml"
    cfg.write_text("".join(f"{k}: {v}\n" for k, v in TINY_TRANSLATOR.items()))
    return data, feats, cfg


def _translator(toy, out, *extra):
    data, feats, cfg = toy
    return run_cli("train-translator", "--data", data, "--features", feats, "--preset", "small", "--config",
                   cfg, "--out", out, "--steps", 2, "--threads", 1, "--no-curve", *extra)


def test_a_finished_translator_run_is_refused_and_overwrite_replaces_it(toy, tmp_path):
    run = tmp_path / "run"
    assert _translator(toy, run).exit_code == 0
    before = (run / "checkpoint.pt").read_bytes(), (run / "log.jsonl").read_text()
    line = _one_line_error(_translator(toy, run))
    assert line.startswith(f"error: {run} already holds a `syfis train-translator` run (checkpoint.pt"), line
    assert line.endswith("): pass --resume to continue it, --overwrite to replace it, or choose another "
                         "--out")
    assert ((run / "checkpoint.pt").read_bytes(), (run / "log.jsonl").read_text()) == before
    result = _translator(toy, run, "--overwrite")
    assert result.exit_code == 0, result.output
    logged = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in logged if "step" in r and "loss" in r] == [1, 2]  # one run's log, not two
    assert len(list(run.glob("events.out.tfevents.*"))) == 1


def test_train_translator_never_writes_into_an_agents_run(toy, tmp_path):
    from test_env import tiny_world

    data = tiny_world(tmp_path / "data")
    cfg = tmp_path / "agent.yaml"
    cfg.write_text("".join(f"{k}: {v}\n" for k, v in TINY_AGENT.items()))
    run = tmp_path / "agent-run"
    result = run_cli("train-agent", "--data-dir", data.root, "--config", cfg, "--out", run, "--iters", 1,
                     "--threads", 1)
    assert result.exit_code == 0, result.output
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    for extra in ([], ["--overwrite"], ["--resume"]):
        line = _one_line_error(_translator(toy, run, *extra))
        assert line.startswith(f"error: {run} holds a `syfis train-agent` run that `syfis train-translator` "
                               "did not write ("), line
        assert line.endswith("): a run folder holds one run; choose another --out")
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before  # no log replaced, no events mixed
    # and the agent's own rerun without --resume names the ways out
    line = _one_line_error(run_cli("train-agent", "--data-dir", data.root, "--config", cfg, "--out", run,
                                   "--iters", 1, "--threads", 1))
    assert "already holds a `syfis train-agent` run" in line and "--resume" in line and "--overwrite" in line
