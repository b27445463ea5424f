# SPDX-License-Identifier: GPL-3.0-or-later
"""Drive by Depth: fit an armature's bound mesh to a depth-image sequence and
keyframe the armature (the operator and the ``drive`` verb).

The depth frames are the ``.png`` (16-bit, millimetres) and ``.exr``
(float, metres) files of a folder in natural order; the camera is a scene
camera (its lens gives the intrinsics unless they are typed in, its
placement the view). Every frame is fitted starting from the previous one
(articulated ICP on point-to-plane distances with linear-blend skinning,
:mod:`core.skinning`; joint limits from Limit Rotation constraints) and keyed
from the first frame on, so the mesh replays the motion and renders. The
first frame, which starts from the rig's own pose, is fitted to convergence.
A sequence that disagrees with the rig beyond reason (points at another
scale than the model, the first frame far from where the rig stands:
:mod:`core.plausibility`) is fitted and keyed still, but reported in
:attr:`DriveRun.warnings`, which the verb's report and the operator show.

:class:`DriveRun` holds a run a frame at a time: the modal operator steps it
on timer ticks (frames may be read through ``bpy``, which a worker thread
must not touch) and writes nothing when cancelled; :func:`run_drive` runs it
to the end for a script or the verb.
"""

import os
from dataclasses import dataclass

import bpy
import numpy as np

from ..bridge import armature as armature_io
from ..bridge import depth_io
from ..core import depth as core_depth
from ..core import plausibility
from ..core import skinning as core_skinning
from ..core.checks import Number, check_numbers
from ..core.errors import InputError
from ..core.skeleton import Pose

__all__ = ["DriveInputError", "DriveOptions", "DriveRun", "armature_and_mesh", "pick_armature",
           "camera_object", "start_drive", "start_for", "show_keyed_frames", "run_drive"]


class DriveInputError(InputError):
    """The scene lacks what the depth driving needs; names the object or folder."""


_NUMBERS = {
    "near": Number(low=0, low_open=True),
    "far": Number(low=0, low_open=True),
    "threshold": Number(low=0, low_open=True, optional=True),
    "frame_start": Number(integer=True, optional=True),
    "iterations": Number(low=1, integer=True),
}


@dataclass(frozen=True)
class DriveOptions:
    """How depth frames are cut and fitted.

    Attributes
    ----------
    near, far : float
        Depths nearer or farther are dropped (metres).
    threshold : float or None
        Keep only depths nearer than this (the subject before the wall).
    remove_floor : bool
        Drop the floor's points (the lowest plane facing the armature's up,
        :func:`core.depth.floor_plane`) so the feet do not snag on it.
    frame_start : int or None
        Scene frame of the first depth image (default: the scene's start).
    align : bool
        Move the root so the model's visible centre meets the first frame's
        points before fitting (the rig need not stand exactly there).
    iterations : int
        Most fitting iterations per frame.
    """

    near: float = 0.1
    far: float = 10.0
    threshold: float = None
    remove_floor: bool = False
    frame_start: int = None
    align: bool = True
    iterations: int = 30

    def check(self, name=str):
        """The options, their numbers plain ``int``/``float``, or
        :class:`InputError` naming the bad one as ``name(field)`` gives it."""
        options = check_numbers(self, _NUMBERS, name)
        if not options.far > options.near:
            raise InputError(f"{name('far')} {options.far:g} must be beyond {name('near')} "
                             f"{options.near:g}")
        return options


class DriveRun:
    """One depth-driving run, fitted a frame at a time.

    Made from the scene on the main thread (the rig read into a skinned
    model, the start pose, the first frame's alignment); :meth:`step` reads
    and fits the next frame (PNG frames, and EXRs that :mod:`core.exr` does
    not decode, are read through ``bpy``, so steps run on the main thread too); :meth:`write` keyframes the frames fitted.
    Nothing in the scene changes before :meth:`write`, so a run dropped half
    way (a cancelled modal operator) leaves the rig as it was. Blender data is
    held by name, not by reference: an object deleted meanwhile is reported,
    not crashed on.

    Parameters
    ----------
    arm_ob, mesh_ob : bpy.types.Object
        The armature and the mesh bound to it that is fitted.
    paths : sequence of str
        Depth frames in order.
    view : core.depth.View
    options : DriveOptions

    Attributes
    ----------
    poses : list of core.skeleton.Pose
    reports : list of core.skinning.FitReport
        The frames fitted so far.
    scales : list of float or None
        Per frame fitted, the size of the depth points near the fitted model
        against the model's (:func:`core.plausibility.extent_ratio`).
    root_jump : float or None
        How far the first frame moved the root from where the rig stood, in
        model heights.
    warnings : list of str
        What disagrees with the rig beyond reason (:attr:`warnings`).
    total : int
        Frames in the sequence.
    """

    def __init__(self, arm_ob, mesh_ob, paths, view, options, frame_start):
        model = depth_io.skinned_model(mesh_ob, arm_ob)
        self.armature_name, self.mesh_name = arm_ob.name, mesh_ob.name
        self.paths = list(paths)
        self.names = model.skeleton.names
        self.frame_start = int(frame_start)
        self.total = len(paths)
        self.poses, self.reports = [], []
        visibility = view.visibility(model.F)

        def points(path):
            return view.frame(depth_io.read_depth_image(path), options.near, options.far,
                              options.threshold, path=path, remove_floor=options.remove_floor)

        def frames():
            for path in paths:
                frame = points(path)
                if len(frame["points"]) < 10:
                    raise depth_io.DriveError(
                        f"{path}: only {len(frame['points'])} depth points within the near/far "
                        f"cut [{options.near}, {options.far}] m and threshold {options.threshold}")
                frame["visibility"] = visibility
                self._frame = frame
                yield frame

        start = Pose(armature_io.read_pose(arm_ob), depth_io.root_offset(arm_ob))
        self._model, self._visibility = model, visibility
        self._rig_translation = start.translation.copy()
        self._frame = None
        self.scales, self.root_jump = [], None
        if options.align and paths:
            first = points(paths[0])
            V = model.posed(start)
            seen = visibility(V)
            if np.any(seen) and len(first["points"]):
                start.translation = start.translation + first["points"].mean(0) - V[seen].mean(0)
        self._steps = core_skinning.iter_fit_sequence(model, frames(), start,
                                                      iterations=options.iterations)

    @property
    def finished(self):
        """Every frame fitted."""
        return len(self.poses) >= self.total

    def step(self):
        """Read and fit the next frame; returns its :class:`core.skinning.FitReport`."""
        pose, report = next(self._steps)
        self.poses.append(pose)
        self.reports.append(report)
        self._check(pose)
        return report

    def _check(self, pose):
        """Measure how the frame just fitted agrees with the rig (:mod:`core.plausibility`)."""
        model = self._model
        V = model.posed(pose)
        self.scales.append(plausibility.extent_ratio(self._frame["points"], V,
                                                     self._visibility(V)))
        if len(self.poses) == 1:
            self.root_jump = plausibility.root_jump(self._rig_translation, pose.translation,
                                                    model.height)

    @property
    def warnings(self):
        """The frames fitted so far that disagree with the rig beyond reason, in words."""
        out = []
        lo, hi = plausibility.SCALE_RANGE
        off = [(path, r) for path, r in zip(self.paths, self.scales)
               if r is not None and not lo <= r <= hi]
        if off:
            names = [os.path.basename(p) for p, _ in off]
            ratios = [r for _, r in off]
            out.append(
                f"{len(off)} of {len(self.scales)} frames ({names[0]}"
                f"{f' .. {names[-1]}' if len(names) > 1 else ''}): the depth points span "
                f"{min(ratios):.2f}-{max(ratios):.2f} times the size of '{self.mesh_name}' "
                f"(plausible {lo}-{hi}): the depths are off by a factor, so the fit is wrong. An "
                "EXR saved from a float image that was not Non-Color holds sRGB-encoded values, "
                "untagged on Blender 4.2; or the units are not metres (EXR) / millimetres (PNG); or "
                "the near/far cut leaves more than the subject in (set a foreground threshold, "
                "remove the floor)")
        if self.root_jump is not None and self.root_jump > plausibility.MAX_ROOT_JUMP:
            metres = self.root_jump * self._model.height
            out.append(
                f"{os.path.basename(self.paths[0])}: the first frame moved the root of "
                f"'{self.armature_name}' {metres:.2f} m ({self.root_jump:.2f} of its height) "
                "from where the rig stands: check the camera's placement and the depth values")
        return out

    def write(self):
        """Keyframe the armature with the frames fitted so far."""
        arm_ob = bpy.data.objects.get(self.armature_name)
        if arm_ob is None or arm_ob.type != 'ARMATURE':
            raise depth_io.DriveError(f"the armature '{self.armature_name}' is gone: nothing keyed")
        depth_io.keyframe_poses(arm_ob, self.names, self.poses, self.frame_start)

    def run(self, progress=None, cancel=None):
        """Fit every frame left and key them all.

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


def armature_and_mesh(ob, mesh_name=""):
    """(armature, bound mesh) for the active object ``ob`` (an armature or a bound mesh)."""
    if ob is None:
        raise DriveInputError("select the armature to drive (or a mesh bound to it)")
    if ob.type == 'MESH':
        mod = next((m for m in ob.modifiers if m.type == 'ARMATURE' and m.object), None)
        if mod is None:
            raise DriveInputError(f"'{ob.name}' has no Armature modifier with an armature")
        return mod.object, ob
    if ob.type != 'ARMATURE':
        raise DriveInputError(f"'{ob.name}' is a {ob.type.lower()}; select an armature or a mesh "
                              "bound to one")
    meshes = depth_io.find_bound_mesh(ob)
    if mesh_name:
        meshes = [m for m in meshes if m.name == mesh_name]
        if not meshes:
            raise DriveInputError(f"no mesh named '{mesh_name}' is bound to '{ob.name}'")
    if not meshes:
        raise DriveInputError(f"no mesh is bound to '{ob.name}' (an Armature modifier using it)")
    if len(meshes) > 1:
        # The fit needs one surface; the others follow the armature anyway.
        meshes.sort(key=lambda m: -len(m.data.vertices))
    return ob, meshes[0]


def _named(kind, name, what):
    """The object of type ``kind`` called ``name``, listing the others when there is none."""
    ob = bpy.data.objects.get(name)
    if ob is None or ob.type != kind:
        others = sorted(o.name for o in bpy.data.objects if o.type == kind)
        raise DriveInputError(f"no {what} named '{name}' ({what}s: "
                              f"{', '.join(others) or 'none'})")
    return ob


def pick_armature(scene, name=""):
    """The armature called ``name``, else the one armature of ``scene``."""
    if name:
        return _named('ARMATURE', name, "armature")
    armatures = [ob for ob in scene.objects if ob.type == 'ARMATURE']
    if len(armatures) != 1:
        raise DriveInputError(f"{len(armatures)} armatures in the scene; name one")
    return armatures[0]


def camera_object(name):
    """The camera called ``name`` (None for none given: the scene's camera)."""
    return _named('CAMERA', name, "camera") if name else None


def start_drive(arm_ob, mesh_ob, scene, directory, options=DriveOptions(), camera=None,
                intrinsics=None):
    """A :class:`DriveRun` over the depth frames of ``directory``, nothing fitted or written yet.

    Parameters
    ----------
    arm_ob, mesh_ob : bpy.types.Object
    scene : bpy.types.Scene
        Its camera (when ``camera`` is None), render size and start frame.
    directory : str
    options : DriveOptions
    camera : bpy.types.Object, optional
    intrinsics : core.depth.Intrinsics or str, optional
        ``"fx,fy,cx,cy"`` in pixels; default from the camera's lens.
    """
    options = options.check()
    paths = core_depth.depth_frame_paths(directory)
    if isinstance(intrinsics, str):
        intrinsics = core_depth.Intrinsics.parse(intrinsics)
    first = depth_io.read_depth_image(paths[0])
    view = depth_io.camera_view(arm_ob, scene, camera, intrinsics, (first.shape[1], first.shape[0]))
    start = scene.frame_start if options.frame_start is None else int(options.frame_start)
    return DriveRun(arm_ob, mesh_ob, paths, view, options, start)


def start_for(ob, scene, directory, options=DriveOptions(), camera_name="", intrinsics="",
              mesh_name=""):
    """:func:`start_drive` for the active object (an armature or a mesh bound
    to one) and the objects and folder as a panel or a command line names them."""
    arm_ob, mesh_ob = armature_and_mesh(ob, mesh_name)
    camera = camera_object(camera_name)
    path = bpy.path.abspath(directory)
    if not directory or not os.path.isdir(path):
        raise DriveInputError(f"'{directory}' is not a folder of depth frames")
    return start_drive(arm_ob, mesh_ob, scene, path, options, camera, intrinsics or None)


def show_keyed_frames(run, scene):
    """Extend the scene's frame range over the frames ``run`` keyed and go to the first."""
    scene.frame_start = min(scene.frame_start, run.frame_start)
    scene.frame_end = max(scene.frame_end, run.frame_start + len(run.poses) - 1)
    scene.frame_set(run.frame_start)


def run_drive(arm_ob, mesh_ob, scene, directory, options=DriveOptions(), camera=None,
              intrinsics=None, progress=None, cancel=None):
    """Fit and key every frame of ``directory``; the scene's frame range is
    extended to cover the keyed frames.

    Arguments as for :func:`start_drive`; ``progress`` and ``cancel`` as for
    :meth:`DriveRun.run`.

    Returns
    -------
    DriveRun
        Finished: its ``poses``, ``reports`` and ``paths``.
    """
    run = start_drive(arm_ob, mesh_ob, scene, directory, options, camera, intrinsics)
    run.run(progress, cancel)
    show_keyed_frames(run, scene)
    return run
