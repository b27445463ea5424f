# SPDX-License-Identifier: GPL-3.0-or-later
"""Wrap onto Target, ``dmorph.correspond``: the template (active object)
wrapped onto the target by its marker pairs (:mod:`services.correspond_scene`).

In the UI the run is modal: a worker thread runs the wrap
(:class:`services.correspond.BackgroundRun`) while a timer moves the
progress bar and the status-bar text; Esc asks the core to stop at its next
step. A cancelled or failed run writes nothing. ``execute()`` runs the same
to the end synchronously (headless Blender has no event loop).
"""

import bpy
from bpy.props import StringProperty

from .base import BackgroundProgress, TemplateOperator, cancel_after_property

__all__ = ["DMORPH_OT_correspond"]


class DMORPH_OT_correspond(BackgroundProgress, TemplateOperator, bpy.types.Operator):
    """Wrap the template (active object) onto the target by its marker pairs: the result is a
    shape key on the template named after the target. Esc cancels"""

    bl_idname = "dmorph.correspond"
    bl_label = "Wrap onto Target"
    status_owner = "dmorph_correspond"

    target: StringProperty(
        name="Target", options={'SKIP_SAVE'},
        description="Target object (empty: the panel's target, else the other selected mesh)")
    cancel_after: cancel_after_property()

    def _prepare(self, context):
        from ..services import correspond_scene, markers

        template, target = markers.pair_objects(context, self.target)
        options = correspond_scene.options_from_settings(template.dmorph_correspond)
        return correspond_scene.prepare(template, target, options)

    def _finish(self, context, job, result):
        from ..services import correspond_scene

        report = correspond_scene.write(job, result)
        template = correspond_scene.template_object(job)
        return self.done(context, f"'{template.name}' -> key '{job.key_name}': "
                                  f"{correspond_scene.summary(report)}", job.warnings,
                         ob=template)

    def _cancelled(self, job):
        self.report({'WARNING'}, f"cancelled: nothing written on '{job.template.name}'")
        return {'CANCELLED'}

    def _service(self):
        from ..services import correspond

        return correspond

    def _worker_class(self):
        return self._service().BackgroundRun

    def _doing(self, job):
        return f"Wrapping '{job.template.name}' onto '{job.target.name}'"


classes = (DMORPH_OT_correspond,)
