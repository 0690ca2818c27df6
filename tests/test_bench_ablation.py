"""The ablation driver's statistics and pre-registered decision rule, against hand-computed values."""

from __future__ import annotations

import importlib.util

import pytest
from conftest import REPO


def _bench():
    spec = importlib.util.spec_from_file_location("bench_agent_ablation",
                                                  REPO / "benchmarks" / "bench_agent_ablation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_paired_differences_use_a_t_interval_with_n_minus_1_df():
    b = _bench()
    p = b.paired([1.0, 2.0, 3.0])
    # mean 2, sd 1, se 1/sqrt(3) = 0.577350; t_0.975(2) = 4.303: half-width 2.484339
    assert (p["n"], p["df"]) == (3, 2)
    assert p["mean"] == pytest.approx(2.0)
    assert p["se"] == pytest.approx(0.577350, abs=1e-6)
    assert p["interval"] == pytest.approx([2 - 2.484339, 2 + 2.484339], abs=1e-5)
    assert b.t95(7) == 2.365 and b.t95(100) == 1.96


def _comparison(b, values):
    return {"SR": b.paired(values)}


def test_decision_rule():
    b = _bench()
    big = [4.0, 5.0, 6.0, 5.0]  # mean 5, se 0.408: > 2 SE
    small = [-1.0, 0.0, 1.0, 0.0]  # mean 0, se 0.408, t95(3) = 3.182: interval [-1.30, +1.30] < +2
    wide = [-6.0, 0.0, 6.0, 0.0]  # mean 0, interval [-7.8, +7.8]

    def rule(vs_baseline, vs_blind, planned=4):
        return b.decide({"full - baseline": _comparison(b, vs_baseline),
                         "full - blind": _comparison(b, vs_blind)}, planned)

    assert rule(big, big)[0] == "confirmed"
    assert rule(small, big)[0] == "refuted"
    decision, reason = rule(big, small)
    assert decision == "inconclusive" and "blind control" in reason
    decision, reason = rule(wide, big, planned=8)
    assert decision == "inconclusive" and "only 4 of 8" in reason
