"""`syfis export` (issue 20 item 14): the files HAMT, DUET and FG-R2R's loaders read, checked against the
names, fields and shapes those loaders' code uses (cshizhe/VLN-HAMT finetune_src/r2r/data_utils.py,
cshizhe/VLN-DUET map_nav_src/r2r/data_utils.py, YicongHong/Fine-Grained-R2R README), through real
processes."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys

import pytest
from conftest import REPO, run_cli

from syfis.export import bert_words, syfis_trajectories, with_encodings
from syfis.text.tokenizer import WordPieceTokenizer
from syfis.world.episodes import read_fgr2r

# bert-base-uncased puts [PAD] at 0, [UNK] 100, [CLS] 101, [SEP] 102, [MASK] 103: the ids HAMT's files hold
WORDS = ["walk", "the", "stair", "##s", "go", "to", "pool", "table", ".", ",", "stop", "turn", "left"]
VOCAB = ["[PAD]"] + [f"[unused{i}]" for i in range(99)] + ["[UNK]", "[CLS]", "[SEP]", "[MASK]"] + WORDS


def syfis(*args, timeout: int = 240) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO), "COLUMNS": "200"}
    return subprocess.run([sys.executable, "-m", "syfis.cli.app", *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=timeout, cwd=REPO)


@pytest.fixture(scope="module")
def vocab(tmp_path_factory):
    path = tmp_path_factory.mktemp("vocab") / "vocab.txt"
    path.write_text("\n".join(VOCAB) + "\n")
    return path


def test_bert_words_split_every_punctuation_mark():
    assert bert_words("Walk past the T.V., then STOP! Don't") == [
        "walk", "past", "the", "t", ".", "v", ".", ",", "then", "stop", "!", "don", "'", "t"]


def test_encodings_are_wordpiece_ids_between_cls_and_sep(vocab):
    tok = WordPieceTokenizer.from_file(vocab)
    [rec] = with_encodings([{"instructions": ["Walk the stairs, go to the pool table.", "Jump"]}], tok)
    # by hand: walk 104, the 105, stair 106 + ##s 107, ',' 113, go 108, to 109, the 105, pool 110,
    # table 111, '.' 112; "jump" is not in the vocabulary: [UNK] 100
    assert rec["instr_encodings"] == [[101, 104, 105, 106, 107, 113, 108, 109, 105, 110, 111, 112, 102],
                                      [101, 100, 102]]


def test_syfis_steps_become_one_instruction_with_chunks():
    rows = [{"traj_id": "7", "step": s, "positive": t} for s, t in
            [(3, "turn left"), (0, "walk forward"), (1, "go up the stairs"), (5, "stop at the bed")]]
    trajs = [{"scan": "s", "path_id": 7, "path": list("abcdef"), "heading": 1.5, "instructions": ["x"]},
             {"scan": "s", "path_id": 8, "path": list("ab"), "heading": 0.0, "instructions": []}]
    out = syfis_trajectories(rows, trajs)
    assert out.records == [{"scan": "s", "path_id": "syfis-7", "source_path_id": 7, "path": list("abcdef"),
                            "heading": 1.5,
                            "instructions": ["Walk forward. Go up the stairs. Turn left. Stop at the bed."]}]
    assert out.subs == [[["walk forward", "go up the stairs", "turn left", "stop at the bed"]]]
    # steps 2 and 4 have no row: the sub-instruction before each covers them (neighbours share a viewpoint)
    assert out.chunks == [[[(0, 1), (1, 3), (3, 5), (5, 5)]]]
    assert (out.no_rows, out.uncovered_steps) == (1, 2)


def test_exported_syfis_ids_never_collide_with_r2r_under_the_loaders_id_rule(built, vocab, shared_data,
                                                                            tmp_path):
    """Issue 28 item 6: HAMT and DUET name instruction j of a record f"{path_id}_{j}"; a SyFiS export
    merged with the R2R file it was built from (as --aug) must not reuse one of R2R's ids."""
    proc = syfis("build", "--split", "val_seen", "--data-dir", shared_data, "--out", tmp_path / "real")
    assert proc.returncode == 0, proc.stderr[-2000:]
    r2r_file = shared_data / "r2r" / "R2R_val_seen.json"
    for data, r2r in ((built, None), (tmp_path / "real", r2r_file)):
        out = tmp_path / f"hamt-{data.name}"
        proc = syfis("export", "hamt", "--data", data, "--split", "val_seen", "--vocab", vocab, "--out", out)
        assert proc.returncode == 0, proc.stderr
        exported = json.loads((out / "SyFiS_val_seen_enc.json").read_text())
        source = json.loads((r2r or _built_from(data)).read_text())
        merged = _hamt_ids(source) + _hamt_ids(exported)
        assert len(merged) == len(set(merged)), "an exported SyFiS instr_id is one of R2R's"
        by_id = {str(r["path_id"]): r for r in source}
        for rec in exported:  # the source path id kept in its own field, and the path is that path's
            assert rec["path"] == by_id[str(rec["source_path_id"])]["path"]
            assert rec["path_id"] == f"syfis-{rec['source_path_id']}"


def _hamt_ids(records: list[dict]) -> list[str]:
    return [f"{r['path_id']}_{j}" for r in records for j in range(len(r["instructions"]))]


def _built_from(data):
    from syfis.dataset import load_info

    return load_info(data).splits["val_seen"].input_path("trajectories", data)


def _hamt_items(path):
    """What HAMT's and DUET's construct_instrs make of a file: one item per instruction j, with
    instr_id f"{path_id}_{j}" and instr_encoding = instr_encodings[j]; the env then reads scan, path[0],
    heading and path."""
    items = []
    for item in json.loads(path.read_text()):
        assert len(item["instructions"]) == len(item["instr_encodings"])
        for j, text in enumerate(item["instructions"]):
            items.append({"instr_id": f"{item['path_id']}_{j}", "instruction": text,
                          "instr_encoding": item["instr_encodings"][j], "scan": item["scan"],
                          "start": item["path"][0], "heading": float(item["heading"]), "path": item["path"]})
    return items


def test_hamt_and_duet_read_r2r_last_and_r4r(sample_world, vocab, tmp_path):
    data = sample_world.root
    results = {}
    for fmt, dataset, name in [("hamt", "r2r-last", "LastSent/R2R_val_seen_enc.json"),
                               ("hamt", "r4r", "R4R_val_seen_enc.json"),
                               ("duet", "r2r-last", "R2R_LAST_val_seen_enc.json"),  # DATASET.upper()
                               ("duet", "r2r", "R2R_val_seen_enc.json")]:
        out = tmp_path / fmt
        proc = syfis("export", fmt, "--dataset", dataset, "--split", "val_seen", "--data-dir", data,
                     "--vocab", vocab, "--out", out)
        assert proc.returncode == 0, proc.stderr
        assert str(out / name) in proc.stdout.replace("\n", "")
        results[fmt, dataset] = _hamt_items(out / name)
    last = json.loads(sample_world.r2r_last_file("val_seen").read_text())
    items = results["hamt", "r2r-last"]
    assert [i["instr_id"] for i in items] == [f"{r['path_id']}_{j}" for r in last
                                              for j in range(len(r["instructions"]))]
    for item in items:
        ids = item["instr_encoding"]
        assert ids[0] == 101 and ids[-1] == 102
        # decoded (pieces glued back), the ids spell the instruction's BERT words; unknown ones are [UNK]
        words: list[str] = []
        for token in (VOCAB[i] for i in ids[1:-1]):
            if token.startswith("##"):
                words[-1] += token[2:]
            else:
                words.append(token)
        known = set(WORDS) | {w + "s" for w in WORDS}
        assert words == [w if w in known else "[UNK]" for w in bert_words(item["instruction"])]
    assert results["duet", "r2r-last"] == items  # the same records under DUET's name
    r4r = json.loads(sample_world.r4r_file("val_seen").read_text())
    assert len(results["hamt", "r4r"]) == sum(len(r["instructions"]) for r in r4r)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("built") / "syfis"
    proc = syfis("build", "--split", "val_seen", "--out", out, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out


def test_a_syfis_split_for_hamt_and_fg_r2r(built, vocab, tmp_path):
    proc = syfis("export", "fgr2r", "--data", built, "--split", "val_seen", "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    fg_file = tmp_path / "FGSyFiS_val_seen.json"
    raw = json.loads(fg_file.read_text())
    for rec in raw:  # FG-R2R's own reading: ast.literal_eval of the string, 1-based inclusive chunks
        subs = ast.literal_eval(rec["new_instructions"])
        assert isinstance(rec["new_instructions"], str) and len(subs) == len(rec["chunk_view"]) == 1
        chunks = rec["chunk_view"][0]
        assert len(subs[0]) == len(chunks) and chunks[0][0] == 1 and chunks[-1][1] == len(rec["path"])
        assert all(a <= b for a, b in chunks)
        assert all(b == c for (_, b), (c, _) in zip(chunks, chunks[1:], strict=False))  # shared boundary
    episodes, problems = read_fgr2r(fg_file)  # and syfis' FG-R2R reader takes every instruction
    assert len(episodes) == len(raw) and problems == []
    assert [ep.chunks[0][0][0] for ep in episodes] == [0] * len(raw)
    proc = syfis("export", "hamt", "--data", built, "--split", "val_seen", "--vocab", vocab,
                 "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    items = _hamt_items(tmp_path / "SyFiS_val_seen_enc.json")
    assert len(items) == len(raw) and all(i["instr_encoding"][0] == 101 for i in items)
    assert [i["instruction"] for i in items] == [r["instructions"][0] for r in raw]
    assert [(i["scan"], i["path"], i["heading"]) for i in items] == [
        (r["scan"], r["path"], r["heading"]) for r in raw]


def test_impossible_exports_are_one_line(vocab, tmp_path):
    proc = syfis("export", "hamt", "--split", "val_seen", "--out", tmp_path)
    assert proc.returncode == 1 and proc.stderr.count("\n") == 1 and "--vocab vocab.txt" in proc.stderr
    proc = syfis("export", "fgr2r", "--dataset", "r4r", "--split", "val_seen", "--out", tmp_path)
    assert proc.returncode == 1 and "FGR4R_<split>.json" in proc.stderr
    proc = syfis("export", "rxr", "--split", "val_seen", "--out", tmp_path)
    assert proc.returncode == 1 and "use hamt, duet, fgr2r" in proc.stderr


def _one_line(result) -> str:
    assert result.exit_code == 1, result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def test_an_unknown_split_lists_the_splits_there_are(built, sample_world, vocab, tmp_path):
    """Issue 28 item 7: a mistyped --split names the splits that exist, for a build and a data dir."""
    line = _one_line(run_cli("export", "fgr2r", "--data", built, "--split", "valseen", "--out", tmp_path))
    assert line == (f"error: {built} [valseen]: no split 'valseen' in this SyFiS build (splits: val_seen)")
    line = _one_line(run_cli("export", "hamt", "--split", "valseen", "--data-dir", sample_world.root,
                             "--vocab", vocab, "--out", tmp_path))
    assert line.startswith(f"error: {sample_world.r2r_file('valseen')}: no r2r file for split 'valseen' "
                           "(splits with one: train, val_seen, val_unseen"), line
    assert not any(tmp_path.iterdir())


def test_data_with_dataset_is_refused(built, vocab, tmp_path):
    """Issue 28 item 7: --dataset chooses a data dir's file; with --data (a SyFiS build) it is refused,
    not ignored."""
    line = _one_line(run_cli("export", "hamt", "--data", built, "--dataset", "r4r", "--split", "val_seen",
                             "--vocab", vocab, "--out", tmp_path))
    assert line == ("error: --dataset r4r chooses the episode file of --data-dir; --data (a SyFiS build) "
                    "exports its own split: drop one of them")
    assert not any(tmp_path.iterdir())
