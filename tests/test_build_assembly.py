"""Triplet assembly (docs/design.md §6): verb draws, anchors, negatives and their determinism."""

from __future__ import annotations

import itertools
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from syfis.builder import assembly, draws
from syfis.builder.keytables import tempered_weights
from syfis.builder.verbs import PhraseIndex
from syfis.motion import CATEGORIES, PhraseBook

BOOK = {
    "FORWARD": ["go forward", "go through", "walk past", "walk into", "head straight", "proceed to", "exit"],
    "LEFT": ["turn left", "go left"],
    "UP": [],
    "STOP": ["stop at", "wait by", "stop near", "wait at", "stand by", "halt at"],
}


def _index() -> PhraseIndex:
    return PhraseIndex.build(list(BOOK), lambda c: BOOK[c], lambda p: p.split()[0])


def _steps(num_traj: int, categories: list[int]):
    traj = np.repeat(np.arange(num_traj), len(categories))
    step = np.tile(np.arange(len(categories)), num_traj)
    cat = np.tile(np.array(categories), num_traj)
    keys = draws.trajectory_keys(0, "train", [str(t) for t in range(num_traj)])
    return traj, step, cat, draws.step_streams(keys[traj], step)


def test_nth_unused_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(1, 12))
        k = int(rng.integers(0, n))
        ex = rng.choice(n, size=k, replace=False)
        free = [v for v in range(n) if v not in set(ex)]
        u = int(rng.integers(0, len(free)))
        padded = np.r_[ex, [-1, -1]][None, :]
        assert draws.nth_unused(np.array([u]), padded)[0] == free[u]


@pytest.mark.parametrize("width", range(9))
def test_sorted_columns_sort_every_row_whatever_the_width(width):
    # The network (up to NETWORK_MAX_WIDTH columns) and np.sort beyond it, repeats and padding included.
    rng = np.random.default_rng(width)
    values = rng.integers(-1, 6, size=(500, width))
    got = draws.sorted_columns(values)
    assert got.shape == (width, 500)
    assert (np.sort(values, axis=1) == got.T).all()
    assert [sorted(row) for row in values[:3].tolist()] == got.T[:3].tolist()


def test_group_visits_numbers_each_groups_rows_in_order():
    # by hand: group 7 holds rows 0 (order 5), 2 (order 1), 3 (order 3); group 2 holds rows 1 and 4
    group = np.array([7, 2, 7, 7, 2])
    order = np.array([5, 9, 1, 3, 0])
    perm, visit = draws.group_visits(group, order)
    assert perm.tolist() == [4, 1, 2, 3, 0]
    assert visit.tolist() == [0, 1, 0, 1, 2]
    empty = draws.group_visits(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    assert [a.tolist() for a in empty] == [[], []]


def test_anchor_and_negatives_use_other_verbs_of_the_same_category():
    index = _index()
    traj, step, cat, streams = _steps(300, [0, 0, 3, 1, 0, 3])
    v = assembly.draw_verbs(index, cat, traj, step, streams, 3)
    for r in range(len(traj)):
        c = index.categories[cat[r]]
        pos = index.phrases[v.positive[r]]
        assert pos in BOOK[c]
        anchor = index.phrases[v.anchor[r]]
        assert anchor in BOOK[c] and anchor.split()[0] != pos.split()[0]
        negs = [index.phrases[x] for x in v.negatives[r]]
        assert all(n in BOOK[c] for n in negs)
        if c in ("FORWARD", "STOP"):  # ≥ 5 phrases: positive, anchor and negatives all differ
            assert len({pos, anchor, *negs}) == 5
        else:  # two phrases: the negatives reuse, but never the positive's
            assert all(n != pos for n in negs)


def test_positive_phrases_do_not_repeat_in_a_trajectory_until_the_category_is_used_up():
    index = _index()
    traj, step, cat, streams = _steps(200, [1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    v = assembly.draw_verbs(index, cat, traj, step, streams, 0)
    seen_all = set()
    for t in range(200):
        left = [index.phrases[x] for x in v.positive[(traj == t) & (cat == 1)]]
        assert sorted(left[:2]) == ["go left", "turn left"] and sorted(left[2:]) == ["go left", "turn left"]
        fwd = [index.phrases[x] for x in v.positive[(traj == t) & (cat == 0)]]
        assert len(set(fwd[:7])) == 7 and len(set(fwd[7:])) == 2  # a second cycle after 7 phrases
        seen_all.update(fwd[:1])
    assert seen_all == set(BOOK["FORWARD"])  # the first draw reaches every phrase


def test_empty_category_gives_no_phrase():
    traj, step, cat, streams = _steps(3, [2, 2])
    v = assembly.draw_verbs(_index(), cat, traj, step, streams, 3)
    assert (v.positive == -1).all() and (v.anchor == -1).all() and (v.negatives == -1).all()


@pytest.mark.parametrize(
    "hard,easy,n,h,expect",
    [
        (5, 5, 3, 1, (1, 2)),
        (5, 5, 3, 3, (3, 0)),
        (5, 5, 3, 0, (0, 3)),
        (0, 5, 3, 1, (0, 3)),  # no hard ones: all easy
        (5, 1, 3, 1, (2, 1)),  # easy pool short: topped up with hard
        (1, 1, 3, 1, (1, 1)),  # fewer than N exist: keep what exists
        (0, 0, 3, 1, (0, 0)),
    ],
)
def test_hard_easy_mix(hard, easy, n, h, expect):
    k_hard, k_easy = assembly.negative_counts(np.array([hard]), np.array([easy]), n, h)
    assert (int(k_hard[0]), int(k_easy[0])) == expect


def test_negative_landmarks_are_distinct_pool_members():
    rows = 500
    streams = draws.step_streams(draws.trajectory_keys(1, "x", [str(i) for i in range(rows)]), np.zeros(rows))
    hard_flat, easy_flat = np.arange(100, 104), np.arange(200, 206)
    hs = np.tile([0, 1, 4], rows)[:rows]
    es = np.tile([6, 0, 2, 1], rows)[:rows]
    got = assembly.draw_negative_landmarks(
        streams, hard_flat, np.zeros(rows, int), hs, easy_flat, np.zeros(rows, int), es, 3, 1
    )
    for r in range(rows):
        labels = [x for x in got.labels[r] if x >= 0]
        assert len(labels) == got.count[r] == len(set(labels)) == min(3, hs[r] + es[r])
        kinds = got.hard[r][: got.count[r]]
        assert all((x < 200) == k for x, k in zip(labels, kinds, strict=True))
        assert sum(kinds) == int(assembly.negative_counts(hs[r : r + 1], es[r : r + 1], 3, 1)[0][0])
    # every pool member gets drawn somewhere
    assert set(got.labels[got.labels >= 0].tolist()) == set(hard_flat) | set(easy_flat)


def test_draws_do_not_depend_on_python_hash_seed():
    code = (
        "import numpy as np; from syfis.builder import draws; "
        "k = draws.trajectory_keys(7, 'train', ['1', 'a', '99']); "
        "print(draws.uniform(draws.step_streams(k, np.arange(3)), 4).tolist())"
    )
    outs = {
        subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            check=True,
            env={"PYTHONHASHSEED": seed, "PATH": ""},
        ).stdout
        for seed in ("0", "1", "4242")
    }
    assert len(outs) == 1
    u = eval(outs.pop())
    assert all(0 <= x < 1 for x in u) and len(set(u)) == 3


def test_draws_are_uniform_enough():
    n = 20000
    keys = draws.trajectory_keys(0, "train", [str(i) for i in range(n)])
    ints = draws.randint(draws.step_streams(keys, np.zeros(n)), 0, np.full(n, 5))
    counts = np.bincount(ints, minlength=5)
    assert counts.min() > 0.18 * n and counts.max() < 0.22 * n
    # different draw numbers of one stream are not the same draw
    a = draws.uniform(draws.step_streams(keys, np.zeros(n)), 0)
    b = draws.uniform(draws.step_streams(keys, np.zeros(n)), 1)
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.05
    assert list(itertools.islice(a, 3)) != list(itertools.islice(b, 3))


def test_weighted_index_is_the_inverse_cdf_and_never_takes_a_zero_weight():
    weights = np.array([[0.0, 3.0, 1.0], [0.0, 3.0, 1.0], [2.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    u = np.array([0.5, 0.8, 0.99, 0.3, np.nextafter(1.0, 0.0)])
    # by hand: row 0 target 2 of 4 falls in column 1's share (0, 3]; row 1 target 3.2 in column 2's (3, 4]
    assert draws.weighted_index(u, weights).tolist() == [1, 2, 0, -1, 1]


def test_weighted_unused_matches_brute_force():
    rng = np.random.default_rng(0)
    weight = rng.integers(1, 50, size=30) / 7  # per phrase
    flat = rng.integers(0, 30, size=200)
    cum = draws.flat_cumulative(weight, flat)
    units = np.diff(cum)
    for _ in range(300):
        n = int(rng.integers(1, 12))
        start = int(rng.integers(0, 200 - n))
        ex = rng.choice(n, size=int(rng.integers(0, n)), replace=False)
        block = None
        if ex.size and rng.random() < 0.3:  # a run of excluded places instead
            first, length = int(ex.min()), int(rng.integers(1, n - ex.min() + 1))
            ex, block = np.arange(first, first + length), (np.array([first]), np.array([length]))
        free = [p for p in range(n) if p not in set(ex.tolist())]
        if not free:
            continue
        u = rng.random()
        free_units = units[start + np.array(free)]
        point = min(int(np.floor(u * free_units.sum())), int(free_units.sum()) - 1)
        expect = free[int(np.searchsorted(np.cumsum(free_units), point, side="right"))]
        excluded = None if block is not None else np.r_[ex, [-1]][None, :]
        got = draws.weighted_unused(np.array([u]), cum, np.array([start]), np.array([n]), excluded, block)
        assert got[0] == expect


def _tempered_index(counts: dict[str, dict[str, int]], temperature: float) -> PhraseIndex:
    """A hand-made phrase book (phrases said as they are, no indicator added) with tempered weights."""
    by_category = {c: sorted(counts.get(c, {})) for c in CATEGORIES}
    flat = {p: n for phrases in counts.values() for p, n in phrases.items()}
    book = PhraseBook(by_category, {}, flat, spatial={p: "" for p in flat})
    index = PhraseIndex.build(CATEGORIES, book.indicators, book.verb_of)
    return replace(index, weight=tempered_weights(book, index, temperature))


def _binomial_ok(hits: int, n: int, p: float) -> bool:
    """Within 4 binomial standard deviations of n·p (a false alarm about once in 16,000 runs)."""
    return abs(hits - n * p) <= 4 * (n * p * (1 - p)) ** 0.5


def test_positive_phrases_follow_the_tempered_r2r_counts():
    index = _tempered_index({"STOP": {"stop at": 100, "stop past": 1}}, 0.5)
    assert index.weight.tolist() == [10.0, 1.0]  # 100^0.5, 1^0.5
    n = 20000
    traj, step, cat, streams = _steps(n, [index.category_id("STOP")])
    v = assembly.draw_verbs(index, cat, traj, step, streams, 0)
    hits = int((v.positive == index.phrases.index("stop at")).sum())
    assert _binomial_ok(hits, n, 10 / 11)  # p = 10 / (10 + 1)
    assert not _binomial_ok(hits, n, 0.5)  # what the uniform draw gives


def test_anchor_and_negatives_are_drawn_by_weight_among_other_verbs():
    # weights 10 (stop at), 9 (wait by), 1 (wait near), 4 (halt at): p(positive "stop at") = 10 / 24, and
    # after it the anchor is one of the other verbs: p("wait by") = 9 / (9 + 1 + 4)
    index = _tempered_index({"STOP": {"stop at": 100, "wait by": 81, "wait near": 1, "halt at": 16}}, 0.5)
    n = 20000
    traj, step, cat, streams = _steps(n, [index.category_id("STOP")])
    v = assembly.draw_verbs(index, cat, traj, step, streams, 1)
    verb = [p.split()[0] for p in index.phrases]
    assert all(verb[a] != verb[p] for a, p in zip(v.anchor.tolist(), v.positive.tolist(), strict=True))
    stop_at, wait_by = index.phrases.index("stop at"), index.phrases.index("wait by")
    assert _binomial_ok(int((v.positive == stop_at).sum()), n, 10 / 24)
    after_stop = v.anchor[v.positive == stop_at]
    assert _binomial_ok(int((after_stop == wait_by).sum()), len(after_stop), 9 / 14)
    assert not _binomial_ok(int((after_stop == wait_by).sum()), len(after_stop), 1 / 3)  # uniform
    assert ((v.negatives[:, 0] != v.positive) & (v.negatives[:, 0] != v.anchor)).all()


def test_weighted_positives_still_do_not_repeat_until_the_category_is_used_up():
    counts = {"FORWARD": {p: 10000 if p == "walk past" else 1 for p in BOOK["FORWARD"]},
              "LEFT": {"turn left": 400, "go left": 1}}
    index = _tempered_index(counts, 0.5)
    forward, left = index.category_id("FORWARD"), index.category_id("LEFT")
    traj, step, cat, streams = _steps(2000, [left, left, left] + [forward] * 10)
    v = assembly.draw_verbs(index, cat, traj, step, streams, 0)
    first = []
    for t in range(2000):
        lefts = [index.phrases[x] for x in v.positive[(traj == t) & (cat == left)]]
        assert sorted(lefts[:2]) == ["go left", "turn left"]  # "go left" (weight 1 of 21) comes second
        fwd = [index.phrases[x] for x in v.positive[(traj == t) & (cat == forward)]]
        assert len(set(fwd[:7])) == 7 and len(set(fwd[7:])) == 3  # a second cycle after 7 phrases
        first.append(fwd[0])
    # the first draw of a trajectory: "walk past" with weight 100 against six of weight 1
    assert _binomial_ok(first.count("walk past"), 2000, 100 / 106)
