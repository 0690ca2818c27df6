"""The human instructions behind a built step: R2R text and, where FG-R2R covers it, the sub-instruction.

A built row names its trajectory by ``path_id`` (R2R's id); the instruction text lives in the R2R-format
file the build read. Lookup is by (split, path_id), from ``--data-dir`` (``r2r/R2R_<split>.json`` and
``fgr2r/FGR2R_<split>.json``) or from the trajectories file recorded in ``meta/info.json``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from syfis.data.datadir import DataDir
from syfis.errors import SyfisError
from syfis.world.episodes import Episode, read_episodes, read_fgr2r


@dataclass(frozen=True)
class StepContext:
    """The instructions of a step's path; ``sub_instructions[j]`` is instruction j's chunk at this step."""

    instructions: list[str]
    sub_instructions: list[str | None]


def mention_pattern(word: str) -> re.Pattern:
    """Whole-word, case-insensitive, with plain plurals: "kitchen" matches "Kitchen" and "kitchens"."""
    return re.compile(rf"\b{re.escape(word.strip())}(?:s|es)?\b", re.IGNORECASE)


def chunk_of_step(chunks: list[tuple[int, int]], step: int, num_viewpoints: int) -> int | None:
    """Index of the FG-R2R chunk that covers the move leaving viewpoint ``step`` (STOP: the last chunk).

    Chunks are inclusive viewpoint ranges sharing their boundaries, so the move leaving viewpoint k
    belongs to the chunk with ``start <= k < end``; a one-viewpoint chunk ``(k, k)`` covers k itself.
    """
    if not chunks:
        return None
    if step >= num_viewpoints - 1:
        return len(chunks) - 1
    for i, (start, end) in enumerate(chunks):
        if start <= step < end or start == end == step:
            return i
    return None


class InstructionIndex:
    """Episodes by (split, path_id), loaded lazily per split."""

    def __init__(
        self, data_dir: str | Path | None = None, trajectories: dict[str, Path] | None = None
    ) -> None:
        self.data = DataDir(Path(data_dir)) if data_dir is not None else None
        self.trajectories = dict(trajectories or {})
        self._episodes: dict[str, dict[str, Episode]] = {}
        self._fg: dict[str, dict[str, object]] = {}

    def available(self) -> bool:
        return self.data is not None or bool(self.trajectories)

    def _file_for(self, split: str) -> tuple[Path, bool] | None:
        """The split's instruction file and whether it must have instructions (R2R) or may not (a
        trajectory file the build read, e.g. `syfis paths` output: read by the build's own rule)."""
        if split in self.trajectories and Path(self.trajectories[split]).is_file():
            return Path(self.trajectories[split]), False
        if self.data is not None and self.data.r2r_file(split).is_file():
            return self.data.r2r_file(split), True
        return None

    def episodes(self, split: str) -> dict[str, Episode]:
        if split not in self._episodes:
            found = self._file_for(split)
            self._episodes[split] = {} if found is None else {
                ep.path_id: ep for ep in read_episodes(found[0], require_instructions=found[1])
            }
            fg: dict[str, object] = {}
            if self.data is not None and self.data.fgr2r_file(split).is_file():
                fg = {ep.path_id: ep for ep in read_fgr2r(self.data.fgr2r_file(split))[0]}
            self._fg[split] = fg
        return self._episodes[split]

    def context(
        self, split: str, path_id: str, step: int, instructions: list[str] | None = None
    ) -> StepContext | None:
        """The step's instructions (``instructions`` when the row carries them) and FG-R2R chunks."""
        episode = self.episodes(split).get(str(path_id)) if self.available() else None
        if instructions is None:
            if episode is None:
                return None
            instructions = list(episode.instructions)
        fg = self._fg.get(split, {}).get(str(path_id))
        subs: list[str | None] = []
        for j in range(len(instructions)):
            text = None
            if fg is not None and j < len(fg.chunks):
                k = chunk_of_step(fg.chunks[j], step, len(fg.path))
                if k is not None and k < len(fg.sub_instructions[j]):
                    text = " ".join(fg.sub_instructions[j][k])
            subs.append(text)
        return StepContext(list(instructions), subs)

    def paths_mentioning(self, split: str, word: str) -> set[str]:
        """path_ids of the split whose instructions (any of them) mention ``word``."""
        pattern = mention_pattern(word)
        return {
            pid
            for pid, ep in self.episodes(split).items()
            if any(pattern.search(text) for text in ep.instructions)
        }


def rows_mentioning(table, word: str, index: InstructionIndex | None = None):
    """Boolean mask: the row's instructions mention ``word`` (from the ``instructions`` column, else R2R).

    Trajectories repeat their instructions on every step, so each distinct trajectory is tested once.
    """
    import numpy as np

    pattern = mention_pattern(word)
    splits = table.column("split").to_pylist()
    paths = [str(p) for p in table.column("path_id").to_pylist()]
    if "instructions" in table.column_names:
        verdict: dict[tuple[str, str], bool] = {}
        texts = table.column("instructions").to_pylist()
        for key, instr in zip(zip(splits, paths, strict=True), texts, strict=True):
            if key not in verdict:
                verdict[key] = any(pattern.search(t) for t in instr or [])
        keys = zip(splits, paths, strict=True)
        return np.fromiter((verdict[k] for k in keys), dtype=bool, count=table.num_rows)
    if index is None or not index.available():
        raise SyfisError(
            "--mentions needs the instructions: this dataset has no 'instructions' column, so pass "
            "--data-dir (the folder the build read)"
        )
    mentioned = {s: index.paths_mentioning(s, word) for s in set(splits)}
    return np.fromiter(
        (p in mentioned[s] for s, p in zip(splits, paths, strict=True)), dtype=bool, count=table.num_rows
    )
