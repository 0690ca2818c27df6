"""The real-R2R driver's per-path tables, which its paired intervals resample (hand-made values)."""

from __future__ import annotations

import importlib.util
import json
import sys

import numpy as np
from conftest import REPO


def _bench():
    spec = importlib.util.spec_from_file_location("bench_real_r2r", REPO / "benchmarks" / "bench_real_r2r.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_a_syfis_exports_instructions_count_for_the_r2r_path_they_were_built_from(tmp_path):
    # `syfis export fgr2r` names its paths syfis-<id> and keeps the R2R id in source_path_id
    b = _bench()
    file = tmp_path / "FGSyFiS_val_unseen.json"
    file.write_text(json.dumps([{"path_id": "syfis-7", "source_path_id": 7},
                                {"path_id": "syfis-12", "source_path_id": 12}]))
    rows = {"syfis-12_0": (1.0, 0.5), "syfis-7_0": (0.0, 0.0)}
    table = b.per_path(rows, ["7", "12", "30"], b.source_path_ids(file))
    np.testing.assert_array_equal(table, [[0, 0, 1], [1, 0.5, 1], [0, 0, 0]])
    # human instructions: the id before the last underscore is the path
    human = b.per_path({"30_0": (1.0, 1.0), "30_2": (1.0, 0.25)}, ["7", "12", "30"])
    np.testing.assert_array_equal(human[2], [2, 1.25, 2])
    # SR / SPL in %, instruction-weighted over the paths
    np.testing.assert_allclose(b.sr_spl([table + human]), [100 * 3 / 4, 100 * 1.75 / 4])
