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
from bpy.props import IntProperty, StringProperty

from .base import DmorphOperator, ModalProgress

__all__ = ["DMORPH_OT_correspond"]


class DMORPH_OT_correspond(ModalProgress, DmorphOperator, bpy.types.Operator):
    """Wrap the template (active object) onto the target by its marker pairs: the result is a
    shape key on the template named after the target. Esc cancels"""

    bl_idname = "dmorph.correspond"
    bl_label = "Wrap onto Target"
    status_owner = "dmorph_correspond"

    target: StringProperty(
        name="Target", options={'SKIP_SAVE'},
        description="Target object (empty: the panel's target, else the other selected mesh)")
    cancel_after: IntProperty(
        name="Cancel After", default=0, min=0, options={'HIDDEN', 'SKIP_SAVE'},
        description="For tests: cancel once the run has reported progress this many times "
                    "(0: never)")

    _worker = None

    @classmethod
    def poll(cls, context):
        ob = context.object
        return ob is not None and ob.type == 'MESH'

    def _prepare(self, context):
        from ..services import correspond_scene, markers

        template, target = markers.pair_objects(context, self.target)
        options = correspond_scene.options_from_settings(template.dmorph_correspond)
        return correspond_scene.prepare(template, target, options)

    def _finish(self, context, job, result):
        from ..services import correspond_scene

        report = correspond_scene.write(job, result)
        return self.done(context, f"'{job.template.name}' -> key '{job.key_name}': "
                                  f"{correspond_scene.summary(report)}", job.warnings,
                         ob=bpy.data.objects[job.template.name])

    def _cancelled(self, job):
        self.report({'WARNING'}, f"cancelled: nothing written on '{job.template.name}'")
        return {'CANCELLED'}

    def run(self, context):
        from ..services import correspond

        job = self._prepare(context)
        wm = context.window_manager
        calls = [0]

        def progress(fraction, message):
            calls[0] += 1
            wm.progress_update(int(100 * fraction))

        def cancel():
            return self.cancel_after > 0 and calls[0] >= self.cancel_after

        wm.progress_begin(0, 100)
        try:
            result = correspond.run(job, progress, cancel)
        except correspond.CorrespondenceCancelled:
            return self._cancelled(job)
        finally:
            wm.progress_end()
        return self._finish(context, job, result)

    def start(self, context):
        from ..services import correspond

        job = self._prepare(context)
        self._worker = correspond.BackgroundRun(job)
        result = self._begin_modal(context, 100, 0.1)
        self._worker.thread.start()
        self._status(context)
        return result

    def _status(self, context):
        worker = self._worker
        job = worker.job
        state = "cancelling" if worker.cancel_requested else worker.message
        context.workspace.status_text_set(
            f"Wrapping '{job.template.name}' onto '{job.target.name}': "
            f"{100 * worker.fraction:.0f}%, {state} (Esc to cancel)")
        context.window_manager.progress_update(int(100 * worker.fraction))

    def step(self, context, event):
        from ..services import correspond

        worker = self._worker
        if event.type == 'ESC' and event.value == 'PRESS':
            worker.cancel_requested = True
            self._status(context)
            return {'RUNNING_MODAL'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        if worker.thread.is_alive():
            self._status(context)
            return {'RUNNING_MODAL'}
        worker.thread.join()
        self._cleanup(context)
        if isinstance(worker.error, correspond.CorrespondenceCancelled):
            return self._cancelled(worker.job)
        if worker.error is not None:
            return self.refuse(context, worker.error)
        return self._finish(context, worker.job, worker.result)

    def cancel(self, context):
        # Blender ends the operator (file load, window closed): stop the worker.
        if self._worker is not None:
            self._worker.cancel_requested = True
            self._worker.thread.join()
        self._cleanup(context)


classes = (DMORPH_OT_correspond,)
