# SPDX-License-Identifier: GPL-3.0-or-later
"""Speed of mesh file writing and reading (``core.meshfile``) on a 200k-vertex mesh.

The mesh is the procedural creature at subdivision level 5
(``core.primitives.creature``: 198,658 vertices, 397,312 triangles), moved
to 1e6 from the origin, where nine significant digits are not enough.

Rows, each the best of ``--repeats`` in this process:

* writing OBJ, OFF, ASCII PLY, binary PLY and STL with ``write_mesh``, beside
  the writer it replaced (``np.savetxt`` with ``%.9g`` and a Python join per
  face, kept here as the reference) and trimesh 5.2.4's exporter;
* reading each back with ``read_mesh``, beside trimesh's loader
  (``process=False, maintain_order=True``: no merging, the file's order);
* whether the coordinates read back bit for bit (``exact``), and for the
  ``%.9g`` reference the largest error as a share of the diagonal.

Run: ``.venv/5.0/bin/python benchmarks/bench_meshfile.py [--repeats 3] [--resolution 5]``.
"""

import argparse
import os
import subprocess
import tempfile
import types

import numpy as np

from timing import best_of, fmt

from deformation_morph.core import meshfile, primitives
from deformation_morph.core.mesh import bounding_box_diagonal


def previous_obj_writer(path, V, F):
    """The writer before issue 12: nine digits, a Python join per face."""
    with open(path, "w", encoding="utf-8") as fh:
        np.savetxt(fh, V, fmt="v %.9g %.9g %.9g")
        fh.writelines("f " + " ".join(str(int(i) + 1) for i in p) + "\n" for p in F)


def previous_module(ref):
    """core/meshfile.py as it was at git ``ref``, imported beside today's."""
    source = subprocess.run(["git", "show", f"{ref}:core/meshfile.py"], capture_output=True,
                            text=True, check=True, cwd=os.path.dirname(os.path.dirname(
                                os.path.abspath(__file__)))).stdout
    module = types.ModuleType("deformation_morph.core._previous_meshfile")
    module.__package__ = "deformation_morph.core"
    exec(compile(source, f"{ref}:core/meshfile.py", "exec"), module.__dict__)
    return module


def trimesh_export(path, V, F, **options):
    import trimesh

    mesh = trimesh.Trimesh(V, F, process=False)
    with open(path, "wb") as fh:
        data = mesh.export(file_type=os.path.splitext(path)[1][1:], **options)
        fh.write(data.encode() if isinstance(data, str) else data)


def trimesh_load(path):
    import trimesh

    return trimesh.load(path, process=False, maintain_order=True, force="mesh")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--resolution", type=int, default=5)
    parser.add_argument("--previous", metavar="REF",
                        help="also time core/meshfile.py as it was at this git ref "
                             "(e.g. main before issue 12), in this process")
    args = parser.parse_args()
    V, F = primitives.creature(primitives.CAT, resolution=args.resolution)
    V = V + 1e6
    diagonal = bounding_box_diagonal(V)
    try:
        import trimesh  # noqa: F401
        have_trimesh = True
    except ImportError:
        have_trimesh = False
        print("trimesh is not installed (requirements/bench.txt): its columns are left out")
    print(f"mesh: {len(V)} vertices, {len(F)} triangles, at 1e6 from the origin; "
          f"best of {args.repeats}")
    cases = [("OBJ", ".obj", False), ("OFF", ".off", False), ("PLY ascii", ".ply", False),
             ("PLY binary", ".ply", True), ("STL binary", ".stl", False)]
    print(f"{'format':12s} {'write':>11s} {'trimesh':>11s} {'read':>11s} {'trimesh':>11s}  "
          "exact  size")
    with tempfile.TemporaryDirectory() as tmp:
        for label, suffix, binary in cases:
            path = os.path.join(tmp, "m" + suffix)
            t_write, _ = best_of(lambda: meshfile.write_mesh(path, V, F, binary=binary),
                                 args.repeats)
            size = os.path.getsize(path)
            t_read, back = best_of(lambda: meshfile.read_mesh(path), args.repeats)
            exact = "yes" if suffix == ".stl" or np.array_equal(back.V, V) else "NO"
            if suffix == ".stl":
                exact = "f32"
            tm_write = tm_read = "-"
            if have_trimesh:
                other = os.path.join(tmp, "t" + suffix)
                options = {"encoding": "binary" if binary else "ascii"} if suffix == ".ply" \
                    else {}
                if suffix != ".off":
                    tm_write = fmt(best_of(lambda: trimesh_export(other, V, F, **options),
                                           args.repeats)[0])
                tm_read = fmt(best_of(lambda: trimesh_load(path), args.repeats)[0])
            print(f"{label:12s} {fmt(t_write)} {tm_write:>11s} {fmt(t_read)} {tm_read:>11s}  "
                  f"{exact:5s}  {size / 1e6:.1f} MB")
        path = os.path.join(tmp, "old.obj")
        t_old, _ = best_of(lambda: previous_obj_writer(path, V, F), args.repeats)
        back = meshfile.read_mesh(path)
        error = np.abs(back.V - V).max() / diagonal
        print(f"{'OBJ %.9g':12s} {fmt(t_old)} {'':>11s} {'':>11s} {'':>11s}  "
              f"max error {100 * error:.3g} % of the diagonal (the writer before issue 12)")
        if args.previous:
            old = previous_module(args.previous)
            print(f"core/meshfile.py at {args.previous}:")
            for label, suffix, binary in cases:
                path = os.path.join(tmp, "m" + suffix)
                meshfile.write_mesh(path, V, F, binary=binary)
                t_read, back = best_of(lambda: old.read_mesh(path), args.repeats)
                t_write = "-"
                if not binary:
                    t_write = fmt(best_of(lambda: old.write_mesh(path, V, F), args.repeats)[0])
                print(f"{label:12s} {t_write:>11s} {'':>11s} {fmt(t_read)}")
        # Mixed polygons take the general (not one-block) paths.
        mixed = meshfile.Polygons.from_lists(V, [f.tolist() for f in F[:-2]]
                                             + [[F[-2, 0], F[-2, 1], F[-2, 2], F[-1, 2]]])
        for label, suffix, binary in [("PLY bin mix", ".ply", True), ("OBJ mixed", ".obj", False)]:
            path = os.path.join(tmp, "mixed" + suffix)
            t_write, _ = best_of(lambda: meshfile.write_mesh(path, V, mixed, binary=binary),
                                 args.repeats)
            t_read, back = best_of(lambda: meshfile.read_mesh(path), args.repeats)
            print(f"{label:12s} {fmt(t_write)} {'':>11s} {fmt(t_read)} {'':>11s}  "
                  f"{'yes' if np.array_equal(back.V, V) else 'NO':5s}  "
                  f"(one quad among triangles)")


if __name__ == "__main__":
    main()
