# SPDX-License-Identifier: GPL-3.0-or-later
"""Drive by Depth: fit an armature's bound mesh to a depth-image sequence and keyframe it.

The active object is the armature (or a mesh bound to one). The depth
frames are the ``.png`` (16-bit, millimetres) and ``.exr`` (float, metres)
files of a folder in natural order; the camera is a scene camera (its lens
gives the intrinsics unless they are typed in, its placement the view).
Every frame is fitted starting from the previous one and keyed from
``frame_start`` on, so the mesh replays the motion and renders.

In the UI the run is modal: a timer fits one frame per tick on the main
thread (EXR frames are read through ``bpy``, which a worker thread must
not touch), the status bar and progress bar follow, and Esc stops it
between frames writing nothing. Headless (no events) and from scripts,
:meth:`DMORPH_OT_drive_depth.execute` runs to the end, and
:func:`run_drive` takes ``progress`` and ``cancel`` callbacks.
"""

import os

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from ..core.errors import InputError
from ..bridge import depth_io
from ..core import depth as core_depth
from ..core import skinning as core_skinning
from .modal import ModalProgress

__all__ = ["DriveInputError", "armature_and_mesh", "start_drive", "show_keyed_frames",
           "run_drive", "DMORPH_OT_drive_depth"]


class DriveInputError(InputError):
    """The scene lacks what the depth driving needs; names the object or folder."""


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


def _drive_inputs(arm_ob, scene, directory, camera=None, intrinsics=None, frame_start=None):
    """(frame paths, core.depth.View, first scene frame) for a folder of depth frames."""
    try:
        paths = core_depth.depth_frame_paths(directory)
    except core_depth.DepthError as exc:
        raise DriveInputError(str(exc)) from None
    if isinstance(intrinsics, str):
        intrinsics = core_depth.Intrinsics.parse(intrinsics)
    first = depth_io.read_depth_image(paths[0])
    size = (first.shape[1], first.shape[0])
    view = depth_io.camera_view(arm_ob, scene, camera, intrinsics, size)
    start = scene.frame_start if frame_start is None else int(frame_start)
    return paths, view, start


def start_drive(arm_ob, mesh_ob, scene, directory, *, camera=None, intrinsics=None,
                frame_start=None, **options):
    """A :class:`bridge.depth_io.DriveRun` over ``directory``, nothing fitted or written yet.

    Arguments as for :func:`run_drive` (without the callbacks).
    """
    paths, view, start = _drive_inputs(arm_ob, scene, directory, camera, intrinsics, frame_start)
    return depth_io.DriveRun(arm_ob, mesh_ob, paths, view, frame_start=start, **options)


def show_keyed_frames(run, scene):
    """Extend the scene's frame range over the frames ``run`` keyed and go to the first."""
    scene.frame_start = min(scene.frame_start, run.frame_start)
    scene.frame_end = max(scene.frame_end, run.frame_start + len(run.poses) - 1)
    scene.frame_set(run.frame_start)


def run_drive(arm_ob, mesh_ob, scene, directory, *, camera=None, intrinsics=None, near=0.0,
              far=np.inf, threshold=None, remove_floor=False, frame_start=None, align=True,
              progress=None, cancel=None, **options):
    """Fit and key every frame of ``directory``; returns (poses, reports, paths).

    ``intrinsics`` is a :class:`core.depth.Intrinsics` or ``"fx,fy,cx,cy"``;
    ``camera`` a camera object (default the scene's). The scene's frame
    range is extended to cover the keyed frames.
    """
    run = start_drive(arm_ob, mesh_ob, scene, directory, camera=camera, intrinsics=intrinsics,
                      near=near, far=far, threshold=threshold, remove_floor=remove_floor,
                      frame_start=frame_start, align=align, **options)
    poses, reports = run.run(progress, cancel)
    show_keyed_frames(run, scene)
    return poses, reports, run.paths


_ERRORS = (DriveInputError, depth_io.DriveError, core_depth.DepthError, core_skinning.SkinningError)


class DMORPH_OT_drive_depth(ModalProgress, bpy.types.Operator):
    """Fit the armature's bound mesh to every frame of a depth-image folder and keyframe the
    pose. Esc cancels between frames"""

    bl_idname = "dmorph.drive_depth"
    bl_label = "Drive by Depth"
    bl_options = {'REGISTER', 'UNDO'}

    directory: StringProperty(
        name="Depth Frames", subtype='DIR_PATH',
        description="Folder of depth frames: 16-bit PNG in millimetres or float EXR in metres")
    camera: StringProperty(
        name="Camera", description="Camera the frames were taken with (default: the scene camera)")
    intrinsics: StringProperty(
        name="Intrinsics",
        description="fx,fy,cx,cy in pixels; empty takes them from the camera lens")
    mesh: StringProperty(name="Mesh", description="Bound mesh to fit (default: the largest)")
    near: FloatProperty(name="Near", default=0.1, min=0.0, unit='LENGTH',
                        description="Depths nearer than this are dropped (metres)")
    far: FloatProperty(name="Far", default=10.0, min=0.0, unit='LENGTH',
                       description="Depths farther than this are dropped (metres)")
    threshold: FloatProperty(name="Foreground", default=0.0, min=0.0, unit='LENGTH',
                             description="Keep only depths nearer than this (the subject before "
                                         "the wall); 0 keeps everything within near/far")
    remove_floor: BoolProperty(name="Remove Floor", default=False,
                               description="Drop the floor's points (the lowest plane facing the "
                                           "armature's up) so the feet do not snag on it")
    frame_start: IntProperty(name="Start Frame", default=-1,
                             description="Frame of the first depth image (-1: the scene's start)")
    align: BoolProperty(name="Align First Frame", default=True,
                        description="Move the root so the model's visible centre meets the "
                                    "first frame's points before fitting")
    iterations: IntProperty(name="Iterations", default=30, min=1, max=200,
                            description="Most fitting iterations per frame")

    _SETTINGS = ("directory", "camera", "intrinsics", "mesh", "near", "far", "threshold",
                 "remove_floor", "frame_start", "align", "iterations")
    _run = None
    _after_browser = False

    @classmethod
    def poll(cls, context):
        ob = context.object
        return ob is not None and ob.type in {'ARMATURE', 'MESH'}

    def _start(self, context):
        """A DriveRun from the settings; raises one of ``_ERRORS``."""
        arm_ob, mesh_ob = armature_and_mesh(context.object, self.mesh)
        camera = None
        if self.camera:
            camera = bpy.data.objects.get(self.camera)
            if camera is None:
                raise DriveInputError(f"no camera object named '{self.camera}'")
        directory = bpy.path.abspath(self.directory)
        if not self.directory or not os.path.isdir(directory):
            raise DriveInputError(f"'{self.directory}' is not a folder of depth frames")
        return start_drive(arm_ob, mesh_ob, context.scene, directory, camera=camera,
                           intrinsics=self.intrinsics or None, near=self.near, far=self.far,
                           threshold=self.threshold or None, remove_floor=self.remove_floor,
                           frame_start=None if self.frame_start < 0 else self.frame_start,
                           align=self.align, iterations=self.iterations)

    def _finish(self, context, run):
        """Report a run whose frames are keyed; ``{'FINISHED'}``."""
        show_keyed_frames(run, context.scene)
        worst = max(r.mean_distance for r in run.reports)
        self.report({'INFO'}, f"keyed {len(run.poses)} frames of '{run.armature_name}' from "
                              f"'{run.mesh_name}'; mean point-to-vertex distance at most "
                              f"{100 * worst:.1f} cm")
        return {'FINISHED'}

    def _fail(self, exc):
        self.report({'ERROR'}, str(exc))
        return {'CANCELLED'}

    def invoke(self, context, event):
        if not self.directory:
            # From a button: choose the folder first; the browser then calls execute().
            self._after_browser = True
            context.window_manager.fileselect_add(self)
            return {'RUNNING_MODAL'}
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            self._run = self._start(context)
        except _ERRORS as exc:
            return self._fail(exc)
        # One frame per tick: the handler returns between frames, so the
        # window redraws and an Esc is seen before the next one.
        result = self._begin_modal(context, max(self._run.total, 1), 0.05)
        self._status(context)
        return result

    def _status(self, context):
        run = self._run
        context.workspace.status_text_set(
            f"Driving '{run.armature_name}' by depth: frame {len(run.poses)}/{run.total} "
            f"(Esc cancels before the next frame, nothing written)")
        context.window_manager.progress_update(len(run.poses))

    def modal(self, context, event):
        run = self._run
        if event.type == 'ESC' and event.value == 'PRESS':
            self._cleanup(context)
            self.report({'WARNING'}, f"cancelled after {len(run.poses)} of {run.total} frames: "
                                     f"nothing keyed on '{run.armature_name}'")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        try:
            if not run.finished:
                run.step()
                self._status(context)
                return {'RUNNING_MODAL'}
            self._cleanup(context)
            run.write()
            return self._finish(context, run)
        except _ERRORS as exc:
            self._cleanup(context)
            return self._fail(exc)

    def cancel(self, context):
        # Blender ends the operator (file load, window closed): drop the run, write nothing.
        self._cleanup(context)

    def execute(self, context):
        if self._after_browser and context.window is not None and not bpy.app.background:
            # Back from the file browser: start the modal run (progress, Esc) by invoking.
            self._after_browser = False
            settings = {name: getattr(self, name) for name in self._SETTINGS}
            return bpy.ops.dmorph.drive_depth('INVOKE_DEFAULT', **settings)
        wm = context.window_manager
        try:
            run = self._start(context)
            wm.progress_begin(0, max(run.total, 1))
            try:
                run.run(progress=lambda done, total, report: wm.progress_update(done))
            finally:
                wm.progress_end()
            return self._finish(context, run)
        except _ERRORS as exc:
            return self._fail(exc)


classes = (DMORPH_OT_drive_depth,)
