# SPDX-License-Identifier: GPL-3.0-or-later
"""A 200k-vertex mesh through the two slowest steps, and where the time goes.

The made cat at subdivision level 5 (about 199k vertices, 397k triangles)
is wrapped onto the made dog of the same level split 1:4 (another topology,
about 795k vertices; the dog's own vertices keep their numbers, so every cat
vertex has a known place on it: the true error is printed), with 30 marker
pairs, by ``core.correspond.correspond`` at its defaults; then the dog is
morphed onto the cat template at ω = 0.5 by the paper's smooth method
(``core.morph.morph(method="smooth")``, eq. 1: a 3m-unknown system). Each
runs once under cProfile; printed: wall seconds, peak resident memory of the
process so far, and the functions with the most time of their own (the
"where"). Beside them, as references in the same process: one bare
factorisation of the reconstruction's matrix (``core.solve.factorize`` on
DᵀD, so the wrap reads as "so many factorisations' worth") and the same
morph by the default normal method (Sumner's closed form, no system for Q).

    .venv/5.0/bin/python benchmarks/bench_scale.py [--resolution 5] [--top 8]
"""

import argparse
import cProfile
import pathlib
import pstats
import resource
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from timing import best_of  # noqa: E402


def peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def profiled(label, fn, top):
    profile = cProfile.Profile()
    t0 = time.perf_counter()
    profile.enable()
    result = fn()
    profile.disable()
    seconds = time.perf_counter() - t0
    print(f"{label}: {seconds:.1f} s, peak RSS so far {peak_mb():.0f} MB")
    stats = pstats.Stats(profile)
    rows = sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[:top]
    for (path, line, name), (_, calls, own, cumulative, _) in rows:
        where = f"{pathlib.Path(path).name}:{line}({name})" if line else name
        print(f"    {own:7.2f} s own {cumulative:7.2f} s with callees  {calls:6d} calls  {where}")
    return result, seconds


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=int, default=5)
    parser.add_argument("--top", type=int, default=8)
    args = parser.parse_args(argv)

    import scipy.sparse as sp

    from deformation_morph.core import correspond as cc
    from deformation_morph.core.mesh import bounding_box_diagonal
    from deformation_morph.core.morph import morph
    from deformation_morph.core.primitives import CAT, DOG, creature, subdivide
    from deformation_morph.core.reconstruct import edge_operator
    from deformation_morph.core.solve import factorize

    Vc, Fc = creature(CAT, resolution=args.resolution)
    Vd, Fd = creature(DOG, resolution=args.resolution)
    Vt, Ft = subdivide(Vd, Fd, 1, method="midpoint")
    print(f"template: made cat, {len(Vc):,} vertices, {len(Fc):,} triangles; target: made dog "
          f"split 1:4, {len(Vt):,} vertices; peak RSS {peak_mb():.0f} MB")

    D = edge_operator(Fc, len(Vc))
    L = (D.T @ D).tocsc() + sp.identity(len(Vc), format="csc") * 1e-9
    t_bare, _ = best_of(lambda: factorize(L), 1)
    print(f"reference: one bare factorisation of the reconstruction's DᵀD: {t_bare:.2f} s")
    t_normal, _ = best_of(lambda: morph(Vc, Fc, Vd[None], [0.5]), 1)
    print(f"reference: morph by the normal method, one model at ω = 0.5: {t_normal:.1f} s")

    from deformation_morph.core.mesh import farthest_points

    picked = farthest_points(Vc, 30)
    markers = np.c_[picked, picked]
    result, t_wrap = profiled("correspond (defaults)", lambda: cc.correspond(
        Vc, Fc, Vt, Ft, markers), args.top)
    err = np.linalg.norm(result.vertices - Vt[:len(Vd)], axis=1) / bounding_box_diagonal(Vt)
    print(f"    true error {err.mean():.5f} of the diagonal (mean), "
          f"{result.report['solves']} solves; {t_wrap / t_bare:.0f} bare factorisations' worth")

    _, t_morph = profiled("morph --method smooth (w_s 1), one model at ω = 0.5",
                          lambda: morph(Vc, Fc, Vd[None], [0.5], method="smooth", w_s=1.0),
                          args.top)
    print(f"    {t_morph / t_normal:.1f}x the normal method's morph")


if __name__ == "__main__":
    main()
