# SPDX-License-Identifier: GPL-3.0-or-later
"""Closest points: the exact query beside the candidates' first guess.

``make bench`` runs it. The queries are the ones a wrap ends with: the
vertices of one pose, with their vertex normals and the wrap's 60 degree
test, against another topology of the same surface (the pose decimated by
Blender's Decimate modifier, as ``bench_correspond`` does), and the same
points pushed off the surface by 1 % of its diagonal, as early iterations
ask. SCAPE (12,500 vertices) comes from ``../shared/data/scape`` and is
skipped with a message when absent; a made creature (``core.primitives``)
runs always.

For each set, in the same process: the seconds of ``exact=False`` (the
candidates only) and ``exact=True`` (best of ``--repeats``), and how often
and how far the first guess misses the exact answer, which is itself
checked against brute force over every triangle on ``--check`` queries.

    .venv/5.0/bin/python benchmarks/bench_closest.py [--repeats 5] [--check 1000]
"""

import argparse
import os
import pathlib

import numpy as np
from timing import best_of, fmt

from deformation_morph.core.closest import SurfaceQuery, closest_points_on_triangles
from deformation_morph.core.mesh import bounding_box_diagonal, face_normals, vertex_normals

REPO = pathlib.Path(__file__).resolve().parent.parent
DATA = pathlib.Path(os.environ.get("DMORPH_SHARED_DATA", REPO.parent / "shared" / "data"))


def brute_force(V, F, P, N, max_angle):
    """Nearest compatible distance (q,) over every triangle."""
    T = V[F]
    fn = face_normals(V, F)
    out = np.empty(len(P))
    for i, p in enumerate(P):
        d = np.linalg.norm(closest_points_on_triangles(
            np.broadcast_to(p, (len(F), 3)), T[:, 0], T[:, 1], T[:, 2]) - p, axis=1)
        out[i] = np.where(fn @ N[i] > np.cos(np.radians(max_angle)), d, np.inf).min()
    return out


def cases():
    from deformation_morph.core.primitives import CAT, creature, subdivide

    V, F = creature(CAT, resolution=2)
    Vs, Fs = subdivide(V, F, 1, method="loop")
    yield "made cat r2 subdivided -> cage", (Vs, Fs), (V, F)
    scape = DATA / "scape" / "mesh003.off"
    if not scape.exists():
        print(f"SCAPE skipped: {scape} is absent (research data, not shipped)")
        return
    from deformation_morph.bridge.mesh import decimated
    from deformation_morph.core.meshfile import read_mesh

    mesh = read_mesh(scape)
    V, F = mesh.V, mesh.triangles()[0]
    yield "SCAPE 3 -> decimated", (V, F), decimated(V, F, 0.5)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--check", type=int, default=1000,
                        help="queries checked against brute force per set")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print(f"{'queries':<50s} {'first guess':>11s} {'exact':>11s}  ratio  guess misses (worst)")
    for title, (Vq, Fq), (Vt, Ft) in cases():
        diag = bounding_box_diagonal(Vt)
        N = vertex_normals(Vq, Fq)
        surface = SurfaceQuery(Vt, Ft)
        for offset in (0.0, 0.01):
            P = Vq + offset * diag * rng.normal(size=Vq.shape) / np.sqrt(3)
            t_guess, guess = best_of(lambda: surface.query(P, N, 60.0, exact=False),
                                     args.repeats)
            t_exact, exact = best_of(lambda: surface.query(P, N, 60.0, exact=True),
                                     args.repeats)
            pick = rng.choice(len(P), min(args.check, len(P)), replace=False)
            truth = brute_force(Vt, Ft, P[pick], N[pick], 60.0)
            if not np.allclose(exact[2][pick], truth, rtol=1e-12, atol=1e-15):
                raise SystemExit(f"{title}: exact query differs from brute force")
            found = exact[1] >= 0
            worse = found & ((guess[1] < 0) | (guess[2] > exact[2] * (1 + 1e-12) + 1e-15))
            farther = np.where(found & (guess[1] >= 0), guess[2] / np.maximum(exact[2], 1e-300), 1)
            label = f"{title}, off by {offset:.0%} ({len(P)})"
            print(f"{label:<50s} {fmt(t_guess):>11s} {fmt(t_exact):>11s}  "
                  f"{t_exact / t_guess:4.1f}x  {worse.mean():.2%} ({farther.max():.2f}x; "
                  f"{np.mean(found & (guess[1] < 0)):.2%} none)", flush=True)


if __name__ == "__main__":
    main()
