"""The ablation driver's statistics and pre-registered decision rule, against hand-computed values."""

from __future__ import annotations

import importlib.util
import sys

import pytest
from conftest import REPO


def _bench():
    spec = importlib.util.spec_from_file_location("bench_agent_ablation",
                                                  REPO / "benchmarks" / "bench_agent_ablation.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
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


def test_resume_runs_only_unfinished_runs_and_the_producers_they_lack(tmp_path):
    b = _bench()

    def task(name, needs=(), result=False, checkpoint=False, producer=False):
        t = b.Task(name, tmp_path / "work" / name, tmp_path / "results" / f"{name}.json", ["x"],
                   lambda task, cost: {}, needs=list(needs), producer=producer)
        if result:
            t.result.parent.mkdir(parents=True, exist_ok=True)
            t.result.write_text("{}")
        if checkpoint:
            t.run_dir.mkdir(parents=True, exist_ok=True)
            (t.run_dir / t.checkpoint).write_text("")
        return t

    # a later session: results of stage 1, one translator and one row are committed, no checkpoints
    stage1 = task("stage1_s0", result=True, producer=True)
    tr0 = task("translator_seeing_s0", [stage1], result=True, producer=True)
    done = task("full_s0", [stage1, tr0], result=True)
    base0 = task("baseline_s0", [stage1])
    tr1 = task("translator_seeing_s1", [stage1], producer=True)
    full1 = task("full_s1", [stage1, tr1])
    order = [t.name for t in b.wanted([stage1, tr0, tr1, done, base0, full1])]
    # stage 1 is re-made (its checkpoint is gone) before the runs that read it; tr0 is not (no unfinished
    # run needs it); the finished row is skipped
    assert order == ["stage1_s0", "baseline_s0", "translator_seeing_s1", "full_s1"]
    (stage1.run_dir).mkdir(parents=True)
    (stage1.run_dir / "latest.pt").write_text("")
    assert [t.name for t in b.wanted([stage1, tr0, done, base0])] == ["baseline_s0"]


def test_check_1_the_baseline_levelled_off():
    b = _bench()

    def run(last, previous):
        return {"score": {"SR": last}, "previous_window_SR": previous}

    # mean(last - previous) over seeds: (0.5 + 1.0) / 2 = 0.75 < 1 -> levelled; (2.0 + 1.0) / 2 = 1.5 -> not
    levelled = b.checks({"baseline": {"runs": {"0": run(40.5, 40.0), "1": run(41.0, 40.0)}}})
    assert levelled["baseline_levelled"]["difference"] == pytest.approx(0.75)
    assert levelled["baseline_levelled"]["passed"]
    rising = b.checks({"baseline": {"runs": {"0": run(42.0, 40.0), "1": run(41.0, 40.0)}}})
    assert not rising["baseline_levelled"]["passed"]
    decision, reason = b.decide_v3({}, rising, 8)
    assert decision == "inconclusive" and "check 1 failed" in reason
    ss = b.checks({"full": {"runs": {"0": {"held_out_ss": {"ss": 0.40, "ss_prior": 0.55}},
                                     "1": {"held_out_ss": {"ss": 0.44, "ss_prior": 0.55}}}}})
    assert ss["full_ss_below_lookup"]["ss_mean"] == pytest.approx(0.42)  # not below 0.416
    assert not ss["full_ss_below_lookup"]["passed"]


def test_recorded_commands_name_the_work_folder_work(tmp_path):
    # result files are committed: they must not carry this machine's work path
    b = _bench()
    work = tmp_path / "work"
    cmd = ["/venv/bin/python", "-m", "syfis.cli.app", "train-agent", "--out", str(work / "baseline_s0"),
           "--config", str(work / "cfg" / "baseline_s0.json")]
    t = b.Task("baseline_s0", work / "baseline_s0", tmp_path / "r.json", cmd, lambda task, cost: {})
    assert t.shown() == ("python -m syfis.cli.app train-agent --out WORK/baseline_s0 "
                         "--config WORK/cfg/baseline_s0.json")


def test_plan_runs_every_seeds_main_rows_before_any_table4_row(tmp_path):
    # the decision needs the three main rows at all eight seeds; Table 4 only four seeds: when the budget
    # runs out, the missing runs must be Table-4 ones
    b = _bench()
    args = b.argparse.Namespace(
        work=str(tmp_path / "w"), results=str(tmp_path / "r"), data_dir="aw", syfis="syfis-aw",
        features="f.h5", seeds=[0, 1, 2], table4_seeds=[0, 1], base_iters=3, translator_steps=3,
        shared_translators=True, translator_eval_every=1, iters=2, eval_every=1, score_last=1, lr=5e-4,
        lr_schedule="linear", rl_weight=0.0, split_check=False, rows=list(b.ROWS), val_episodes=None)
    agents = [t.name for t in b.plan(args) if not t.producer]
    assert agents == ["baseline_s0", "full_s0", "blind_s0", "baseline_s1", "full_s1", "blind_s1",
                      "baseline_s2", "full_s2", "blind_s2",
                      "frozen_sig_s0", "frozen_sigdsl_s0", "frozen_sig_s1", "frozen_sigdsl_s1"]
