# SPDX-License-Identifier: GPL-3.0-or-later
"""Drive by Depth: fit an armature's bound mesh to a depth-image sequence and keyframe it.

The active object is the armature (or a mesh bound to one). The depth
frames are the ``.png`` (16-bit, millimetres) and ``.exr`` (float, metres)
files of a folder in natural order; the camera is a scene camera (its lens
gives the intrinsics unless they are typed in, its placement the view).
Every frame is fitted starting from the previous one and keyed from
``frame_start`` on, so the mesh replays the motion and renders. Progress
shows in the window-manager progress bar; Esc between frames is not
available headless (no events), so :func:`run_drive` takes a ``cancel``
callback for scripts.
"""

import os

import bpy
import numpy as np
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty

from ..bridge import depth_io
from ..core import depth as core_depth
from ..core import skinning as core_skinning

__all__ = ["DriveInputError", "armature_and_mesh", "run_drive", "DMORPH_OT_drive_depth"]


class DriveInputError(ValueError):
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


def run_drive(arm_ob, mesh_ob, scene, directory, *, camera=None, intrinsics=None, near=0.0,
              far=np.inf, threshold=None, remove_floor=False, frame_start=None, align=True,
              progress=None, cancel=None, **options):
    """Fit and key every frame of ``directory``; returns (poses, reports, paths).

    ``intrinsics`` is a :class:`core.depth.Intrinsics` or ``"fx,fy,cx,cy"``;
    ``camera`` a camera object (default the scene's). The scene's frame
    range is extended to cover the keyed frames.
    """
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
    poses, reports = depth_io.drive(arm_ob, mesh_ob, paths, view, near=near, far=far,
                                    threshold=threshold, remove_floor=remove_floor,
                                    frame_start=start, align=align,
                                    progress=progress, cancel=cancel, **options)
    scene.frame_start = min(scene.frame_start, start)
    scene.frame_end = max(scene.frame_end, start + len(poses) - 1)
    scene.frame_set(start)
    return poses, reports, paths


class DMORPH_OT_drive_depth(bpy.types.Operator):
    """Fit the armature's bound mesh to every frame of a depth-image folder and keyframe the pose"""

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

    @classmethod
    def poll(cls, context):
        ob = context.object
        return ob is not None and ob.type in {'ARMATURE', 'MESH'}

    def invoke(self, context, event):
        # From a button: choose the folder of depth frames first.
        if not self.directory:
            context.window_manager.fileselect_add(self)
            return {'RUNNING_MODAL'}
        return self.execute(context)

    def execute(self, context):
        scene = context.scene
        try:
            arm_ob, mesh_ob = armature_and_mesh(context.object, self.mesh)
            camera = None
            if self.camera:
                camera = bpy.data.objects.get(self.camera)
                if camera is None:
                    raise DriveInputError(f"no camera object named '{self.camera}'")
            directory = bpy.path.abspath(self.directory)
            if not self.directory or not os.path.isdir(directory):
                raise DriveInputError(f"'{self.directory}' is not a folder of depth frames")
            wm = context.window_manager
            wm.progress_begin(0, 100)

            def progress(done, total, report):
                wm.progress_update(int(100 * done / max(total, 1)))

            try:
                poses, reports, _ = run_drive(
                    arm_ob, mesh_ob, scene, directory, camera=camera,
                    intrinsics=self.intrinsics or None, near=self.near, far=self.far,
                    threshold=self.threshold or None, remove_floor=self.remove_floor,
                    frame_start=None if self.frame_start < 0 else self.frame_start,
                    align=self.align, progress=progress, iterations=self.iterations)
            finally:
                wm.progress_end()
        except (DriveInputError, depth_io.DriveError, core_depth.DepthError,
                core_skinning.SkinningError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        worst = max(r.mean_distance for r in reports)
        self.report({'INFO'}, f"keyed {len(poses)} frames of '{arm_ob.name}' from "
                              f"'{mesh_ob.name}'; mean point-to-vertex distance at most "
                              f"{100 * worst:.1f} cm")
        return {'FINISHED'}


classes = (DMORPH_OT_drive_depth,)
