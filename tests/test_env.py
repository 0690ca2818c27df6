"""The graph environment: candidates and their features, moves, the teacher, limits, skips, FG alignment."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from connectivity_helpers import write_graph, write_json

from syfis.data.datadir import DataDir
from syfis.features.stores import open_features, write_hdf5_features
from syfis.navigation.env import IGNORE, NavEnv
from syfis.navigation.episodes import align_sub_instructions, load_nav_episodes, sub_instruction_at
from syfis.text.vocab import instruction_words

FEATURE_DIM = 8
SPACING = 2.5


def grid_positions(prefix: str, n: int = 3) -> dict[str, tuple[float, float, float]]:
    """Viewpoints ``{prefix}{row}{col}`` at x = col·2.5, y = row·2.5 (heading 0 = +y = next row)."""
    return {f"{prefix}{r}{c}": (c * SPACING, r * SPACING, 0.0) for r in range(n) for c in range(n)}


def grid_edges(prefix: str, n: int = 3) -> list[tuple[str, str]]:
    edges = []
    for r in range(n):
        for c in range(n):
            if c + 1 < n:
                edges.append((f"{prefix}{r}{c}", f"{prefix}{r}{c + 1}"))
            if r + 1 < n:
                edges.append((f"{prefix}{r}{c}", f"{prefix}{r + 1}{c}"))
    return edges


def view_features(scan: str, vp: str) -> np.ndarray:
    """A distinct, reproducible (36, D) array per viewpoint: row ix = ix + 100·hash-free id digits."""
    base = sum(ord(ch) for ch in scan + vp)
    return (np.arange(36 * FEATURE_DIM, dtype=np.float32).reshape(36, FEATURE_DIM) + base) / 1000.0


def tiny_world(root: Path, missing: tuple[str, ...] = ("b22",)) -> DataDir:
    """Two 3×3 grid houses ``sa`` (train) and ``sb`` (val_unseen); ``missing`` viewpoints have no features."""
    conn = root / "connectivity"
    write_graph(conn, "sa", grid_positions("a"), grid_edges("a"))
    write_graph(conn, "sb", grid_positions("b"), grid_edges("b"))
    feats = {
        f"{scan}_{vp}": view_features(scan, vp)
        for scan, prefix in (("sa", "a"), ("sb", "b"))
        for vp in grid_positions(prefix)
        if vp not in missing
    }
    (root / "features").mkdir(parents=True, exist_ok=True)
    write_hdf5_features(root / "features" / "tiny.h5", feats)
    train = [
        {
            "scan": "sa",
            "path_id": 1,
            "path": ["a00", "a10", "a20", "a21"],
            "heading": math.pi / 2,
            "distance": 7.5,
            "instructions": [
                "Walk forward past the sofa. Turn right and stop at the lamp.",
                "go up then right",
            ],
        },
        {
            "scan": "sa",
            "path_id": 2,
            "path": ["a22", "a12", "a11"],
            "heading": 0.0,
            "distance": 5.0,
            "instructions": ["back and left"],
        },
    ]
    val = [
        {
            "scan": "sb",
            "path_id": 3,
            "path": ["b00", "b01"],
            "heading": 0.0,
            "distance": 2.5,
            "instructions": ["step right"],
        },
        {
            "scan": "sa",
            "path_id": 4,
            "path": ["a00", "a01", "a02"],
            "heading": 0.0,
            "distance": 5.0,
            "instructions": ["go right twice", "right right"],
        },
    ]
    write_json(root / "r2r" / "R2R_train.json", train)
    write_json(root / "r2r" / "R2R_val_unseen.json", val)
    fg = [
        dict(
            train[0],
            new_instructions=str(
                [
                    [
                        ["walk", "forward", "past", "the", "sofa"],
                        ["turn", "right", "and", "stop", "at", "the", "lamp"],
                    ],
                    [["go", "up"], ["then", "right"]],
                ]
            ),
            chunk_view=[[[1, 3], [3, 4]], [[1, 3], [3, 4]]],
        )
    ]
    write_json(root / "fgr2r" / "FGR2R_train.json", fg)
    return DataDir.open(root)


@pytest.fixture
def world(tmp_path):
    data = tiny_world(tmp_path)
    features = open_features(data.features_dir / "tiny.h5")
    return data, data.graphs(), features


def angle(h: float, e: float) -> np.ndarray:
    return np.tile(np.array([math.sin(h), math.cos(h), math.sin(e), math.cos(e)], dtype=np.float32), 32)


def test_candidates_features_moves_and_teacher(world):
    data, graphs, features = world
    eps, skips = load_nav_episodes(data.r2r_file("train"), graphs, features, data.fgr2r_file("train"))
    assert skips.total == 0 and [e.instr_id for e in eps] == ["1_0", "1_1", "2_0"]
    env = NavEnv(graphs, features)
    obs = env.reset([eps[0]])
    # at a00 facing +x (heading 90° -> view 15): neighbours a01 (+x, straight ahead) and a10 (+y, 90° left)
    cands = env.candidates(0)
    assert [c.viewpoint for c in cands] == ["a01", "a10"]
    assert obs.n_candidates.tolist() == [2] and obs.cand_mask.tolist() == [[True, True, True]]
    own = view_features("sa", "a00")
    np.testing.assert_allclose(obs.cand_feats[0, 0], np.concatenate([own[15], angle(0.0, 0.0)]), atol=1e-6)
    np.testing.assert_allclose(
        obs.cand_feats[0, 1], np.concatenate([own[12], angle(-math.pi / 2, 0.0)]), atol=1e-6
    )
    assert not obs.cand_feats[0, 2].any()  # STOP
    assert obs.teacher.tolist() == [1]  # towards a10
    obs = env.step([1])
    st = env.states[0]
    assert (st.viewpoint, st.view) == ("a10", 12)  # now looking along the move: +y, level
    assert st.trajectory[-1] == ["a10", 0.0, 0.0]
    # at a10 facing +y the neighbour a20 is straight ahead, a11 at +90°, a00 behind
    by_vp = {c.viewpoint: i for i, c in enumerate(env.candidates(0))}
    np.testing.assert_allclose(
        obs.cand_feats[0, by_vp["a11"], FEATURE_DIM:], angle(math.pi / 2, 0.0), atol=1e-6
    )
    np.testing.assert_allclose(obs.cand_feats[0, by_vp["a00"], FEATURE_DIM:], angle(math.pi, 0.0), atol=1e-6)
    # the teacher walks the shortest path and stops at the goal
    while not env.done:
        obs = env.step(obs.teacher.clip(min=0))
    assert [s[0] for s in env.predictions()[0]["trajectory"]] == ["a00", "a10", "a20", "a21"]
    assert env.states[0].actions == 4  # three moves and STOP
    assert obs.teacher.tolist() == [IGNORE] and obs.ended.tolist() == [True]


def test_teacher_recovers_after_a_wrong_move(world):
    data, graphs, features = world
    eps, _ = load_nav_episodes(data.r2r_file("train"), graphs, features)
    env = NavEnv(graphs, features)
    env.reset([eps[0]])
    obs = env.step([0])  # a01: off the reference path
    assert env.states[0].path_index == -1 and obs.path_index.tolist() == [-1]
    goal_hop = graphs["sa"].shortest_path("a01", "a21")[1]
    assert env.candidates(0)[obs.teacher[0]].viewpoint == goal_hop


def test_episode_ends_after_max_actions(world):
    data, graphs, features = world
    eps, _ = load_nav_episodes(data.r2r_file("train"), graphs, features)
    env = NavEnv(graphs, features, max_actions=15)
    env.reset(eps[:2])
    steps = 0
    while not env.done:
        env.step([0, 0])  # never STOP
        steps += 1
    assert steps == 15
    assert all(len(p["trajectory"]) == 16 for p in env.predictions())


def test_missing_features_skip_is_counted_and_named(world):
    data, graphs, features = world
    eps, skips = load_nav_episodes(data.r2r_file("val_unseen"), graphs, features)
    # sb has a viewpoint (b22) without features that the agent could walk to: its episode is skipped
    assert [e.instr_id for e in eps] == ["4_0", "4_1"]
    assert skips.total == 1
    (line,) = skips.lines()
    assert "no features in tiny.h5" in line and "3_0" in line and "sb_b22" in line


def test_bad_path_is_skipped_with_reason(world, tmp_path):
    data, graphs, features = world
    bad = tmp_path / "aug.json"
    write_json(
        bad,
        [
            {
                "scan": "sa",
                "path_id": 9,
                "path": ["a00", "a22"],
                "heading": 0.0,
                "instructions": ["teleport"],
            },
            {"scan": "sa", "path_id": 10, "path": ["a00", "a01"], "heading": 0.0, "instructions": ["ok"]},
        ],
    )
    eps, skips = load_nav_episodes(bad, graphs, features)
    assert [e.instr_id for e in eps] == ["10_0"]
    assert skips.total == 1 and "a00 -> a22 is not an edge" in skips.lines()[0]


def test_sub_instruction_alignment():
    words = instruction_words("Walk into bedroom. Walk past bedroom door. Wait at laundry room door.")
    subs = [
        ["walk", "into", "bedroom"],
        ["walk", "past", "bedroom", "door"],
        ["wait", "at", "laundry", "room", "door"],
    ]
    labels = align_sub_instructions(words, subs)
    # the full stop after "bedroom" stays with the first sub-instruction
    assert labels == [0, 0, 0, 0, 1, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2]
    # lemmatised tokens still align ("walked" ~ "walk", "turning" ~ "turn")
    assert align_sub_instructions(
        ["walked", "ahead", "turning", "left"], [["walk", "ahead"], ["turn", "left"]]
    ) == [0, 0, 1, 1]
    # chunks (0-based inclusive) share boundaries: at a boundary the next chunk is being followed
    chunks = [(0, 2), (2, 6), (6, 6)]
    assert [sub_instruction_at(chunks, i) for i in range(7)] == [0, 0, 1, 1, 1, 1, 2]


def test_fg_alignment_gives_step_spans(world):
    data, graphs, features = world
    eps, _ = load_nav_episodes(data.r2r_file("train"), graphs, features, data.fgr2r_file("train"))
    ep = eps[0]
    assert ep.has_alignment and not eps[2].has_alignment
    first = ep.sub_word_mask(0)
    words = [w for w, m in zip(ep.words, first, strict=True) if m]
    assert words == ["walk", "forward", "past", "the", "sofa", "."]
    last = ep.sub_word_mask(3)  # the goal: the last chunk
    assert [w for w, m in zip(ep.words, last, strict=False) if m][:2] == ["turn", "right"]
    assert eps[2].sub_word_mask(0) is None
