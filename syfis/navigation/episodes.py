"""The R2R-schema episodes an agent navigates: read, checked against the graphs and the features, and
aligned with their FG-R2R sub-instructions.

The environment (:mod:`syfis.navigation.env`), training and evaluation all read episodes through
:func:`load_nav_episodes` / :func:`load_split`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from syfis.counts import Counts
from syfis.data.datadir import DataDir
from syfis.errors import DataError, ProblemSink
from syfis.features.stores import FeatureStore, feature_key
from syfis.text.vocab import instruction_words
from syfis.world.episodes import FgEpisode, check_episodes_against_graphs, read_episodes, read_fgr2r
from syfis.world.graph import NavGraph

# --- sub-instruction alignment (FG-R2R) -------------------------------------------------------------


def _same_word(lemma: str, word: str) -> bool:
    # FG-R2R tokens are lemmatised ("walked" -> "walk"): equal, or sharing a 3-letter stem.
    return lemma == word or (len(lemma) >= 3 and len(word) >= 3 and lemma[:3] == word[:3])


def align_sub_instructions(words: Sequence[str], subs: Sequence[Sequence[str]]) -> list[int]:
    """Sub-instruction index of every instruction word (-1 where nothing could be aligned).

    A monotone alignment maximising the number of matched words (LCS); unmatched words take the label
    of the previous matched word (the first ones the next), so each sub-instruction is one contiguous span.
    """
    lemmas = [(lemma, k) for k, sub in enumerate(subs) for lemma in sub]
    n, m = len(lemmas), len(words)
    if n == 0 or m == 0:
        return [-1] * m
    score = np.zeros((n + 1, m + 1), dtype=np.int32)
    for i in range(1, n + 1):
        lemma = lemmas[i - 1][0]
        for j in range(1, m + 1):
            best = max(score[i - 1, j], score[i, j - 1])
            if _same_word(lemma, words[j - 1]):
                best = max(best, score[i - 1, j - 1] + 1)
            score[i, j] = best
    labels = [-1] * m
    i, j = n, m
    while i > 0 and j > 0:
        if _same_word(lemmas[i - 1][0], words[j - 1]) and score[i, j] == score[i - 1, j - 1] + 1:
            labels[j - 1] = lemmas[i - 1][1]
            i, j = i - 1, j - 1
        elif score[i - 1, j] >= score[i, j - 1]:
            i -= 1
        else:
            j -= 1
    matched = [x for x in labels if x >= 0]
    if not matched:
        return labels
    current = matched[0]
    for j in range(m):
        if labels[j] >= 0:
            current = labels[j]
        labels[j] = current
    return labels


def sub_instruction_at(chunks: Sequence[tuple[int, int]], path_index: int) -> int:
    """The sub-instruction being followed at reference-path index ``path_index``.

    Chunks share boundary viewpoints; at a boundary the agent is about to follow the next chunk
    (start ≤ i < end), and at a chunk's last viewpoint with no later chunk it is that chunk.
    """
    for k, (start, end) in enumerate(chunks):
        if start <= path_index < end:
            return k
    for k in range(len(chunks) - 1, -1, -1):
        start, end = chunks[k]
        if start <= path_index <= end:
            return k
    return -1


# --- episodes -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NavEpisode:
    """One instruction to follow. ``chunks``/``word_labels`` are empty without FG-R2R alignment."""

    instr_id: str
    scan: str
    path: list[str]
    heading: float
    instruction: str
    words: list[str]
    chunks: list[tuple[int, int]] = field(default_factory=list)
    word_labels: list[int] = field(default_factory=list)

    @property
    def has_alignment(self) -> bool:
        return bool(self.chunks) and any(x >= 0 for x in self.word_labels)

    def sub_word_mask(self, path_index: int) -> np.ndarray | None:
        """0/1 over ``words``: the current sub-instruction's span, or None where there is no alignment."""
        if not self.has_alignment or path_index < 0:
            return None
        k = sub_instruction_at(self.chunks, path_index)
        if k < 0:
            return None
        mask = np.array([x == k for x in self.word_labels], dtype=np.float32)
        return mask if mask.any() else None


class SkipReport(Counts):
    """Counted reasons for leaving episodes out, with the first few examples of each."""

    def lines(self) -> list[str]:
        most_first = sorted(self.counts.items(), key=lambda item: -item[1])  # ties: first met first
        return [f"{n} skipped: {reason} (e.g. {'; '.join(self.examples.get(reason, []))})"
                for reason, n in most_first]


def _missing_feature_viewpoints(graph: NavGraph, features: FeatureStore) -> set[str]:
    return {vp for vp in graph.viewpoints if feature_key(graph.scan, vp) not in features}


def load_nav_episodes(
    file: str | Path,
    graphs: Mapping[str, NavGraph],
    features: FeatureStore,
    fg_file: str | Path | None = None,
    skips: SkipReport | None = None,
) -> tuple[list[NavEpisode], SkipReport]:
    """Instructions of an R2R-schema file (R2R, R4R, R2R-Last, augmentation) that can be navigated.

    Left out, counted by reason: records that do not parse, paths that disagree with the graphs,
    and episodes from whose start a viewpoint without features is reachable (the agent could walk there).
    With ``fg_file`` (FG-R2R), instructions get their sub-instruction chunks and word alignment.
    """
    file = Path(file)
    skips = skips or SkipReport()
    sink = ProblemSink(strict=False)
    episodes = read_episodes(file, sink, require_path=True)
    check_episodes_against_graphs(episodes, graphs, file, sink)
    bad_paths = set()
    for problem in sink.errors:
        # graph problems name records "path_id X[ step k]"; unparsable records never became episodes
        if problem.record.startswith("path_id "):
            bad_paths.add(problem.record.split(" step")[0])
        skips.add(f"episode does not match the data: {problem.reason}"[:120], f"{file.name} {problem.record}")
    fg: dict[str, FgEpisode] = {}
    if fg_file is not None and Path(fg_file).is_file():
        fg_episodes, _problems = read_fgr2r(fg_file)
        fg = {ep.path_id: ep for ep in fg_episodes}
    missing_cache: dict[str, set[str]] = {}
    out: list[NavEpisode] = []
    for ep in episodes:
        if f"path_id {ep.path_id}" in bad_paths:
            continue
        graph = graphs[ep.scan]
        if ep.scan not in missing_cache:
            missing_cache[ep.scan] = _missing_feature_viewpoints(graph, features)
        missing = missing_cache[ep.scan]
        if missing:
            reach = graph.distances_from(ep.path[0])
            reachable_missing = [vp for vp in missing if np.isfinite(reach[graph.index[vp]])]
            if reachable_missing:
                for j in range(len(ep.instructions)):
                    skips.add(
                        f"a viewpoint reachable from the start has no features in {features.path.name}",
                        f"{file.name} {ep.instr_id(j)}: {ep.scan}_{sorted(reachable_missing)[0]}",
                    )
                continue
        fg_ep = fg.get(ep.path_id)
        for j, text in enumerate(ep.instructions):
            words = instruction_words(text)
            chunks: list[tuple[int, int]] = []
            labels: list[int] = []
            if fg_ep is not None and fg_ep.path == ep.path and j < len(fg_ep.chunks) and fg_ep.chunks[j]:
                chunks = list(fg_ep.chunks[j])
                labels = align_sub_instructions(words, fg_ep.sub_instructions[j])
            out.append(
                NavEpisode(ep.instr_id(j), ep.scan, list(ep.path), ep.heading, text, words, chunks, labels)
            )
    return out, skips


def load_split(
    data: DataDir, split: str, features: FeatureStore, skips: SkipReport, graphs, dataset: str = "r2r",
    file: Path | None = None,
) -> list[NavEpisode]:
    """The navigable episodes of ``dataset``'s ``split`` (or of ``file``), with their FG chunks if any."""
    file = Path(file) if file is not None else data.episodes_file(dataset, split)
    if not file.is_file():
        hint = f"splits here: {', '.join(data.splits())}"
        if dataset != "r2r":
            hint = f"derive it: syfis derive {dataset} --split {split} --data-dir {data.root}"
        raise DataError(file, "", f"no {dataset} file for split {split!r}", hint)
    episodes, _ = load_nav_episodes(file, graphs, features, data.fg_beside(file), skips)
    return episodes
