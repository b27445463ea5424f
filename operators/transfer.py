# SPDX-License-Identifier: GPL-3.0-or-later
"""Transfer Shape Keys, ``dmorph.transfer_shape_keys``: the source's shape
keys carried onto the target (the active object), a mesh of another
topology, by deformation transfer (:mod:`services.transfer_scene`).

In the UI the run is modal: a worker thread wraps the source onto the
target and solves every key (:class:`services.transfer_scene.BackgroundTransfer`)
while a timer moves the progress bar; Esc stops it at its next step. The
keys are written only when every one of them is computed, so a cancelled or
failed run writes nothing. ``execute()`` runs the same to the end.
"""

import bpy
from bpy.props import StringProperty

from .base import BackgroundProgress, TemplateOperator, cancel_after_property

__all__ = ["DMORPH_OT_transfer_shape_keys", "DMORPH_OT_transfer_animation"]


class TransferOperator(BackgroundProgress, TemplateOperator):
    """What the two transfer operators share: the source, the status, the way
    a cancelled run ends (the keys or the cache are then not written)."""

    status_owner = "dmorph_transfer"

    source: StringProperty(
        name="Source", options={'SKIP_SAVE'},
        description="Source object (empty: the panel's source, else the other selected mesh)")
    cancel_after: cancel_after_property()

    def _cancelled(self, job):
        self.report({'WARNING'}, f"cancelled: nothing written on '{job.target_name}'")
        return {'CANCELLED'}


class DMORPH_OT_transfer_shape_keys(TransferOperator, bpy.types.Operator):
    """Carry the source's shape keys (and their drivers) onto the active mesh, of another
    topology, by deformation transfer. Esc cancels"""

    bl_idname = "dmorph.transfer_shape_keys"
    bl_label = "Transfer Shape Keys"

    def _prepare(self, context):
        from ..services import transfer_scene

        target = context.object
        source = transfer_scene.pick_source(context, target, self.source)
        settings = target.dmorph_transfer
        options = transfer_scene.options_from_settings(settings)
        return transfer_scene.prepare(source, target, options,
                                      bpy.path.abspath(settings.markers_file))

    def _service(self):
        from ..services import transfer_scene

        return transfer_scene

    def _worker_class(self):
        return self._service().BackgroundTransfer

    def _doing(self, job):
        return f"Transferring the keys of '{job.source_name}' onto '{job.target_name}'"

    def _finish(self, context, job, result):
        from ..services import transfer_scene

        written = transfer_scene.write(job, result)
        return self.done(context, transfer_scene.summary(written, job.source_name,
                                                         written["target"]),
                         written["warnings"], ob=bpy.data.objects[written["target"]])


class DMORPH_OT_transfer_animation(TransferOperator, bpy.types.Operator):
    """Carry the source's animation over the scene's frame range (armature, shape keys,
    anything that moves its vertices) onto the active mesh, frame by frame, as a PC2 point
    cache played by a Mesh Cache modifier. Esc cancels"""

    bl_idname = "dmorph.transfer_animation"
    bl_label = "Transfer Animation"

    def _prepare(self, context):
        from ..services import transfer_animation, transfer_scene

        target = context.object
        source = transfer_scene.pick_source(context, target, self.source)
        settings = target.dmorph_transfer
        scene = context.scene
        return transfer_animation.prepare(
            source, target, scene.frame_start, scene.frame_end, settings.cache_path,
            transfer_scene.options_from_settings(settings),
            bpy.path.abspath(settings.markers_file))

    def _service(self):
        from ..services import transfer_animation

        return transfer_animation

    def _worker_class(self):
        return self._service().BackgroundAnimation

    def _doing(self, job):
        return f"Transferring the animation of '{job.source_name}' onto '{job.target_name}'"

    def _finish(self, context, job, result):
        written = self._service().write(job, result)
        return self.done(context, f"'{job.source_name}' -> '{written['target']}': "
                                  f"{written['frames']} frames to {written['path']} in "
                                  f"{written['seconds']:.1f} s", written["warnings"],
                         ob=bpy.data.objects[written["target"]])


classes = (DMORPH_OT_transfer_shape_keys, DMORPH_OT_transfer_animation)
