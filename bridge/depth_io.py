# SPDX-License-Identifier: GPL-3.0-or-later
"""Depth driving in Blender: depth images, cameras, skinned models and keyframes.

- :func:`read_depth_image` reads a frame, 16-bit PNG in millimetres or
  float EXR in metres, through Blender's image loader (its first channel,
  rows top first).
- :func:`camera_view` turns a Blender camera (or given intrinsics and the
  camera's placement) into a :class:`core.depth.View` in armature space.
- :func:`skinned_model` reads a mesh bound to an armature (its base mesh,
  vertex groups named after the bones, the Armature modifier's convention
  of weights normalised per vertex, Limit Rotation constraints as joint
  limits) into a :class:`core.skinning.SkinnedModel`.
- :func:`drive` fits every frame and keyframes the armature
  (rotation_quaternion of every bone, location of the roots), so the mesh
  replays the motion; ``dmorph drive`` and the operator's execute() call it.
  :class:`DriveRun` is the same run a frame at a time, for the modal
  operator (progress and Esc between frames, nothing written if cancelled).
"""

import dataclasses
import os

import bpy
import numpy as np

from ..core import depth as core_depth
from ..core import skinning as core_skinning
from ..core.errors import InputError
from ..core.skeleton import Pose
from . import armature as armature_io
from . import images
from . import vertex_groups

__all__ = ["DriveError", "read_depth_image", "write_depth_exr", "camera_view", "skinned_model",
           "find_bound_mesh", "keyframe_poses", "DriveRun", "drive"]

# Blender's Euler orders the Limit Rotation constraint may be set to that mean XYZ here.
_XYZ_ORDERS = ("AUTO", "XYZ")


class DriveError(InputError):
    """Inputs the depth driving cannot use; the message names the object or file."""


def read_depth_image(path):
    """One depth frame -> (H, W) float64 metres, 0 where nothing was measured.

    ``.png``: 16-bit greyscale in millimetres; ``.exr``: float metres in the
    first channel, infinite or negative values counting as no reading. Both
    through Blender's image loader: on frames that libpng wrote with row
    filters (most sensors' tools) it is several times faster than the
    pure-Python decoder of :mod:`core.png`, which serves where there is no
    Blender.
    """
    ext = os.path.splitext(path)[1].lower()
    if not os.path.isfile(path):
        raise core_depth.DepthError(f"{path}: no such file")
    if ext not in (".png", ".exr"):
        raise core_depth.DepthError(f"{path}: depth frames must be .png (16-bit mm) or .exr (m)")
    try:
        pixels, is_float = images.read_image_file(path)
    except images.ImageError as exc:
        raise core_depth.DepthError(str(exc)) from None
    depth = pixels[..., 0].astype(np.float64)
    if ext == ".png":
        if not is_float:
            raise core_depth.DepthError(f"{path}: an 8-bit PNG cannot hold millimetre depths; "
                                        "need 16-bit greyscale")
        return np.rint(depth * 65535.0) * 0.001
    depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    return np.ascontiguousarray(depth)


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
    from ..core.mesh import triangulate_polygons
    from .mesh import ensure_object_mode_data, read_polygons, read_vertices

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


class DriveRun:
    """One depth-driving run, fitted a frame at a time.

    Made from the scene on the main thread (the rig read into a skinned
    model, the start pose, the first frame's alignment); :meth:`step` reads
    and fits the next frame (an EXR frame is read through ``bpy``, so steps
    run on the main thread too); :meth:`write` keyframes the frames fitted.
    Nothing in the scene changes before :meth:`write`, so a run dropped half
    way (a cancelled modal operator) leaves the rig as it was. Blender data is
    held by name, not by reference: an object deleted meanwhile is reported,
    not crashed on.

    Parameters
    ----------
    arm_ob, mesh_ob, paths, view, near, far, threshold, remove_floor, frame_start, align,
    **options
        As for :func:`drive`.

    Attributes
    ----------
    poses : list of core.skeleton.Pose
    reports : list of core.skinning.FitReport
        The frames fitted so far.
    total : int
        Frames in the sequence.
    """

    def __init__(self, arm_ob, mesh_ob, paths, view, *, near=0.0, far=np.inf, threshold=None,
                 remove_floor=False, frame_start=1, align=True, **options):
        model = skinned_model(mesh_ob, arm_ob)
        self.armature_name, self.mesh_name = arm_ob.name, mesh_ob.name
        self.paths = list(paths)
        self.names = model.skeleton.names
        self.frame_start = int(frame_start)
        self.total = len(paths)
        self.poses, self.reports = [], []
        visibility = view.visibility(model.F)

        def frames():
            for path in paths:
                frame = view.frame(read_depth_image(path), near, far, threshold, path=path,
                                   remove_floor=remove_floor)
                if len(frame["points"]) < 10:
                    raise DriveError(f"{path}: only {len(frame['points'])} depth points within "
                                     f"the near/far cut [{near}, {far}] m and threshold "
                                     f"{threshold}")
                frame["visibility"] = visibility
                yield frame

        start = Pose(armature_io.read_pose(arm_ob), np.zeros(3))
        start.translation = _root_offset(arm_ob)
        if align and paths:
            first = view.frame(read_depth_image(paths[0]), near, far, threshold, path=paths[0],
                               remove_floor=remove_floor)
            V = model.posed(start)
            seen = visibility(V)
            if np.any(seen) and len(first["points"]):
                start.translation = start.translation + first["points"].mean(0) - V[seen].mean(0)
        self._steps = core_skinning.iter_fit_sequence(model, frames(), start, **options)

    @property
    def finished(self):
        """Every frame fitted."""
        return len(self.poses) >= self.total

    def step(self):
        """Read and fit the next frame; returns its :class:`core.skinning.FitReport`."""
        pose, report = next(self._steps)
        self.poses.append(pose)
        self.reports.append(report)
        return report

    def write(self):
        """Keyframe the armature with the frames fitted so far."""
        arm_ob = bpy.data.objects.get(self.armature_name)
        if arm_ob is None or arm_ob.type != 'ARMATURE':
            raise DriveError(f"the armature '{self.armature_name}' is gone: nothing keyed")
        keyframe_poses(arm_ob, self.names, self.poses, self.frame_start)

    def run(self, progress=None, cancel=None):
        """Fit every frame left and key them all: :func:`drive`'s loop.

        ``progress(done, total, report)`` after each frame; ``cancel()``
        asked before each: True keys the frames done, then raises
        :class:`core.skinning.FitCancelled` (a script keeps what it paid for;
        the modal operator, which must write nothing when cancelled, calls
        :meth:`step` itself).

        Returns
        -------
        poses : list of core.skeleton.Pose
        reports : list of core.skinning.FitReport
        """
        while not self.finished:
            if cancel is not None and cancel():
                self.write()
                raise core_skinning.FitCancelled(self.poses)
            report = self.step()
            if progress is not None:
                progress(len(self.poses), self.total, report)
        self.write()
        return self.poses, self.reports


def drive(arm_ob, mesh_ob, paths, view, *, near=0.0, far=np.inf, threshold=None,
          remove_floor=False, frame_start=1, align=True, progress=None, cancel=None, **options):
    """Fit the bound mesh to every depth frame and keyframe the armature.

    Parameters
    ----------
    arm_ob, mesh_ob : bpy.types.Object
    paths : sequence of str
        Depth frames in order.
    view : core.depth.View
    near, far, threshold : float
        The near/far cut and the foreground threshold (metres).
    remove_floor : bool
        Drop the points of the floor (the plane facing the armature's +Z with next to
        nothing below it, :func:`core.depth.floor_plane`), which the feet would snag on.
    frame_start : int
        Scene frame of the first depth frame.
    align : bool
        Before the first frame, move the root so the visible model's centre
        meets the points' centre (the rig need not stand exactly there).
    progress, cancel : callable or None
        As for :meth:`DriveRun.run`: the frames done are keyed before a
        cancel's :class:`core.skinning.FitCancelled` propagates.
    **options
        Passed to :func:`core.skinning.fit_pose`.

    Returns
    -------
    poses : list of core.skeleton.Pose
    reports : list of core.skinning.FitReport
    """
    return DriveRun(arm_ob, mesh_ob, paths, view, near=near, far=far, threshold=threshold,
                    remove_floor=remove_floor, frame_start=frame_start, align=align,
                    **options).run(progress, cancel)


def _root_offset(arm_ob):
    """Armature-space offset of the root bones' heads from rest (their pose location)."""
    for pb in arm_ob.pose.bones:
        if pb.parent is None:
            rest = np.array(pb.bone.matrix_local, dtype=np.float64)[:3, :3]
            return rest @ np.array(pb.location, dtype=np.float64)
    return np.zeros(3)
