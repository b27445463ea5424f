# SPDX-License-Identifier: GPL-3.0-or-later
"""The benchmark's floor replays the wrap's own linear algebra: the same
factorisations, the same number of solves, the same answers, and it leaves
``core.correspond`` as it found it."""

import pathlib
import sys

from deformation_morph.core import correspond as cc
from deformation_morph.core import solve as cs

BENCHMARKS = pathlib.Path(__file__).resolve().parents[2] / "benchmarks"


def test_floor_replays_the_wraps_own_algebra(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    import bench_correspond

    case = bench_correspond.made_case(1)
    (Vs, Fs), (Vt, Ft) = case["template"], case["target"]
    log = cc.correspond(Vs, Fs, Vt, Ft, case["markers"]).log
    originals = (cc.factorize, cc._pcg, cs.Factorization.refactor, cs.Factorization.solve,
                 cc._Problem.__init__, cc._untangle, cc._mend_pleats)

    floor = bench_correspond.linear_algebra_floor(case, "default", repeats=2)

    assert floor["algebra_factorisations"] == sum(e["solver"] in ("factor", "refactor")
                                                  for e in log)
    # A factor step is one solve, a conjugate-gradient step one per sweep
    # (its first preconditioning included, its last direction never used).
    assert floor["algebra_solves"] == sum(e["cg_sweeps"] if e["solver"] == "pcg" else 1
                                          for e in log)
    assert floor["algebra_replay_gap"] < 1e-12
    assert floor["algebra_seconds"] > 0 and floor["setup_seconds"] > 0
    assert (cc.factorize, cc._pcg, cs.Factorization.refactor, cs.Factorization.solve,
            cc._Problem.__init__, cc._untangle, cc._mend_pleats) == originals
    sys.modules.pop("bench_correspond", None)
