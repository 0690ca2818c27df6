"""CPU of the phrase draws (syfis.builder.assembly.draw_verbs): uniform (paper rule) against tempered weights
(default rule), on the committed phrase dictionary and spatial fit, 100,000 trajectories of 7 steps
(the last STOP), 12 landmark labels, 0-3 negatives per row (mean 0.65, as the default rule's builds).
Alternates the two twice in one process; reports process CPU seconds (a loaded machine moves wall
time, much less CPU).

    nice -n 10 python benchmarks/bench_phrase_draws.py   # -> results/issue25/phrase_draws_cpu.json
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from syfis.builder import assembly, draws
from syfis.builder.fit import PhraseFit
from syfis.builder.keytables import _phrase_index

OUT = Path(__file__).resolve().parent / "results" / "issue25" / "phrase_draws_cpu.json"
LABELS = ["", "stairs", "kitchen", "bedroom", "door", "chair", "picture", "table", "bed", "couch", "window",
          "living room"]


def main() -> None:
    index, _ = _phrase_index(None, 0.5)
    fit = PhraseFit.build(index, LABELS, index.spatial)
    rng = np.random.default_rng(0)
    trajectories, steps = 100_000, 7
    traj = np.repeat(np.arange(trajectories), steps)
    step = np.tile(np.arange(steps), trajectories)
    category = np.where(step == steps - 1, index.category_id("STOP"),
                        rng.integers(0, len(index.categories), traj.size))
    label = rng.integers(0, len(LABELS), traj.size)
    k = rng.choice(4, traj.size, p=[0.6, 0.2, 0.15, 0.05])
    negative_labels = np.stack([np.where(k > i, rng.integers(1, len(LABELS), traj.size), -1)
                                for i in range(3)], axis=1)
    keys = draws.trajectory_keys(0, "bench", [str(t) for t in range(trajectories)])
    streams = draws.step_streams(keys[traj], step)
    runs: dict[str, list[float]] = {"uniform": [], "tempered": []}
    for _ in range(2):
        for name, idx in (("uniform", dataclasses.replace(index, weight=None)), ("tempered", index)):
            t0 = time.process_time()
            assembly.draw_verbs(idx, category, traj, step, streams, 3, fit, label, negative_labels)
            runs[name].append(round(time.process_time() - t0, 3))
    result = {"rows": int(traj.size), "cpu_s": runs,
              "extra_cpu_s_per_million_rows": round((min(runs["tempered"]) - min(runs["uniform"]))
                                                    / traj.size * 1e6, 3)}
    print(json.dumps(result, indent=1))
    OUT.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
