"""Landmark sets of one step (docs/design.md §5, the paper's naming).

For a step at viewpoint v whose target view is t: T = labels(t); O = the union of the labels of the
other candidates' views, leaving out every candidate whose view *is* t (it shows the same image and
distinguishes nothing).

- distinctive = T ∖ O, in T's rank order — the positive's landmark is its first element;
- hard negatives = T ∩ O (nondistinctive), in T's rank order;
- easy negatives = O ∖ T (irrelevant), sorted.

At the STOP step t is the agent's view at the final viewpoint and every candidate there counts.
The authors' scripts call T ∩ O "soft" and O ∖ T "hard"; syfis keeps the paper's names.

Everything here is pure; the sets of a step depend only on (scan, viewpoint, t), so callers compute
them once per distinct key.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

NO_DISTINCTIVE_POLICIES = ("top1", "skip")

# Why a step gets no positive landmark. These names appear in meta/info.json and the build summary.
REASON_VIEW_NOT_DETECTED = "target_view_not_detected"
REASON_CANDIDATE_NOT_DETECTED = "candidate_view_not_detected"
REASON_NO_LANDMARKS = "target_view_has_no_landmarks"
REASON_NO_DISTINCTIVE = "no_distinctive_landmark"


@dataclass(frozen=True)
class LandmarkSets:
    """T with its scores, and the three paper sets derived from T and O."""

    target: tuple[str, ...]
    target_scores: tuple[float, ...]
    distinctive: tuple[str, ...]
    hard: tuple[str, ...]
    easy: tuple[str, ...]


@dataclass(frozen=True)
class Positive:
    """The landmark a step's positive names, or why there is none.

    ``hard_pool`` is the hard negatives the step may draw from: T ∩ O without the positive's own
    landmark (under ``top1`` the fallback landmark is itself in T ∩ O).
    """

    landmark: str | None
    fallback: bool
    reason: str | None
    hard_pool: tuple[str, ...]
    easy_pool: tuple[str, ...]


def other_views(candidate_views: Sequence[int], target_view: int) -> list[int]:
    """The distinct views of the candidates that are not in the target's own view, ascending."""
    return sorted({v for v in candidate_views if v != target_view})


def landmark_sets(
    target_labels: Sequence[str], target_scores: Sequence[float], other_labels: Iterable[Sequence[str]]
) -> LandmarkSets:
    """T, T ∖ O, T ∩ O and O ∖ T from T (rank order, with scores) and the other views' labels."""
    first_score: dict[str, float] = {}
    for label, score in zip(target_labels, target_scores, strict=True):
        first_score.setdefault(label, float(score))
    target = tuple(first_score)
    others: set[str] = set()
    for labels in other_labels:
        others.update(labels)
    return LandmarkSets(
        target=target,
        target_scores=tuple(first_score[label] for label in target),
        distinctive=tuple(label for label in target if label not in others),
        hard=tuple(label for label in target if label in others),
        easy=tuple(sorted(others.difference(target))),
    )


def check_policy(policy: str) -> None:
    if policy not in NO_DISTINCTIVE_POLICIES:
        raise ValueError(f"no-distinctive policy must be one of {NO_DISTINCTIVE_POLICIES}, got {policy!r}")


def choose_positive(sets: LandmarkSets, policy: str) -> Positive:
    """The positive's landmark under the no-distinctive ``policy`` (``top1`` or ``skip``)."""
    check_policy(policy)
    if not sets.target:
        return Positive(None, False, REASON_NO_LANDMARKS, (), ())
    if sets.distinctive:
        return Positive(sets.distinctive[0], False, None, sets.hard, sets.easy)
    if policy == "skip":
        return Positive(None, False, REASON_NO_DISTINCTIVE, (), ())
    best = sets.target[0]
    return Positive(best, True, None, tuple(h for h in sets.hard if h != best), sets.easy)


ViewLabels = Callable[[int], "tuple[Sequence[str], Sequence[float]] | None"]


def step_positive(
    view_labels: ViewLabels, candidate_views: Sequence[int], target_view: int, policy: str
) -> tuple[LandmarkSets | None, Positive]:
    """Sets and positive of a step from ``view_labels(ix) -> (labels, scores) | None``.

    ``None`` from ``view_labels`` means the view was never detected (e.g. its image is missing):
    the step is then skipped with a reason rather than built from a partial O.
    """
    target = view_labels(target_view)
    if target is None:
        return None, Positive(None, False, REASON_VIEW_NOT_DETECTED, (), ())
    others = []
    for ix in other_views(candidate_views, target_view):
        found = view_labels(ix)
        if found is None:
            return None, Positive(None, False, REASON_CANDIDATE_NOT_DETECTED, (), ())
        others.append(found[0])
    sets = landmark_sets(target[0], target[1], others)
    return sets, choose_positive(sets, policy)
