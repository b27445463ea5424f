# SPDX-License-Identifier: GPL-3.0-or-later
"""docs/drive.png: a few frames of a model driven by a depth sequence.

Builds the made humanoid rig (core.humanoid) in Blender, poses it through
the known motion with Blender's Armature modifier, ray casts the depth
frames (numpy z-buffer, 16-bit PNG in mm), resets the pose, drives the rig
by those frames (services.drive.run_drive, what the operator and
``dmorph drive`` call) and renders the keyed armature's mesh with Workbench.
Top row: the depth frames the fit saw (nearer is brighter); bottom row: the
driven model at those frames, seen from the side-front.

Run: .venv/5.0/bin/python scripts/drive_figure.py [--out docs/drive.png]
"""

import argparse
import math
import os
import sys
import tempfile

import bpy
import numpy as np

from deformation_morph.bridge import armature as armature_io
from deformation_morph.bridge.mesh import evaluated_vertices
from deformation_morph.bridge import render as render_io
from deformation_morph.core import depth as core_depth
from deformation_morph.core import humanoid, skinning
from deformation_morph.services.drive import DriveOptions, run_drive

FRAMES = 8
SHOW = (1, 3, 5, 8)
TILE = (240, 240)
K = core_depth.Intrinsics(260.0, 260.0, 159.5, 119.5)


def build_rig():
    made = humanoid.humanoid(1.0)
    arm, body = armature_io.new_humanoid_rig(made)
    for p in body.data.polygons:
        p.use_smooth = True
    mat = bpy.data.materials.new("Skin")
    mat.diffuse_color = (0.85, 0.62, 0.48, 1.0)
    body.data.materials.append(mat)
    return made, arm, body


def camera(name, location, rotation, lens):
    data = bpy.data.cameras.new(name)
    data.lens, data.sensor_width = lens, 36.0
    ob = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler = location, rotation
    return ob


def load_rgb(path):
    image = bpy.data.images.load(path)
    w, h = image.size
    px = np.empty(w * h * image.channels, dtype=np.float32)
    image.pixels.foreach_get(px)
    bpy.data.images.remove(image)
    return px.reshape(h, w, -1)[::-1, :, :3]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "docs",
                                                      "drive.png"))
    args = parser.parse_args()
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    made, arm, body = build_rig()
    depth_cam = camera("DepthCam", (0.0, -3.2, 1.0), (math.pi / 2, 0, 0), 260.0 * 36.0 / 320.0)
    view_cam = camera("ViewCam", (2.6, -3.4, 1.3), (math.radians(87), 0, math.radians(37)), 60.0)
    scene.render.resolution_x, scene.render.resolution_y = 320, 240
    scene.camera = depth_cam
    poses = humanoid.walk_animation(made.skeleton, FRAMES)
    tmp = tempfile.mkdtemp(prefix="dmorph-drive-")
    M = np.eye(4)
    M[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    M[:3, 3] = (0.0, -3.2, 1.0)
    view = core_depth.View(K, 320, 240, M)
    depths = []
    for i, pose in enumerate(poses):
        armature_io.apply_pose(arm, pose.rotations, pose.translation)
        d = view.render(evaluated_vertices(body), made.F)
        core_depth.write_depth_png(os.path.join(tmp, f"frame_{i + 1:04d}.png"), d)
        depths.append(d)
    armature_io.reset_pose(arm)
    fitted = run_drive(arm, body, scene, tmp, DriveOptions(near=0.5, far=6.0, frame_start=1),
                       camera=depth_cam).poses
    errors = [np.degrees(skinning.joint_angle_errors(p, t)).mean() for p, t in zip(fitted, poses)]
    print("mean joint-angle error per frame (deg):", np.round(errors, 2))

    scene.camera = view_cam
    scene.world = bpy.data.worlds.new("Backdrop")
    scene.world.color = (0.55, 0.6, 0.66)
    tiles_top, tiles_bottom = [], []
    for f in SHOW:
        path = render_io.render_still(scene, os.path.join(tmp, f"render_{f}.png"), frame=f,
                                      resolution=TILE)
        tiles_bottom.append(load_rgb(path))
        d = depths[f - 1]
        body_px = d > 0
        grey = np.zeros_like(d)
        if body_px.any():
            lo, hi = d[body_px].min(), d[body_px].max()
            grey[body_px] = 0.25 + 0.75 * (hi - d[body_px]) / max(hi - lo, 1e-9)
        # Centre-crop the 320x240 depth frame to the tile's 240x240.
        crop = grey[:, 40:280]
        tiles_top.append(np.repeat(crop[:, :, None], 3, axis=2))
    save_figure([tiles_top, tiles_bottom], args.out)
    return 0


def save_figure(rows, path):
    """Rows of RGB tiles ((h, w, 3) float arrays, top row first) as one PNG."""
    figure = np.concatenate([np.concatenate(row, axis=1) for row in rows], axis=0)
    h, w, _ = figure.shape
    image = bpy.data.images.new("figure", w, h, alpha=False)
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., :3] = figure[::-1]
    image.pixels.foreach_set(rgba.ravel())
    image.filepath_raw = os.path.abspath(path)
    image.file_format = 'PNG'
    image.save()
    print(f"wrote {os.path.abspath(path)} ({os.path.getsize(path) // 1024} KB, {w}x{h})")


if __name__ == "__main__":
    sys.exit(main())
