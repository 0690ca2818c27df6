"""A trajectory file that is not UTF-8 is one line naming the file and the byte, and a UTF-8 file with a
byte-order mark is read as `validate` reads it (issue 28 item 3), in both of build's readers: the
line-by-line one (what `syfis paths` writes) and the record-by-record one (any other layout)."""

from __future__ import annotations

import json

import pytest
from conftest import run_cli

from syfis.builder.trajectories import read_chunks
from syfis.errors import DataError

RECORDS = [{"scan": "s", "path_id": i, "path": ["a", "b"], "heading": 0.5,
            "instructions": [f"Walk past the caf\u00e9 {i}.", "Stop."]} for i in range(40)]


def _layouts(records) -> dict[str, str]:
    return {"lines": "[\n" + ",\n".join(json.dumps(r, ensure_ascii=False) for r in records) + "\n]\n",
            "one line": json.dumps(records, ensure_ascii=False)}


def _ids_and_texts(path) -> list[tuple[str, list[str]]]:
    out = []
    for chunk in read_chunks(path):
        for i in range(len(chunk.traj_id)):
            out.append((str(chunk.traj_id[i]), [str(t) for t in chunk.instructions[i]]))
    return out


@pytest.mark.parametrize("layout", ["lines", "one line"])
def test_a_latin1_trajectory_file_names_the_first_byte_that_is_not_utf8(tmp_path, layout):
    text = _layouts(RECORDS)[layout]
    path = tmp_path / "latin1.json"
    path.write_bytes(text.encode("latin-1"))
    first = text.encode("latin-1").index(b"\xe9")  # "é" in Latin-1: one byte no UTF-8 text starts with
    with pytest.raises(DataError) as e:
        _ids_and_texts(path)
    assert str(e.value) == (f"{path} [byte {first}]: not UTF-8 text (JSON files are UTF-8) (save it as "
                            "UTF-8, e.g. iconv -f latin1 -t utf-8 FILE > FILE.utf8, or get it again)")


@pytest.mark.parametrize("layout", ["lines", "one line"])
def test_a_byte_order_mark_is_accepted(tmp_path, layout):
    plain, bom = tmp_path / "plain.json", tmp_path / "bom.json"
    text = _layouts(RECORDS)[layout]
    plain.write_text(text, encoding="utf-8")
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    read = _ids_and_texts(bom)
    assert read == _ids_and_texts(plain)
    assert read[3] == ("3", ["Walk past the caf\u00e9 3.", "Stop."])


def test_a_byte_cut_between_two_blocks_is_found_at_its_offset(tmp_path):
    from syfis.io.jsonio import Utf8Reader

    path = tmp_path / "cut.json"
    data = b"\xef\xbb\xbf[\"" + "\u00e9".encode() * 5 + b"\xff\"]"  # the bad byte after five 2-byte chars
    path.write_bytes(data)
    bad = data.index(b"\xff")  # 3 (the mark) + 2 ('["') + 10
    assert bad == 15
    for size in (1, 2, 3, 4, 7, 64):
        with path.open("rb") as f, pytest.raises(DataError) as e:
            reader = Utf8Reader(f, path)
            while not reader.eof:
                reader.read(size)
        assert e.value.problem.record == f"byte {bad}", size


def test_build_of_a_latin1_file_is_one_line(tmp_path, sample_world):
    records = json.loads(sample_world.r2r_file("val_seen").read_text())
    records[0]["instructions"][0] += " caf\u00e9"
    path = tmp_path / "latin1.json"
    path.write_bytes(json.dumps(records, ensure_ascii=False).encode("latin-1"))
    result = run_cli("build", "--split", "val_seen", "--data-dir", sample_world.root, "--trajectories", path,
                     "--out", tmp_path / "out")
    assert result.exit_code == 1 and not isinstance(result.exception, UnicodeDecodeError), result.output
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: {path} [byte "), result.stderr
    assert not (tmp_path / "out").exists()
