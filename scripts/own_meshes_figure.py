# SPDX-License-Identifier: GPL-3.0-or-later
"""docs/own_meshes.png: a user's own Y-up meshes, start to finish, by the command line.

The made cat and horse (``core.primitives``; the horse re-tessellated) are
written as a Y-up package writes them (forward -Z). Then only verbs run:
``correspond --up Y``, ``parts`` (left: the rig description's head, a
geodesic ball around the nose marker, its neck ramp and the rest) and
``rig`` with ``up = "Y"`` and a merge slider taking the head from the horse
(sizes normalised), and ``render --view side --fill 0.8`` (right: the merged
frame). ``tests/blender/test_own_meshes.py`` runs the same chain and checks
the pixels.

Run: .venv/5.0/bin/python scripts/own_meshes_figure.py [--out docs/own_meshes.png]
"""

import argparse
import os
import pathlib
import subprocess
import tempfile

import numpy as np

from deformation_morph.core import meshfile
from deformation_morph.core.axes import file_axes
from deformation_morph.core.mesh import farthest_points
from deformation_morph.core.png import read_png, write_png
from deformation_morph.core.primitives import CAT, HORSE, creature, subdivide

REPO = pathlib.Path(__file__).resolve().parent.parent
TILE = (400, 240)
FACE_MINUS_Y = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def dmorph(*args):
    subprocess.run([str(REPO / "dmorph"), *map(str, args)], check=True, stdout=subprocess.DEVNULL)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "docs" / "own_meshes.png"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as d:
        d = pathlib.Path(d)
        yup = file_axes(up="Y")
        Vc, Fc = creature(CAT)
        Vt, Ft = subdivide(*creature(HORSE), 1, method="midpoint")
        meshfile.write_mesh(d / "cat.obj", yup.from_blender(Vc @ FACE_MINUS_Y.T), Fc)
        meshfile.write_mesh(d / "horse.off", yup.from_blender(Vt @ FACE_MINUS_Y.T), Ft)
        (d / "pairs.txt").write_text("".join(f"{i} {i}\n" for i in farthest_points(Vc, 40)))
        (d / "rig.toml").write_text(f'''
template = "cat.obj"
up = "Y"
camera = true
light = true
frames = [1, 10]
markers = {{"marker.nose" = {int(np.argmax(Vc[:, 0]))}}}
[models]
Horse = "horse_unified.obj"
[groups]
"part.head" = {{around = ["marker.nose"], radius = 0.25}}
"blend.neck" = {{difference = [{{around = ["marker.nose"], radius = 0.33}}, "part.head"]}}
[[sliders]]
name = "Horse head"
kind = "merge"
merge = {{"part.head" = "Horse", rest = "template"}}
keyframes = [[1, 0.0], [10, 1.0]]
''')
        size = f"{TILE[0]}x{TILE[1]}"
        dmorph("correspond", d / "cat.obj", d / "horse.off", "--markers", d / "pairs.txt",
               "--out", d / "horse_unified.obj", "--up", "Y")
        dmorph("parts", d / "rig.toml", "--out", d / "parts.png", "--view", "side", "--size", size)
        dmorph("rig", "--spec", d / "rig.toml", "--out", d / "chimera.blend")
        dmorph("render", d / "chimera.blend", "--out", d / "side", "--view", "side", "--fill",
               "0.8", "--frames", "10", "--size", size)
        tiles = [read_png(d / "parts.png")[..., :3], read_png(d / "side" / "frame_0010.png")[..., :3]]
    figure = np.concatenate(tiles, axis=1)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    write_png(args.out, figure)
    print(f"wrote {args.out} ({figure.shape[1]}x{figure.shape[0]})")


if __name__ == "__main__":
    main()
