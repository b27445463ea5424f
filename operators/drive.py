# SPDX-License-Identifier: GPL-3.0-or-later
"""Drive by Depth, ``dmorph.drive_depth`` (:mod:`services.drive`).

The active object is the armature (or a mesh bound to one). In the UI the
run is modal: a timer fits one frame per tick on the main thread, the
status bar and progress bar follow, and Esc stops it between frames writing
nothing. Headless (no events) and from scripts, ``execute()`` runs to the end.
"""

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from .base import DmorphOperator, ModalProgress

__all__ = ["DMORPH_OT_drive_depth"]


class DMORPH_OT_drive_depth(ModalProgress, DmorphOperator, bpy.types.Operator):
    """Fit the armature's bound mesh to every frame of a depth-image folder and keyframe the
    pose. Esc cancels between frames"""

    bl_idname = "dmorph.drive_depth"
    bl_label = "Drive by Depth"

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
        from ..services import drive

        options = drive.DriveOptions(
            near=self.near, far=self.far, threshold=self.threshold or None,
            remove_floor=self.remove_floor,
            frame_start=None if self.frame_start < 0 else self.frame_start,
            align=self.align, iterations=self.iterations)
        return drive.start_for(context.object, context.scene, self.directory, options,
                               self.camera, self.intrinsics, self.mesh)

    def _finish(self, context, run):
        """Report a run whose frames are keyed; ``{'FINISHED'}``."""
        from ..services import drive

        drive.show_keyed_frames(run, context.scene)
        worst = max(r.mean_distance for r in run.reports)
        warnings = run.warnings
        text = (f"keyed {len(run.poses)} frames of '{run.armature_name}' from '{run.mesh_name}'; "
                f"mean point-to-vertex distance at most {100 * worst:.1f} cm")
        if warnings:
            text = f"Warning: {warnings[0]} ({text})"
        return self.done(context, text, warnings)

    def invoke(self, context, event):
        if not self.directory:
            # From a button: choose the folder first; the browser then calls execute().
            self._after_browser = True
            context.window_manager.fileselect_add(self)
            return {'RUNNING_MODAL'}
        return super().invoke(context, event)

    def start(self, context):
        self._run = self._start(context)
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

    def step(self, context, event):
        run = self._run
        if event.type == 'ESC' and event.value == 'PRESS':
            self.report({'WARNING'}, f"cancelled after {len(run.poses)} of {run.total} frames: "
                                     f"nothing keyed on '{run.armature_name}'")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        if not run.finished:
            run.step()
            self._status(context)
            return {'RUNNING_MODAL'}
        self._cleanup(context)
        run.write()
        return self._finish(context, run)

    def cancel(self, context):
        # Blender ends the operator (file load, window closed): drop the run, write nothing.
        self._cleanup(context)

    def run(self, context):
        if self._after_browser and context.window is not None and not bpy.app.background:
            # Back from the file browser: start the modal run (progress, Esc) by invoking.
            self._after_browser = False
            settings = {name: getattr(self, name) for name in self._SETTINGS}
            return bpy.ops.dmorph.drive_depth('INVOKE_DEFAULT', **settings)
        wm = context.window_manager
        run = self._start(context)
        wm.progress_begin(0, max(run.total, 1))
        try:
            run.run(progress=lambda done, total, report: wm.progress_update(done))
        finally:
            wm.progress_end()
        return self._finish(context, run)


classes = (DMORPH_OT_drive_depth,)
