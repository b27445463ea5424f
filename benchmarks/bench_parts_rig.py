# SPDX-License-Identifier: GPL-3.0-or-later
"""Build Rig time of an 8-sample pose-separated slider in Blender, beside a
bare solve.

Two meshes of about 12.5k vertices:

* SCAPE mesh000 -> the pose whose right forearm turns most against the body
  (12,500 vertices; ``../shared/data/scape``, research data, skipped with a
  message when absent). Parts painted as vertex groups: ``part.arm``
  (forearm and hand, geodesically from the middle-finger landmark),
  ``blend.elbow``, and the rest of the body as the implicit part.
* A made dog (``core.primitives.creature(DOG, resolution=3)``, 12,418
  vertices) whose ears turn from hanging to pricked (110°): ``part.ear_l``,
  ``part.ear_r``, ``blend.ear_root``.

Rows (best of ``--repeats``, the extension enabled in the bpy module):

* bare solve: one shape, 3 columns, through the cached factorisation;
* the core's sampled slider alone (``Morpher.blend_function("pose")`` +
  ``sample_slider``, matrices and ramps given);
* Build Rig, first build of the object (factorisation of a new topology,
  reading the groups, geodesic ramps, matrices, the N-sample solve, writing
  N-1 shape keys and their hat drivers);
* Build Rig again (a rebuild: cached factorisation);
* one frame of playback: the depsgraph evaluating the N-1 in-betweens.

    .venv/5.0/bin/python benchmarks/bench_parts_rig.py [--repeats 3] [--samples 8]
"""

import argparse
import os
import pathlib
import sys
import time

import numpy as np
from timing import best_of, fmt

REPO = pathlib.Path(__file__).resolve().parent.parent
DATA = pathlib.Path(os.environ.get("DMORPH_SHARED_DATA", REPO.parent / "shared" / "data"))
SCAPE = DATA / "scape"


def enable_extension():
    """The checkout enabled in bpy, every module imported (``ext.services.rig``)."""
    from deformation_morph.develop import enable_checkout
    from deformation_morph.extension import import_all

    return import_all(enable_checkout(prefix="dmorph-bench-", cleanup=True))


def scape_case(regions, read_mesh):
    """(label, V, F, model, {group: mask}) for SCAPE, or None when absent."""
    from bench_parts import forearm_parts, most_turned_pose

    if not (SCAPE / "mesh000.off").exists():
        return None
    T = read_mesh(SCAPE / "mesh000.off")
    V, F = T.V, T.triangles()[0]
    arm, body, elbow = forearm_parts(V, F, regions)
    angle, k, M = most_turned_pose(V, arm, body, read_mesh)
    label = f"SCAPE mesh000 -> mesh{k:03d} (forearm turns {angle:.0f}° against the body)"
    return label, V, F, M, {"part.arm": arm, "blend.elbow": elbow}


def dog_case(primitives):
    V, F = primitives.creature(primitives.DOG, resolution=3)
    M, _ = primitives.creature(primitives.DOG, ear_angle=5.0, resolution=3)
    moved = np.linalg.norm(M - V, axis=1)
    ears = moved > 0.25 * moved.max()
    root = (moved > 1e-9) & ~ears
    label = "made dog, ears from hanging to pricked (110°)"
    return label, V, F, M, {"part.ear_l": ears & (V[:, 1] > 0), "part.ear_r": ears & (V[:, 1] < 0),
                            "blend.ear_root": root}


def run_case(ext, case, samples, repeats):
    import bpy

    mesh_io, shape_keys, groups = ext.bridge.mesh, ext.bridge.shape_keys, ext.bridge.vertex_groups
    rig, sliders, parts_ops = ext.services.rig, ext.services.sliders, ext.services.parts
    from deformation_morph.core import parts, reconstruct
    from deformation_morph.core.deformation import edge_matrices, matrices_to_models

    label, V, F, M, painted = case
    n, m = len(V), len(F)
    bpy.ops.wm.read_homefile(use_empty=True)
    reconstruct.clear_cache()
    ob = mesh_io.new_mesh_object("Template", V, F)
    shape_keys.ensure_basis(ob)
    shape_keys.write_key(ob, "Model", M)
    for name, mask in painted.items():
        groups.assign_weight(ob, name, np.flatnonzero(mask), 1.0)
    slider = sliders.add_slider(ob, "Pose", model_key="Model", mode='POSE')
    slider.samples = samples

    start = time.perf_counter()
    result = rig.build_rig(ob)
    t_first = time.perf_counter() - start
    t_rebuild, _ = best_of(lambda: rig.build_rig(ob), repeats)

    Vb = shape_keys.read_key(ob, "Basis")
    setup = parts_ops.read_parts(ob, Vb, F)
    Q = matrices_to_models(Vb, shape_keys.read_key(ob, "Model")[None], F)[0]
    morpher = parts.Morpher(Vb, F, shape_keys.read_key(ob, "Model"), Q=Q)
    rec = reconstruct.reconstructor_for(F, n)
    E = edge_matrices(Vb, F)
    t_solve, _ = best_of(lambda: rec.solve(E, Vb), repeats)
    t_core, _ = best_of(lambda: parts.sample_slider(morpher.blend_function(
        "pose", rotation_weights=setup.vertex_weights, rotation_parts=setup.painted),
        samples), repeats)

    def frame():
        ob[slider.prop_name] = float(np.random.rand())
        ob.update_tag()
        bpy.context.view_layer.update()
        ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
        ev.to_mesh()
        ev.to_mesh_clear()

    t_frame, _ = best_of(frame, max(3, repeats))
    print(f"\n{label}: {n} vertices, {m} triangles, parts {setup.names}, "
          f"{len(result.keys)} in-between keys")
    print(f"  bare solve, one shape                                  {fmt(t_solve)}")
    print(f"  core sampled slider ({samples} samples, matrices and ramps given) {fmt(t_core)}"
          f"   = {t_core / t_solve:.1f} bare solves")
    print(f"  Build Rig, first build (new topology)                  {fmt(t_first)}")
    print(f"  Build Rig, rebuild                                     {fmt(t_rebuild)}")
    print(f"  one frame of playback (depsgraph, {len(result.keys)} keys)            "
          f"{fmt(t_frame)}")
    return t_first, t_rebuild


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--samples", type=int, default=8)
    args = parser.parse_args(argv)
    ext = enable_extension()
    from deformation_morph.core import primitives, regions
    from deformation_morph.core.meshfile import read_mesh
    from deformation_morph.core.solve import default_backend

    print(f"{args.samples}-sample pose-separated slider through Build Rig; solver back-end "
          f"{default_backend()}; best of {args.repeats}")
    cases = [dog_case(primitives)]
    scape = scape_case(regions, read_mesh)
    if scape is None:
        print(f"SCAPE not found at {SCAPE}: only the made mesh (research data, not in the "
              "repository)")
    else:
        cases.insert(0, scape)
    times = [run_case(ext, case, args.samples, args.repeats) for case in cases]
    first, rebuild = times[0]
    goal = rebuild < 1.0
    print(f"\ngoal: an {args.samples}-sample pose-separated slider for "
          f"{'SCAPE' if scape else 'a 12.5k-vertex mesh'} in under 1 s: "
          f"{'met' if goal else 'NOT met'} (rebuild {rebuild:.3f} s, first build {first:.3f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
