# SPDX-License-Identifier: GPL-3.0-or-later
"""Depth driving in Blender: depth images, cameras, skinned models and keyframes.

- :func:`read_depth_image` reads a frame, 16-bit PNG in millimetres
  (Blender's image loader, as data) or float EXR in metres (:mod:`core.exr`,
  as stored, a colour tag's encoding undone), rows top first.
- :func:`camera_view` turns a Blender camera (or given intrinsics and the
  camera's placement) into a :class:`core.depth.View` in armature space.
- :func:`skinned_model` reads a mesh bound to an armature (its base mesh,
  vertex groups named after the bones, the Armature modifier's convention
  of weights normalised per vertex, Limit Rotation constraints as joint
  limits) into a :class:`core.skinning.SkinnedModel`.
- :func:`keyframe_poses` keys fitted poses on the armature
  (rotation_quaternion of every bone, location of the roots), so the mesh
  replays the motion (the run itself is :class:`services.drive.DriveRun`).
"""

import dataclasses
import os

import bpy
import numpy as np

from ..core import depth as core_depth
from ..core import exr as core_exr
from ..core import skinning as core_skinning
from ..core.errors import InputError
from ..core.mesh import triangulate_polygons
from . import armature as armature_io
from . import images
from . import vertex_groups
from .mesh import ensure_object_mode_data, read_polygons, read_vertices

__all__ = ["DriveError", "read_depth_image", "write_depth_exr", "camera_view", "skinned_model",
           "find_bound_mesh", "keyframe_poses", "root_offset"]

# Blender's Euler orders the Limit Rotation constraint may be set to that mean XYZ here.
_XYZ_ORDERS = ("AUTO", "XYZ")


class DriveError(InputError):
    """Inputs the depth driving cannot use; the message names the object or file."""


def read_depth_image(path):
    """One depth frame -> (H, W) float64 metres, 0 where nothing was measured.

    ``.png``: 16-bit greyscale in millimetres, through Blender's image
    loader told before it decodes that the file is data (no colour
    conversion: the 16-bit values exactly), which on frames that libpng
    wrote with row filters (most sensors' tools) is faster than the
    pure-Python decoder of :mod:`core.png` (``benchmarks/bench_bridge.py``);
    that decoder serves where there is no Blender.

    ``.exr``: float metres, read as stored by :mod:`core.exr` (scanline
    files compressed NONE, RLE, ZIPS or ZIP: Blender's own and most tools'),
    whatever colour space the file is tagged with; a colour channel under a
    colour tag that encodes (Blender 5.0's plain ``image.save()`` of a float
    image stores sRGB-encoded values tagged ``srgb_rec709_display``) is
    decoded back to the linear values the writer was given
    (:func:`core.exr.depth_from_exr`). Other EXRs (PIZ, PXR24, B44, DWA,
    tiled, multi-part) go through Blender's loader as scene-linear values
    under the file's own colour space, which decodes such a tag the same
    way. Infinite, NaN or negative depths count as no reading.
    """
    ext = os.path.splitext(path)[1].lower()
    if not os.path.isfile(path):
        raise core_depth.DepthError(f"{path}: no such file")
    if ext not in (".png", ".exr"):
        raise core_depth.DepthError(f"{path}: depth frames must be .png (16-bit mm) or .exr (m)")
    if ext == ".exr":
        depth = _read_depth_exr(path)
        depth[~np.isfinite(depth) | (depth < 0)] = 0.0
        return np.ascontiguousarray(depth)
    try:
        pixels, is_float = images.read_image_file(path)
    except images.ImageError as exc:
        raise core_depth.DepthError(str(exc)) from None
    if not is_float:
        raise core_depth.DepthError(f"{path}: an 8-bit PNG cannot hold millimetre depths; "
                                    "need 16-bit greyscale")
    return np.rint(pixels[..., 0].astype(np.float64) * 65535.0) * 0.001


def _read_depth_exr(path):
    """An EXR's depth as the writer meant it: :mod:`core.exr`, else Blender's loader."""
    try:
        return core_exr.depth_from_exr(core_exr.read_exr(path), path)[0]
    except core_exr.ExrUnsupported:
        pass
    except core_exr.ExrError as exc:
        raise core_depth.DepthError(str(exc)) from None
    # Scene-linear under the file's own colour space (never data after the load: on a
    # file tagged sRGB that hands out the encoded values).
    try:
        pixels, _ = images.read_image_file(path, data=False)
    except images.ImageError as exc:
        raise core_depth.DepthError(str(exc)) from None
    return pixels[..., 0].astype(np.float64)


def write_depth_exr(path, depth):
    """(H, W) metres -> a full-float EXR (depth in R, G and B) Blender and other tools read.

    Full float, not half: half floats step by 2 mm at 4 m."""
    depth = np.asarray(depth, dtype=np.float32)
    rgba = np.ones(depth.shape + (4,), dtype=np.float32)
    rgba[..., :3] = depth[::-1, :, None]
    images.save_image(rgba, path, 'OPEN_EXR', data=True)


def camera_view(arm_ob, scene, camera=None, intrinsics=None, size=None):
    """The depth camera in the armature's space.

    Parameters
    ----------
    arm_ob : bpy.types.Object
        The armature whose space the fit works in.
    scene : bpy.types.Scene
        Gives the render resolution when ``size`` is None, and the active
        camera when ``camera`` is None.
    camera : bpy.types.Object or None
        A perspective camera: its lens gives the intrinsics (unless given)
        and its placement the view. Without any camera the depth camera is
        taken to sit at the world origin looking down -Z (Blender's camera
        axes).
    intrinsics : core.depth.Intrinsics or None
    size : (int, int) or None
        Image width and height in pixels (the depth frames' size).

    Returns
    -------
    core.depth.View
    """
    camera = camera if camera is not None else scene.camera
    if camera is not None and camera.type != 'CAMERA':
        raise DriveError(f"'{camera.name}' is a {camera.type.lower()}, not a camera")
    render = scene.render
    if size is None:
        scale = render.resolution_percentage / 100.0
        size = (int(render.resolution_x * scale), int(render.resolution_y * scale))
    width, height = int(size[0]), int(size[1])
    if intrinsics is None:
        if camera is None:
            raise DriveError("no camera: give the intrinsics fx,fy,cx,cy or a camera object")
        cam = camera.data
        if cam.type != 'PERSP':
            raise DriveError(f"camera '{camera.name}' is {cam.type.lower()}; depth cameras are "
                             "perspective (pinhole)")
        fit = cam.sensor_fit
        sensor = cam.sensor_height if fit == 'VERTICAL' else cam.sensor_width
        aspect = render.pixel_aspect_y / render.pixel_aspect_x
        intrinsics = core_depth.Intrinsics.from_lens(cam.lens, sensor, width, height, fit,
                                                     cam.shift_x, cam.shift_y, aspect)
    world_camera = np.eye(4) if camera is None else np.array(camera.matrix_world, dtype=np.float64)
    flip = np.diag([1.0, -1.0, -1.0, 1.0])  # computer-vision axes -> Blender camera axes
    model_world = np.array(arm_ob.matrix_world, dtype=np.float64)
    camera_to_model = np.linalg.inv(model_world) @ world_camera @ flip
    return core_depth.View(intrinsics, width, height, camera_to_model)


def find_bound_mesh(arm_ob):
    """The mesh objects deformed by ``arm_ob`` through an Armature modifier."""
    return [ob for ob in bpy.data.objects if ob.type == 'MESH'
            and any(m.type == 'ARMATURE' and m.object == arm_ob for m in ob.modifiers)]


def _limits(arm_ob, names):
    """Euler-XYZ limits (b, 3, 2) from Limit Rotation constraints in local space, or None."""
    limits = np.full((len(names), 3, 2), np.nan)
    found = False
    for k, name in enumerate(names):
        for con in arm_ob.pose.bones[name].constraints:
            if con.type != 'LIMIT_ROTATION' or con.mute or con.owner_space != 'LOCAL':
                continue
            if getattr(con, "euler_order", "AUTO") not in _XYZ_ORDERS:
                continue
            for axis, letter in enumerate("xyz"):
                if getattr(con, f"use_limit_{letter}"):
                    limits[k, axis] = (getattr(con, f"min_{letter}"), getattr(con, f"max_{letter}"))
                    found = True
    return limits if found else None


def skinned_model(mesh_ob, arm_ob):
    """Read a mesh bound to an armature as a :class:`core.skinning.SkinnedModel`.

    Vertices are the base mesh (no modifiers) moved into armature space;
    weights come from the vertex groups named after bones (missing groups
    weigh 0). The skeleton's bones keep the armature's bone order.
    """
    try:
        skel = armature_io.read_skeleton(arm_ob)
    except armature_io.ArmatureError as exc:
        raise DriveError(str(exc)) from None
    names = list(skel.names)
    skeleton = dataclasses.replace(skel, limits=_limits(arm_ob, names))
    ensure_object_mode_data(mesh_ob)
    V = read_vertices(mesh_ob)
    M = np.linalg.inv(np.array(arm_ob.matrix_world)) @ np.array(mesh_ob.matrix_world)
    V = V @ M[:3, :3].T + M[:3, 3]
    loops, starts, totals = read_polygons(mesh_ob.data)
    F, _ = triangulate_polygons(loops, starts, totals)
    present = [n for n in names if n in mesh_ob.vertex_groups]
    if not present:
        raise DriveError(f"'{mesh_ob.name}' has no vertex groups named after the bones of "
                         f"'{arm_ob.name}'; bind it to the armature first")
    W = np.zeros((len(V), len(names)))
    read = vertex_groups.read_group_weights(mesh_ob, present)
    for row, name in zip(np.atleast_2d(read), present):
        W[:, names.index(name)] = row
    if W.shape[1] and np.any(W.sum(axis=1) <= 0):
        raise DriveError(f"'{mesh_ob.name}': {int(np.sum(W.sum(axis=1) <= 0))} vertices have no "
                         f"weight for any bone of '{arm_ob.name}'")
    return core_skinning.SkinnedModel(V, F, W, skeleton)


def keyframe_poses(arm_ob, names, poses, frame_start):
    """Pose ``arm_ob`` with each pose in turn and key it at frames ``frame_start``, +1, ...

    Keys rotation_quaternion of every bone and location of the root bones.
    """
    roots = {n for n, b in zip(names, arm_ob.data.bones) if b.parent is None}
    for i, pose in enumerate(poses):
        frame = frame_start + i
        armature_io.apply_pose(arm_ob, pose.rotations, pose.translation, names=names)
        for name in names:
            pb = arm_ob.pose.bones[name]
            pb.keyframe_insert("rotation_quaternion", frame=frame, group=name)
            if name in roots:
                pb.keyframe_insert("location", frame=frame, group=name)


def root_offset(arm_ob):
    """Armature-space offset of the root bones' heads from rest (their pose location)."""
    for pb in arm_ob.pose.bones:
        if pb.parent is None:
            rest = np.array(pb.bone.matrix_local, dtype=np.float64)[:3, :3]
            return rest @ np.array(pb.location, dtype=np.float64)
    return np.zeros(3)
