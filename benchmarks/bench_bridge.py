# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender-side reads of the bridge, each beside the way it is not done.

* Vertex-group weights (``bridge.vertex_groups.read_weights``): Blender has
  no bulk read for them; one pass over every vertex's ``groups`` beside
  ``VertexGroup.weight(i)`` per vertex (which raises for vertices outside
  the group, so its cost depends on the painting), on a grid of 100,489
  vertices with a second, overlapping group, for groups holding 1 %, 50 %
  and all of the vertices.
* Depth frames (``bridge.depth_io.read_depth_image``): a 640x480 16-bit PNG
  in millimetres read through Blender's image loader beside the pure-Python
  decoder of ``core.png``, on a frame libpng wrote (Blender's writer, with
  row filters, as a sensor's tools write them) and on one the core wrote
  (no filters).

Run: .venv/5.0/bin/python benchmarks/bench_bridge.py [--repeats N]
"""

import argparse
import os
import sys
import tempfile

import numpy as np

from timing import best_of, fmt

SIDE = 317  # 317 x 317 = 100,489 vertices


def vertex_group_rows(ext, repeats):
    import bpy

    x, y = np.meshgrid(np.linspace(0, 1, SIDE), np.linspace(0, 1, SIDE))
    V = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i, j = np.meshgrid(np.arange(SIDE - 1), np.arange(SIDE - 1), indexing="ij")
    a = (i * SIDE + j).ravel()
    quads = np.stack([a, a + 1, a + SIDE + 1, a + SIDE], axis=1)
    n = len(V)
    rows = []
    for share in (0.01, 0.5, 1.0):
        bpy.ops.wm.read_homefile(use_empty=True)
        ob = ext.bridge.mesh.new_mesh_object("Grid", V, quads)
        members = np.arange(int(share * n))
        ext.bridge.vertex_groups.assign_weight(ob, "part.a", members, 0.5)
        ext.bridge.vertex_groups.assign_weight(ob, "part.b", np.arange(n // 2, n), 1.0)
        group = ob.vertex_groups["part.a"]

        def per_vertex():
            w = np.zeros(n)
            for k in range(n):
                try:
                    w[k] = group.weight(k)
                except RuntimeError:
                    pass
            return w

        t_pass, w_pass = best_of(lambda: ext.bridge.vertex_groups.read_weights(ob, "part.a"),
                                 repeats)
        t_each, w_each = best_of(per_vertex, repeats)
        assert np.array_equal(w_pass, w_each)
        rows.append((share, t_pass, t_each))
    return rows


def depth_png_rows(ext, repeats):
    from deformation_morph.core import png
    from dmtest import libpng_depth_png

    rng = np.random.default_rng(0)
    v, u = np.mgrid[0:480, 0:640]
    mm = (1500 + 2 * u + 3 * v + rng.integers(0, 50, size=u.shape)).astype(np.uint16)
    mm[100:200, 100:300] = 0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        ours = os.path.join(tmp, "core.png")
        png.write_png(ours, mm)
        filtered = os.path.join(tmp, "libpng.png")
        libpng_depth_png(filtered, mm)
        for label, path in (("libpng, row filters", filtered), ("core.png, no filters", ours)):
            t_blender, d = best_of(lambda: ext.bridge.depth_io.read_depth_image(path), repeats)
            t_python, m = best_of(lambda: png.read_png(path), repeats)
            assert np.array_equal(d, m * 0.001)
            rows.append((label, t_blender, t_python))
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    from deformation_morph.develop import enable_checkout
    from deformation_morph.extension import import_all

    ext = import_all(enable_checkout(prefix="dmorph-bench-", cleanup=True))
    print(f"vertex-group weights, {SIDE * SIDE:,} vertices (best of {args.repeats})")
    print(f"{'group holds':>12}  {'one pass (ours)':>16}  {'weight(i) per vertex':>21}")
    for share, t_pass, t_each in vertex_group_rows(ext, args.repeats):
        print(f"{100 * share:11.0f}%  {fmt(t_pass):>16}  {fmt(t_each):>21}")
    print(f"\n16-bit depth PNG, 640x480 (best of {args.repeats})")
    print(f"{'frame written by':>22}  {'Blender loader (ours)':>22}  {'core.png':>10}  {'ratio':>6}")
    for label, t_blender, t_python in depth_png_rows(ext, args.repeats):
        print(f"{label:>22}  {fmt(t_blender):>22}  {fmt(t_python):>10}  "
              f"{t_python / t_blender:5.1f}x")
    return 0


if __name__ == "__main__":
    # The made test frames come from the tests' helpers.
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
    sys.exit(main())
