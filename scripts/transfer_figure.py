# SPDX-License-Identifier: GPL-3.0-or-later
"""docs/transfer.png: a shape key carried onto a mesh of another shape and topology.

The made cat (``core.primitives``, resolution 2: 3,106 vertices) has a key
"Look back" (its head turned 70° about the vertical, towards the camera, and nodded down 25°);
Transfer Shape Keys (``services.transfer_scene``, what the
operator and ``dmorph transfer`` call) carries it onto the made horse at
resolution 3 (12,418 vertices, other triangles, other proportions), with
every fourth cage vertex as a marker pair. Rendered with Workbench: top the
cat at rest and with its key at 1, bottom the horse at rest and with the
transferred key at 1.

Run: .venv/5.0/bin/python scripts/transfer_figure.py [--out docs/transfer.png]
"""

import argparse
import os
import sys
import tempfile

import bpy
import numpy as np
from mathutils import Vector

from deformation_morph.bridge import markers, shape_keys
from deformation_morph.bridge import render as render_io
from deformation_morph.bridge.mesh import new_mesh_object
from deformation_morph.core.primitives import CAT, HORSE, creature_quads
from deformation_morph.services import transfer, transfer_scene
from drive_figure import camera, load_rgb, save_figure

TILE = (300, 240)
NECK = np.array([0.55, 0.0, 0.75])


def turn(V, axis, degrees, start, width, pivot):
    """Turn each point about ``axis`` through ``pivot`` by ``degrees`` times a
    smoothstep of its x from ``start`` over ``width`` (negative: backwards)."""
    s = np.clip((V[:, 0] - start) / width, 0, 1)
    a = np.radians(degrees) * s * s * (3 - 2 * s)
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    d = V - pivot
    c, s_ = np.cos(a)[:, None], np.sin(a)[:, None]
    return pivot + d * c + np.cross(k, d) * s_ + k * (d @ k)[:, None] * (1 - c)


def look_back(V):
    V = turn(V, (0, 1, 0), 25, 0.5, 0.3, NECK)
    return turn(V, (0, 0, 1), -70, 0.55, 0.3, NECK)


def creature_object(name, params, resolution, location, colour):
    V, Q = creature_quads(params, resolution=resolution)
    ob = new_mesh_object(name, V, Q)
    for p in ob.data.polygons:
        p.use_smooth = True
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = colour
    ob.data.materials.append(mat)
    ob.location = location
    return ob, V


def render(scene, tmp, name):
    return load_rgb(render_io.render_still(scene, os.path.join(tmp, f"{name}.png"),
                                           resolution=TILE))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "docs",
                                                      "transfer.png"))
    args = parser.parse_args()
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    cat, Vc = creature_object("Cat", CAT, 2, (0.0, 0.0, 0.0), (0.85, 0.62, 0.40, 1.0))
    horse, _ = creature_object("Horse", HORSE, 3, (0.0, 0.0, 0.0), (0.55, 0.42, 0.32, 1.0))
    for i in range(0, 196, 4):
        markers.add_marker(cat, f"marker.{i:03d}", i)
        markers.add_marker(horse, f"marker.{i:03d}", i)
    shape_keys.ensure_basis(cat)
    shape_keys.write_key(cat, "Look back", look_back(Vc))
    job = transfer_scene.prepare(cat, horse, transfer.TransferOptions())
    result = transfer_scene.run(job)
    written = transfer_scene.write(job, result)
    print(transfer_scene.summary(written, "Cat", "Horse"))

    scene.world = bpy.data.worlds.new("Backdrop")
    scene.world.color = (0.55, 0.6, 0.66)
    tmp = tempfile.mkdtemp(prefix="dmorph-transfer-")
    rows = []
    for ob, distance in ((cat, 3.4), (horse, 4.6)):
        others = [o for o in (cat, horse) if o != ob]
        for o in others:
            o.hide_render = True
        ob.hide_render = False
        lo, hi = np.array(ob.bound_box).min(axis=0), np.array(ob.bound_box).max(axis=0)
        centre = (lo + hi) / 2
        location = centre + distance * np.array([0.55, -0.8, 0.3])
        aim = Vector(centre - location).to_track_quat('-Z', 'Y').to_euler()
        scene.camera = camera(f"View{ob.name}", tuple(location), tuple(aim), 50.0)
        row = []
        for value in (0.0, 1.0):
            ob.data.shape_keys.key_blocks["Look back"].value = value
            row.append(render(scene, tmp, f"{ob.name}_{value}"))
        rows.append(row)
    save_figure(rows, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
