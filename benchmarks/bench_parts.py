# SPDX-License-Identifier: GPL-3.0-or-later
"""Timing of building a sampled pose-separated slider (eq. 8) on SCAPE,
beside a bare solve.

SCAPE (12,500 vertices / 25,000 triangles) from ``../shared/data/scape``:
mesh000 is the template; the model is the pose (of mesh001-009) whose right
forearm turns most relative to the body. The rigid part is the forearm and hand, painted
geodesically from the middle-finger landmark (11) towards the elbow (13);
the elbow is the conjunction; body and forearm are the two rigid parts
whose rotations (Procrustes) are taken out. Skipped with a message when the research data
is absent (it is not redistributable).

Rows (best of ``--repeats``):

* the reconstruction factorisation (made once per topology, cached);
* a bare solve: one shape, 3 columns, through the cached factor;
* the model's deformation matrices (Sumner's normal method);
* the part's ramp (Dijkstra geodesics, :func:`core.regions.conjunction_weights`);
* building the N-sample pose-separated slider: Procrustes, rotation field,
  shape field, N blended matrix fields, one batched N-shape solve, hat
  weights (matrices and ramp given, as the rig has them);
* the same from scratch (matrices and ramp included);
* the per-triangle mode for comparison.

The issue's goal (8-sample pose-separated slider under 1 s) is printed at
the end, met or not, with the forearm's area at ω = 0.5 per mode.

    .venv/5.0/bin/python benchmarks/bench_parts.py [--repeats 3] [--samples 8]
"""

import argparse
import os
import pathlib
import sys

import numpy as np
from timing import best_of, fmt

REPO = pathlib.Path(__file__).resolve().parent.parent
DATA = pathlib.Path(os.environ.get("DMORPH_SHARED_DATA", REPO.parent / "shared" / "data"))
SCAPE = DATA / "scape"


def landmarks():
    """SCAPE landmark vertex ids (0-based), in the order of landmarks/1.info."""
    return np.loadtxt(SCAPE / "landmarks" / "1.pid", usecols=0).astype(np.int64)


def forearm_parts(V, F, regions):
    """Vertex masks: forearm+hand (rigid), body, and the elbow conjunction,
    from geodesic distances to the right middle-finger landmark (11) against
    its distance to the right outer elbow (13)."""
    lm = landmarks()
    d_tip = regions.geodesic_distance(V, F, [lm[11]])
    reach = d_tip[lm[13]]
    arm = d_tip < 0.85 * reach
    elbow = (d_tip >= 0.85 * reach) & (d_tip <= 1.15 * reach)
    body = ~arm & ~elbow
    return arm, body, elbow


def most_turned_pose(V, arm, body, read_mesh):
    """(angle in degrees, k, vertices) of the pose mesh001..009 whose forearm
    turns most relative to the body (a pose may turn the whole body)."""
    from deformation_morph.core.rotation import kabsch, rotation_angle

    best = None
    for k in range(1, 10):
        Vk = read_mesh(SCAPE / f"mesh{k:03d}.off").V
        Rb, _ = kabsch(V[body], Vk[body])
        Ra, _ = kabsch(V[arm], Vk[arm])
        angle = np.degrees(rotation_angle(Rb.T @ Ra))
        if best is None or angle > best[0]:
            best = (angle, k, Vk)
    return best


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--samples", type=int, default=8)
    args = parser.parse_args(argv)

    from deformation_morph.core import mesh, parts, reconstruct, regions
    from deformation_morph.core.deformation import deformation_matrices, edge_matrices
    from deformation_morph.core.meshfile import read_mesh
    from deformation_morph.core.solve import default_backend

    if not (SCAPE / "mesh000.off").exists():
        print(f"SCAPE not found at {SCAPE}: skipped (research data, not in the repository)")
        return 0
    T = read_mesh(SCAPE / "mesh000.off")
    V, F = T.V, T.triangles()[0]
    arm, body, elbow = forearm_parts(V, F, regions)
    angle, k, M = most_turned_pose(V, arm, body, read_mesh)
    n, m, N = len(V), len(F), args.samples
    print(f"SCAPE mesh000 -> mesh{k:03d} ({n} vertices, {m} triangles); right forearm turns "
          f"{angle:.0f}° relative to the body ({arm.sum()} forearm vertices); {N} samples; "
          f"solver back-end {default_backend()}; "
          f"best of {args.repeats}")

    def factor():
        reconstruct.clear_cache()
        return reconstruct.reconstructor_for(F, n)

    t_factor, rec = best_of(factor, args.repeats)
    E = edge_matrices(V, F)
    t_solve, _ = best_of(lambda: rec.solve(E, V), args.repeats)
    t_Q, Q = best_of(lambda: deformation_matrices(V, M, F), args.repeats)
    t_ramp, (_, Wv, Wf) = best_of(lambda: regions.conjunction_weights(
        V, F, {"body": body * 1.0, "arm": arm * 1.0}, [elbow]), args.repeats)
    morpher = parts.Morpher(V, F, M, Q=Q)
    # Both parts' rotations are taken out: the body may turn as a whole too.
    fit = np.stack([body, arm]) * 1.0

    def build(mode):
        f = morpher.blend_function(mode, rotation_weights=Wv, rotation_parts=fit)
        slider = parts.sample_slider(f, N)
        slider.keyframes()
        return slider

    def from_scratch():
        Qs = deformation_matrices(V, M, F)
        _, W, _ = regions.conjunction_weights(V, F, {"body": body * 1.0, "arm": arm * 1.0}, [elbow])
        f = parts.Morpher(V, F, M, Q=Qs).blend_function(
            "pose", rotation_weights=W, rotation_parts=fit)
        return parts.sample_slider(f, N)

    t_pose, slider = best_of(lambda: build("pose"), args.repeats)
    t_scratch, _ = best_of(from_scratch, args.repeats)
    t_tri, slider_tri = best_of(lambda: build("triangle"), args.repeats)
    t_lin, slider_lin = best_of(lambda: build("linear"), args.repeats)

    print()
    print(f"  reconstruction factorisation (once per topology)      {fmt(t_factor)}")
    print(f"  bare solve, one shape                                  {fmt(t_solve)}")
    print(f"  deformation matrices of the model                      {fmt(t_Q)}")
    print(f"  forearm ramp (Dijkstra geodesics, partition of unity)  {fmt(t_ramp)}")
    print(f"  {N}-sample pose-separated slider (matrices, ramp given)  {fmt(t_pose)}"
          f"   = {t_pose / t_solve:.1f} bare solves")
    print(f"  {N}-sample pose-separated slider from scratch            {fmt(t_scratch)}")
    print(f"  {N}-sample per-triangle slider                           {fmt(t_tri)}")
    print(f"  {N}-sample linear slider (sampled, for comparison)       {fmt(t_lin)}")

    armf = arm[F].all(axis=1)
    A0 = mesh.face_areas(V, F)[armf]
    A_mean = 0.5 * (A0.sum() + mesh.face_areas(M, F)[armf].sum())
    print("\n  forearm at ω = 0.5 (area / mean of the ends, smallest triangle area ratio):")
    modes = (("linear", slider_lin), ("pose-separated", slider), ("per-triangle", slider_tri))
    for name, s in modes:
        X = s.evaluate(0.5, basis=V) if 0.5 in s.omegas else morpher.blend_function(
            {"linear": "linear", "pose-separated": "pose", "per-triangle": "triangle"}[name],
            rotation_weights=Wv, rotation_parts=fit)(0.5)
        a = mesh.face_areas(X, F)[armf]
        print(f"    {name:15s} {a.sum() / A_mean:.4f}   {(a / A0).min():.4f}")

    goal = t_pose < 1.0
    print(f"\ngoal: an {N}-sample pose-separated slider for SCAPE in under 1 s: "
          f"{'met' if goal else 'NOT met'} ({t_pose:.3f} s; from scratch {t_scratch:.3f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
