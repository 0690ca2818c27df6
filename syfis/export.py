"""``syfis export``: a built SyFiS split, or an R2R / R4R / R2R-Last episode file, in the layouts other VLN
agents read (docs/data.md "Export").

The layouts, as those projects' loaders define them (read from their code; nothing here is theirs):

- **HAMT** (cshizhe/VLN-HAMT, ``finetune_src/r2r/data_utils.py``) reads ``ANNO/R2R_<split>_enc.json``,
  ``ANNO/LastSent/R2R_<split>_enc.json`` (``--dataset r2r_last``) and ``ANNO/R4R_<split>_enc.json``; any
  other file by path (``--aug``). Each record needs ``scan``, ``path_id``, ``path``, ``heading`` and,
  per instruction, ``instructions[j]`` with ``instr_encodings[j]``: BERT (bert-base-uncased) token ids,
  ``[CLS] ... [SEP]``, which it cuts to ``max_instr_len`` itself.
- **DUET** (cshizhe/VLN-DUET, ``map_nav_src/r2r/data_utils.py``) reads ``ANNO/<DATASET>_<split>_enc.json``
  with the dataset name upper-cased (``R2R_``, ``R4R_``; ``--dataset r2r_last`` would read
  ``R2R_LAST_``), the same fields.
- **FG-R2R** (YicongHong/Fine-Grained-R2R): R2R fields plus ``new_instructions``, a *string* holding a
  Python literal (per instruction, its sub-instructions, each a token list), and ``chunk_view``: per
  instruction one ``[start, end]`` per sub-instruction, 1-based inclusive indices into ``path``.

A SyFiS split becomes one instruction per trajectory: its steps' ``positive`` sub-instructions in step
order. A step without a row (dropped by the build) is covered by the previous sub-instruction's chunk.
Its records are named ``syfis-<path_id>`` (:func:`syfis_path_id`), never R2R's own ids.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from syfis.errors import DataError, SyfisError
from syfis.io.atomicfile import write_text_atomic

FORMATS = ("hamt", "duet", "fgr2r")
SOURCES = ("syfis", "r2r", "r4r", "r2r-last")
BERT_MAX_LEN = 512  # BERT's positions; the agents cut their own max_instr_len

# BERT's basic tokenizer (uncased): lower case, then every punctuation mark is a word of its own
_BERT_WORD = re.compile(r"[^\W_]+|[^\w\s]|_", re.UNICODE)


def bert_words(text: str) -> list[str]:
    """The words BERT's basic tokenizer makes of ``text`` before WordPiece (accents go in WordPiece)."""
    return _BERT_WORD.findall(text.lower())


def out_name(fmt: str, source: str, split: str) -> str:
    """The file (under the export folder) the ``fmt`` loader reads for ``source`` / ``split``."""
    if fmt == "fgr2r":
        if source == "syfis":
            return f"FGSyFiS_{split}.json"
        if source == "r2r-last":
            return f"FGR2R-Last_{split}.json"
        raise SyfisError(f"--format fgr2r of {source}: "
                         + ("that is FG-R2R itself (syfis download r2r --include fgr2r)" if source == "r2r"
                            else "`syfis derive r4r` writes FGR4R_<split>.json beside R4R already"))
    if source == "syfis":
        return f"SyFiS_{split}_enc.json"  # an augmentation file: both agents take it by path (--aug)
    if source == "r2r-last":
        return f"LastSent/R2R_{split}_enc.json" if fmt == "hamt" else f"R2R_LAST_{split}_enc.json"
    return f"{source.upper()}_{split}_enc.json"


@dataclass
class SyfisTrajectories:
    """R2R-schema records made from a SyFiS split, with each record's sub-instructions and chunks."""

    records: list[dict] = field(default_factory=list)
    # per record, per instruction (one), its sub-instruction texts and their 0-based inclusive chunks
    subs: list[list[list[str]]] = field(default_factory=list)
    chunks: list[list[list[tuple[int, int]]]] = field(default_factory=list)
    no_rows: int = 0  # trajectories of the file without any row in the split
    uncovered_steps: int = 0  # steps without a row, covered by the previous sub-instruction


def read_steps(data: str | Path, split: str) -> list[dict]:
    """``traj_id``, ``step`` and ``positive`` of every row of a built split, in shard order."""
    import pyarrow.parquet as pq

    from syfis.dataset import load_info, shards_on_disk

    load_info(data, missing_ok=True)  # a folder of another format is a clear error
    files = [p for p, name in shards_on_disk(data) if name.split == split]
    if not files:
        have = ", ".join(sorted({name.split for _, name in shards_on_disk(data)})) or "none"
        raise DataError(data, split, "no shards for this split", f"splits present: {have}")
    rows: list[dict] = []
    for path in files:
        rows.extend(pq.read_table(path, columns=["traj_id", "step", "positive"]).to_pylist())
    return rows


def _sentence(text: str) -> str:
    text = text.strip()
    return text[:1].upper() + text[1:] + ("" if text.endswith((".", "!", "?")) else ".")


def syfis_path_id(source_path_id: object) -> str:
    """The ``path_id`` of an exported SyFiS record: ``syfis-<source path_id>``. HAMT and DUET name
    instruction j of a record ``f"{path_id}_{j}"``, so a SyFiS file that kept R2R's path ids would
    replace R2R's instructions when the two are merged (``--aug``); R2R's ids are integers, and the dash
    leaves ``instr_id.split("_")`` two parts as those loaders expect. The source id stays in
    ``source_path_id``."""
    return f"syfis-{source_path_id}"


def syfis_trajectories(rows: Sequence[dict], trajectories: Sequence[dict]) -> SyfisTrajectories:
    """``rows`` (``traj_id``, ``step``, ``positive``) grouped into the ``trajectories`` records they came
    from (path, heading and scan are the file's; ``instructions`` becomes the one synthetic text)."""
    by_traj: dict[str, dict[int, str]] = {}
    for row in rows:
        by_traj.setdefault(str(row["traj_id"]), {})[int(row["step"])] = row["positive"]
    out = SyfisTrajectories()
    for rec in trajectories:
        steps = by_traj.get(str(rec["path_id"]))
        if not steps:
            out.no_rows += 1
            continue
        last = len(rec["path"]) - 1
        present = sorted(s for s in steps if 0 <= s <= last)
        subs, chunks = [], []
        for k, s in enumerate(present):
            end = present[k + 1] if k + 1 < len(present) else last  # a move covers its next viewpoint
            start = 0 if k == 0 else s  # steps before the first row belong to the first sub-instruction
            chunks.append((start, max(end, s)))
            subs.append(steps[s])
        out.uncovered_steps += len(rec["path"]) - len(present)
        text = " ".join(_sentence(t) for t in subs)
        record = {k: v for k, v in rec.items() if k != "instructions"}
        out.records.append({**record, "path_id": syfis_path_id(rec["path_id"]),
                            "source_path_id": rec["path_id"], "instructions": [text]})
        out.subs.append([subs])
        out.chunks.append([chunks])
    return out


def with_encodings(records: Sequence[dict], tokenizer) -> list[dict]:
    """``records`` with ``instr_encodings``: per instruction its WordPiece ids, [CLS] ... [SEP]."""
    out = []
    for rec in records:
        enc = [tokenizer.encode(bert_words(t), BERT_MAX_LEN).ids for t in rec["instructions"]]
        out.append({**rec, "instr_encodings": enc})
    return out


def with_fg(records: Sequence[dict], subs: Sequence[Sequence[Sequence[str]]],
            chunks: Sequence[Sequence[Sequence[tuple[int, int]]]]) -> list[dict]:
    """FG-R2R records: per instruction j, sub-instruction token lists ``subs[r][j]`` and 0-based
    inclusive ``chunks[r][j]`` (written 1-based, as FG-R2R does)."""
    out = []
    for rec, rec_subs, rec_chunks in zip(records, subs, chunks, strict=True):
        tokens = [[[w for w in bert_words(s) if w.isalnum()] for s in instr] for instr in rec_subs]
        views = [[[a + 1, b + 1] for a, b in instr] for instr in rec_chunks]
        out.append({**rec, "new_instructions": repr(tokens), "chunk_view": views})
    return out


def r2r_last_fg(records: Sequence[dict]) -> tuple[list, list]:
    """R2R-Last's sub-instructions: each instruction is one sentence, so one chunk over the whole path."""
    subs = [[[t] for t in rec["instructions"]] for rec in records]
    chunks = [[[(0, len(rec["path"]) - 1)] for _ in rec["instructions"]] for rec in records]
    return subs, chunks


def check_records(records: Sequence[dict], source: Path) -> None:
    """Every record has what the three loaders read, with a readable one-line error otherwise."""
    for i, rec in enumerate(records):
        missing = [k for k in ("scan", "path_id", "path", "heading", "instructions") if k not in rec]
        if missing:
            raise DataError(source, f"record {i}", f"lacks {', '.join(missing)}",
                            "export R2R-schema files (R2R, R4R, R2R-Last) or a built SyFiS split")


def write_records(records: Sequence[dict], out: Path) -> Path:
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(json.dumps(list(records)), out)
