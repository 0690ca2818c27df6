"""The third layer of `syfis inspect --validate`: each row's values, pure over one shard's table.

Two passes. The column checks run vectorised over Arrow / numpy: view indices 0–35, known categories,
``step < num_steps``, ``next_viewpoint`` null exactly at STOP, move geometry in range, one row per
(traj_id, step). The row checks are one Python pass that reads like docs/design.md §5, per row in this
order: the texts (positive = template of verb and landmark, an anchor with the positive's landmark and
another verb), the landmark sets (disjoint; the landmark the best distinctive one unless ``fallback``),
the negatives (differ from the positive and the anchor, from the set their kind names), and the target
view (the next viewpoint among the candidates, labels and scores in rank order).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from syfis.dataset import DEFAULT_TEMPLATE
from syfis.inspect.stats import CATEGORIES, NEGATIVE_KINDS
from syfis.world.geometry import NUM_VIEWS

# the columns the row pass reads for every row; ``target_labels`` and ``num_negatives`` when present
ROW_COLUMNS = ("category", "verb", "landmark", "positive", "anchor", "negatives", "distinctive", "hard",
               "easy", "fallback", "next_viewpoint", "candidates", "candidate_views", "target_view",
               "target_scores")
OPTIONAL_ROW_COLUMNS = ("target_labels", "num_negatives", "tier")
# --landmark-rule default (docs/build.md "Landmark tiers"): the tiers whose landmark is T's own label,
# those whose landmark is distinctive (fallback false) and those that are not (fallback true).
TARGET_TIERS = ("target", "target_nondistinctive")
DISTINCTIVE_TIERS = ("room", "target", "beside")
FALLBACK_TIERS = ("room_nondistinctive", "target_nondistinctive", "motion_only")

Flag = Callable[[str], None]


def check_rows(
    table, split: str | None, template: str | None = DEFAULT_TEMPLATE, max_negatives: int | None = None
) -> Iterable[tuple[str, list[int]]]:
    """(what is wrong, row numbers) for every value check that some rows fail. Pure over the table."""
    yield from _column_checks(table, split)
    yield from _row_checks(table, template, max_negatives)


def verb_of_sentence(template: str, sentence: str, landmark: str) -> str | None:
    """The verb that ``template`` filled in to make ``sentence`` with ``landmark``; None if it cannot have.

    Fixing the landmark first makes this exact even when verbs and landmarks are both several words.
    """
    pre, _, post = template.replace("{landmark}", landmark).partition("{verb}")
    if len(sentence) <= len(pre) + len(post) or not (sentence.startswith(pre) and sentence.endswith(post)):
        return None
    return sentence[len(pre) : len(sentence) - len(post)]


def _rows(mask) -> list[int]:
    import numpy as np

    return np.flatnonzero(mask).tolist()


def _column_checks(table, split: str | None) -> Iterable[tuple[str, list[int]]]:
    import numpy as np
    import pyarrow.compute as pc

    n = table.num_rows
    col = table.column

    def np_of(name, fill=None):
        values = col(name)
        if fill is not None:
            values = values.fill_null(fill)
        return values.to_numpy(zero_copy_only=False) if n else np.zeros(0)

    if split is not None:
        yield f"split column is not {split!r} (the shard's split)", _rows(np_of("split", "") != split)

    for name in ("agent_view", "target_view"):
        values = col(name)
        bad = values.is_null().to_numpy(zero_copy_only=False)
        v = np_of(name, -1)
        yield f"{name} is not a view index 0–{NUM_VIEWS - 1}", _rows(bad | (v < 0) | (v >= NUM_VIEWS))
    views = col("candidate_views").combine_chunks()
    flat_views = pc.list_flatten(views).fill_null(-1).to_numpy(zero_copy_only=False)
    parents = pc.list_parent_indices(views).to_numpy()
    yield (
        f"candidate_views holds a view index outside 0–{NUM_VIEWS - 1}",
        _rows(np.bincount(parents[(flat_views < 0) | (flat_views >= NUM_VIEWS)], minlength=n) > 0),
    )

    category = np_of("category", "")
    yield f"category is not one of {', '.join(CATEGORIES)}", _rows(~np.isin(category, CATEGORIES))

    step, num_steps = np_of("step", -1), np_of("num_steps", -1)
    yield "step is outside 0…num_steps−1", _rows((step < 0) | (step >= num_steps))
    is_stop = category == "STOP"
    no_next = col("next_viewpoint").is_null().to_numpy(zero_copy_only=False)
    yield "next_viewpoint is null on a move that is not STOP", _rows(no_next & ~is_stop)
    yield "next_viewpoint is set on a STOP step", _rows(~no_next & is_stop)
    yield "STOP is not the last step of its trajectory", _rows(is_stop & (step != num_steps - 1))
    yield "the last step of a trajectory is not STOP", _rows(~is_stop & (step == num_steps - 1))

    # A STOP step has no move, so its geometry may be null; every move has one, within range.
    for name, limit in (("rel_heading_deg", 180), ("elevation_deg", 90)):
        values = np_of(name, np.nan).astype(np.float64)
        missing = np.isnan(values)
        yield f"{name} is null on a move", _rows(missing & ~is_stop)
        yield (
            f"{name} is outside [-{limit}, {limit}]",
            _rows(~missing & ((values < -limit) | (values > limit))),
        )

    cand_len = (
        pc.list_value_length(col("candidates").combine_chunks()).fill_null(0).to_numpy(zero_copy_only=False)
    )
    view_len = pc.list_value_length(views).fill_null(0).to_numpy(zero_copy_only=False)
    yield "candidates and candidate_views differ in length", _rows(cand_len != view_len)

    dup = table.select(["traj_id", "step"]).group_by(["traj_id", "step"]).aggregate([("step", "count")])
    repeated = dup.filter(pc.greater(dup.column("step_count"), 1))
    if repeated.num_rows:
        keys = set(
            zip(repeated.column("traj_id").to_pylist(), repeated.column("step").to_pylist(), strict=True)
        )
        pairs = zip(col("traj_id").to_pylist(), col("step").to_pylist(), strict=True)
        yield "(traj_id, step) appears more than once", [i for i, k in enumerate(pairs) if k in keys]


def _row_checks(table, template: str | None, max_negatives: int | None) -> Iterable[tuple[str, list[int]]]:
    """Row-wise set logic in one Python pass: cheap next to reading the shard."""
    template = template if template and "{verb}" in template else None
    names = ROW_COLUMNS + tuple(name for name in OPTIONAL_ROW_COLUMNS if name in table.column_names)
    columns = [table.column(name).to_pylist() for name in names]
    found: dict[str, list[int]] = {}  # in the order problems are first met
    for r, values in enumerate(zip(*columns, strict=True)):
        row = dict(zip(names, values, strict=True))
        problems: list[str] = []
        flag = problems.append
        _check_texts(row, template, flag)
        _check_landmark_sets(row, flag)
        _check_negatives(row, max_negatives, flag)
        _check_target(row, flag)
        for what in problems:
            found.setdefault(what, []).append(r)
    yield from found.items()


def _check_texts(row: dict, template: str | None, flag: Flag) -> None:
    landmark, positive, anchor, verb = row["landmark"], row["positive"], row["anchor"], row["verb"]
    if row.get("tier") == "motion_only":  # the phrase alone, no landmark
        if landmark:
            flag("a motion-only row names a landmark")
        if not positive or positive != verb:
            flag("a motion-only row's positive is not its phrase")
        if anchor is not None and anchor == positive:
            flag("anchor equals the positive (it needs a different verb)")
        return
    if not landmark:
        flag("landmark is empty")
    if not verb:
        flag("verb is empty")
    if not positive:
        flag("positive is empty")
    elif template and landmark and verb and positive != template.format(verb=verb, landmark=landmark):
        flag(f"positive is not the template {template!r} of the row's verb and landmark")
    if anchor is not None:
        if anchor == positive:
            flag("anchor equals the positive (it needs a different verb)")
        elif template and landmark:
            anchor_verb = verb_of_sentence(template, anchor, landmark)
            if anchor_verb is None:
                flag("anchor does not use the positive's landmark")
            elif anchor_verb == verb:
                flag("anchor has the positive's verb")
        elif landmark and landmark not in anchor:
            flag("anchor does not use the positive's landmark")


def _check_landmark_sets(row: dict, flag: Flag) -> None:
    distinctive, hard, easy = (row[k] or [] for k in ("distinctive", "hard", "easy"))
    if set(distinctive) & set(hard) or set(distinctive) & set(easy) or set(hard) & set(easy):
        flag("distinctive, hard and easy landmark sets overlap")
    tier = row.get("tier")
    if tier is not None:
        _check_tier(row, tier, distinctive, hard, flag)
        return
    if row["fallback"]:
        if distinctive:
            flag("fallback is true but the step has distinctive landmarks")
    elif not distinctive:
        flag("no distinctive landmark and fallback is false")
    elif row["landmark"] != distinctive[0]:
        flag("landmark is not the best-ranked distinctive landmark")


def _check_tier(row: dict, tier: str, distinctive: list, hard: list, flag: Flag) -> None:
    from syfis.dataset import LANDMARK_TIERS

    if tier not in LANDMARK_TIERS:
        flag(f"tier is not one of {', '.join(LANDMARK_TIERS)}")
    if tier in DISTINCTIVE_TIERS and row["fallback"]:
        flag(f"fallback is true on a row of the distinctive tier {tier}")
    if tier in FALLBACK_TIERS and not row["fallback"]:
        flag(f"fallback is false on a row of the tier {tier}")
    if tier == "target" and row["landmark"] not in distinctive:
        flag("a target-tier landmark is not among the distinctive landmarks")
    if tier == "target_nondistinctive" and (distinctive or row["landmark"] not in hard):
        flag("a target_nondistinctive row has distinctive landmarks or a landmark outside hard")
    if tier == "stairs" and row["landmark"] != "stairs":
        flag("a stairs-tier row's landmark is not 'stairs'")


def _check_negatives(row: dict, max_negatives: int | None, flag: Flag) -> None:
    landmark, positive, anchor = row["landmark"], row["positive"], row["anchor"]
    negatives = row["negatives"] or []
    hard, easy = row["hard"] or [], row["easy"] or []
    if max_negatives is not None and len(negatives) > max_negatives:
        flag(f"more than {max_negatives} negatives")
    texts = []
    for neg in negatives:
        text, neg_landmark, kind = neg.get("text"), neg.get("landmark"), neg.get("kind")
        texts.append(text)
        if not text:
            flag("a negative has empty text")
        elif text == positive:
            flag("a negative equals the positive")
        elif anchor is not None and text == anchor:
            flag("a negative equals the anchor")
        if neg_landmark == landmark:
            flag("a negative uses the positive's landmark")
        if kind not in NEGATIVE_KINDS:
            flag(f"a negative's kind {kind!r} is not one of {', '.join(NEGATIVE_KINDS)}")
        elif neg_landmark not in (hard if kind == "hard" else easy) and not _other_room(row, kind):
            flag(f"a {kind} negative's landmark is not in the step's {kind} set")
    if len(set(texts)) != len(texts):
        flag("two negatives have the same text")
    if "num_negatives" in row and row["num_negatives"] != len(negatives):
        flag("num_negatives differs from the number of negatives stored")


def _other_room(row: dict, kind: str) -> bool:
    """A room's easy negatives include the other candidates' rooms (docs/build.md "Landmark tiers")."""
    return kind == "easy" and str(row.get("tier") or "").startswith("room")


def _check_target(row: dict, flag: Flag) -> None:
    next_vp = row["next_viewpoint"]
    if next_vp is not None:
        candidates = row["candidates"] or []
        if next_vp not in candidates:
            flag("next_viewpoint is not among the candidates")
        else:
            cand_views = row["candidate_views"] or []
            k = candidates.index(next_vp)
            if k < len(cand_views) and cand_views[k] != row["target_view"]:
                flag("target_view is not the next viewpoint's candidate view")
    scores = row["target_scores"] or []
    if "target_labels" in row:
        labels = row["target_labels"] or []
        distinctive = row["distinctive"] or []
        if len(labels) != len(scores):
            flag("target_labels and target_scores differ in length")
        landmark = row["landmark"]
        if landmark and landmark not in labels and row.get("tier", "target") in TARGET_TIERS:
            flag("landmark is not among the target view's labels")
        if set(distinctive) | set(row["hard"] or []) != set(labels):
            flag("distinctive ∪ hard is not the target view's labels (T)")
        elif list(distinctive) != [x for x in labels if x in set(distinctive)]:
            flag("distinctive landmarks are not in the target view's rank order")
    if any(s is None or not (0.0 <= s <= 1.0) for s in scores):
        flag("target_scores holds a value outside [0, 1]")
    if any(a < b for a, b in zip(scores, scores[1:], strict=False)):
        flag("target_scores are not in rank order (descending)")
