"""SyFiS shards -> translator examples -> padded batches.

Every (trajectory, step) row of a split is one example (the authors' release supervised only each
trajectory's first viewpoint). An example holds the step's texts (positive, anchor, real negatives) as
token ids and the step's candidate views. Candidate views are the row's ``candidate_views`` (the
pointIds of its candidates) plus its ``target_view`` when that is not one of them (the STOP step, whose
landmark is in the agent's own view). Angle features use each view's centre relative to the agent's
view — the same rule for every candidate, so no candidate (e.g. the target) is told apart by its angle.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from syfis.counts import Counts
from syfis.errors import DataError
from syfis.features.stores import FeatureStore, feature_key, view_angle_table
from syfis.text.vocab import BOS_ID, EOS_ID, PAD_ID

REQUIRED_COLUMNS = ("scan", "viewpoint", "step", "agent_view", "target_view", "verb", "landmark",
                    "positive", "anchor", "negatives", "candidate_views")
OPTIONAL_COLUMNS = ("traj_id", "category", "fallback")

SKIP_NO_FEATURES = "no features for viewpoint"
SKIP_EMPTY_POSITIVE = "empty positive"


def shard_files(data_dir: str | Path, split: str) -> list[Path]:
    """The complete shards of one split under ``DATA/data/`` (temporary partial files are not shards)."""
    from syfis import dataset

    data_dir = Path(data_dir)
    folder = data_dir / dataset.DATA_DIR
    if not folder.is_dir():
        raise DataError(data_dir, "", "not a SyFiS dataset: it has no data/ folder",
                        "build one with `syfis build --split SPLIT --out DIR`")
    dataset.load_info(data_dir, missing_ok=True)  # a folder of another format is a clear error
    found: dict[str, list[Path]] = {}
    for p, name in dataset.shards_on_disk(data_dir):
        found.setdefault(name.split, []).append(p)
    if split not in found:
        have = ", ".join(sorted(found)) or "none"
        raise DataError(folder, split, "no shards for this split", f"splits present: {have}")
    return found[split]


def read_rows(data_dir: str | Path, split: str) -> list[dict]:
    """Rows of a split (needed columns only), in shard order; missing columns are an error."""
    import pyarrow.parquet as pq

    rows: list[dict] = []
    for path in shard_files(data_dir, split):
        names = set(pq.read_schema(path).names)
        missing = [c for c in REQUIRED_COLUMNS if c not in names]
        if missing:
            raise DataError(path, "", f"shard lacks columns the translator needs: {', '.join(missing)}",
                            "rebuild the dataset with a current `syfis build`")
        columns = list(REQUIRED_COLUMNS) + [c for c in OPTIONAL_COLUMNS if c in names]
        rows.extend(pq.read_table(path, columns=columns).to_pylist())
    return rows


def texts_of(rows: list[dict]) -> list[str]:
    """Every text of the rows: for building the vocabulary."""
    out: list[str] = []
    for r in rows:
        out.extend(t for t in (r["positive"], r["anchor"], r["verb"], r["landmark"]) if t)
        out.extend(n["text"] for n in (r["negatives"] or []) if n and n.get("text"))
    return out


@dataclass
class Example:
    name: str  # "traj_id/step" (or scan/viewpoint/step), to report skipped steps by name
    key: str  # feature key "{scan}_{viewpoint}"
    agent_view: int
    views: list[int]
    positive: list[int]  # word ids, no BOS/EOS
    anchor: list[int]  # empty when the row has none
    negatives: list[list[int]]
    negative_kinds: list[str]  # "hard" (T∩O) / "easy" (O∖T), per negative
    verb: list[int]
    landmark: list[int]
    fallback: bool = False  # the landmark is the target's best label, not a distinctive one


@dataclass
class SkipReport(Counts):
    """Steps left out, by reason, with the first few names of each."""

    max_examples: int = 5
    kept: int = 0
    fallback: int = 0  # kept steps whose positive has no distinctive landmark (SIG only by default)

    def lines(self) -> list[str]:
        return [f"skipped {n} step(s): {reason} (e.g. {', '.join(self.examples[reason])})"
                for reason, n in sorted(self.counts.items())]

    def to_dict(self) -> dict:
        return {"kept": self.kept, "fallback": self.fallback, "skipped": dict(self.counts),
                "skipped_examples": self.examples}


def _row_name(row: dict) -> str:
    traj = row.get("traj_id") or f"{row['scan']}/{row['viewpoint']}"
    return f"{traj}/step {row['step']}"


def build_examples(rows: list[dict], vocab, features: FeatureStore,
                   max_len: int = 32) -> tuple[list[Example], SkipReport]:
    """Examples of the rows whose viewpoint has features; the others are counted and named.

    ``vocab``: a :class:`Vocab` or a ``TextCodec`` (anything with ``encode(text) -> ids``)."""
    report = SkipReport()
    examples: list[Example] = []
    limit = max_len - 1  # room for BOS / EOS

    def ids(text: str | None) -> list[int]:
        return vocab.encode(text)[:limit] if text else []

    for row in rows:
        name = _row_name(row)
        key = feature_key(row["scan"], row["viewpoint"])
        if key not in features:
            report.add(SKIP_NO_FEATURES, f"{name} ({key})")
            continue
        positive = ids(row["positive"])
        if not positive:
            report.add(SKIP_EMPTY_POSITIVE, name)
            continue
        views = [int(v) for v in (row["candidate_views"] or [])]
        if int(row["target_view"]) not in views:
            views.append(int(row["target_view"]))
        real = [n for n in (row["negatives"] or []) if n and n.get("text") and ids(n["text"])]
        examples.append(Example(name=name, key=key, agent_view=int(row["agent_view"]), views=views,
                                positive=positive, anchor=ids(row["anchor"]),
                                negatives=[ids(n["text"]) for n in real],
                                negative_kinds=[str(n.get("kind") or "") for n in real],
                                verb=ids(row["verb"]), landmark=ids(row["landmark"]),
                                fallback=bool(row.get("fallback"))))
    report.kept = len(examples)
    report.fallback = sum(ex.fallback for ex in examples)
    return examples, report


class TranslatorDataset:
    """A map-style dataset (torch ``Dataset`` protocol) reading view features lazily per item.

    The features of the last ``cache_size`` viewpoints are kept per process (a viewpoint serves many
    steps); a pickled copy (a DataLoader worker) starts with an empty cache.
    """

    def __init__(self, examples: list[Example], features: FeatureStore, cache_size: int = 2048) -> None:
        self.examples = examples
        self.features = features
        self.cache_size = cache_size
        self._cache: OrderedDict[str, np.ndarray] = OrderedDict()

    def __len__(self) -> int:
        return len(self.examples)

    def _views_of(self, key: str) -> np.ndarray:
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        value = self.features[key]
        if self.cache_size > 0:
            self._cache[key] = value
            if len(self._cache) > self.cache_size:
                self._cache.popitem(last=False)
        return value

    def __getitem__(self, i: int) -> dict:
        ex = self.examples[i]
        visual = self._views_of(ex.key)[ex.views]
        angles = view_angle_table()[ex.agent_view, ex.views]
        return {"example": ex, "views": np.concatenate([visual, angles], axis=1).astype(np.float32)}

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_cache"] = OrderedDict()
        return state


def _pad(seqs: list[list[int]], length: int, pad: int = PAD_ID) -> np.ndarray:
    out = np.full((len(seqs), length), pad, dtype=np.int64)
    for i, s in enumerate(seqs):
        out[i, : len(s)] = s
    return out


@dataclass(frozen=True)
class Collate:
    """Pad a list of items into the tensors of one batch.

    Texts are laid out per step as [positive, anchor?, negatives...]; only real texts are encoded, each
    as ``[bos] text`` (``[bos] text [eos]`` with ``close_text``: a BERT-style encoder reads
    ``[CLS] ... [SEP]`` as the agent's instructions are encoded; the [eos] position then has no target).
    ``text_step`` maps each text to its step; ``anchor_row`` / ``negative_rows`` (-1 where absent) and
    ``negative_mask`` say which texts form the DSL triples. A ``fallback`` step (its positive has no
    distinctive landmark) forms none unless ``dsl_fallback``: the paper's positive is distinctive.
    """

    pad: int = PAD_ID
    bos: int = BOS_ID
    eos: int = EOS_ID
    close_text: bool = False
    dsl_fallback: bool = False

    def __call__(self, items: list[dict]) -> dict:
        return _collate(items, self)


collate = Collate()  # the words-mode layout with the paper's DSL positives


def collate_for(vocab, close_text: bool, dsl_fallback: bool) -> Collate:
    return Collate(vocab.pad_id, vocab.bos_id, vocab.eos_id, close_text, dsl_fallback)


def _collate(items: list[dict], spec: Collate) -> dict:
    import torch

    b = len(items)
    c = max(len(it["example"].views) for it in items)
    d = items[0]["views"].shape[1]
    feats = np.zeros((b, c, d), dtype=np.float32)
    cand_mask = np.zeros((b, c), dtype=bool)
    k = max(len(it["example"].negatives) for it in items)
    texts: list[list[int]] = []
    text_step: list[int] = []
    positive_rows, anchor_rows = [], []
    negative_rows = np.full((b, max(k, 1)), -1, dtype=np.int64)
    targets: list[list[int]] = []
    for i, it in enumerate(items):
        ex = it["example"]
        n = len(ex.views)
        feats[i, :n] = it["views"]
        cand_mask[i, :n] = True
        positive_rows.append(len(texts))
        close = [spec.eos] if spec.close_text else []
        texts.append([spec.bos] + ex.positive + close)
        targets.append(ex.positive + [spec.eos])
        text_step.append(i)
        if ex.anchor:
            anchor_rows.append(len(texts))
            texts.append([spec.bos] + ex.anchor + close)
            text_step.append(i)
        else:
            anchor_rows.append(-1)
        for j, neg in enumerate(ex.negatives):
            negative_rows[i, j] = len(texts)
            texts.append([spec.bos] + neg + close)
            text_step.append(i)
    length = max(len(t) for t in texts)
    tokens = _pad(texts, length, spec.pad)
    anchor = np.asarray(anchor_rows, dtype=np.int64)
    negative_mask = (negative_rows >= 0) & (anchor[:, None] >= 0)
    if not spec.dsl_fallback:
        negative_mask &= ~np.asarray([it["example"].fallback for it in items], dtype=bool)[:, None]
    return {
        "tokens": torch.from_numpy(tokens),
        "token_mask": torch.from_numpy(tokens != spec.pad),
        "targets": torch.from_numpy(_pad(targets, length, spec.pad)),
        "text_step": torch.tensor(text_step, dtype=torch.long),
        "positive_rows": torch.tensor(positive_rows, dtype=torch.long),
        "anchor_rows": torch.from_numpy(anchor),
        "negative_rows": torch.from_numpy(negative_rows),
        "negative_mask": torch.from_numpy(negative_mask),
        "cand_feats": torch.from_numpy(feats),
        "cand_mask": torch.from_numpy(cand_mask),
        "verbs": [it["example"].verb for it in items],
        "landmarks": [it["example"].landmark for it in items],
        "fallback": [it["example"].fallback for it in items],
        "pad_id": spec.pad,
        "negative_kinds": [it["example"].negative_kinds for it in items],
    }


def make_loader(dataset: TranslatorDataset, sampler, num_workers: int, seed: int, collate_fn=collate):
    """A DataLoader of padded batches over ``sampler``'s index lists (training and evaluation alike)."""
    import torch
    from torch.utils.data import DataLoader

    # an explicit generator keeps DataLoader off the global RNG (dropout's), which exact resume relies on
    return DataLoader(dataset, batch_sampler=sampler, collate_fn=collate_fn, num_workers=num_workers,
                      generator=torch.Generator().manual_seed(seed), persistent_workers=False)


def source_instructions(data_dir: str | Path, split: str = "val_unseen") -> tuple[Path, list[str]] | None:
    """The R2R instructions of ``split`` in the data dir a SyFiS dataset was built from (its
    ``meta/info.json``), or None when that is not known or not there."""
    from syfis.data.datadir import DataDir
    from syfis.dataset import load_info
    from syfis.world.episodes import read_episodes

    try:
        info = load_info(data_dir, missing_ok=True)
    except DataError:  # a damaged or foreign info.json: nothing to measure
        return None
    for built in (info.splits.values() if info is not None else ()):
        root = built.input_path("data_dir", data_dir)  # recorded portably (~/…, relative to the dataset)
        if root is None or not root.is_dir():
            continue
        try:
            file = DataDir.open(root).r2r_file(split)
        except Exception:  # a data dir that moved or lost its r2r/ folder: nothing to measure
            continue
        if file.is_file():
            return file, [t for ep in read_episodes(file) for t in ep.instructions]
    return None
