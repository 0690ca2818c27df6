"""Triplet assembly (docs/design.md §6): verb draws, anchors, negatives and their determinism."""

from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import pytest

from syfis.builder import assembly, draws
from syfis.builder.verbs import PhraseIndex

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
