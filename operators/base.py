# SPDX-License-Identifier: GPL-3.0-or-later
"""What the operators share: the one place an :class:`core.errors.InputError`
becomes a report, the way they end (reported and kept as the panel's status
line, so it is still there after the report has faded), the poll on the
active template, and the timer, progress bar and status-bar text of the
modal ones.

An operator subclasses :class:`DmorphOperator` and writes ``run(context)``
(read its settings, call its service, return :meth:`~DmorphOperator.done`);
``execute`` is the base's.
"""

import contextlib

import bpy
from bpy.props import IntProperty

from ..bridge.context import active_template
from ..core.errors import InputError

__all__ = ["DmorphOperator", "TemplateOperator", "SliderOperator", "ModalProgress",
           "BackgroundProgress", "cancel_after_property"]


def _window_manager(context):
    """Where the progress bar goes: the context's window manager (a test
    wraps it to see the calls; Blender's own methods cannot be patched)."""
    return context.window_manager


def cancel_after_property():
    """The hidden ``cancel_after`` of a :class:`BackgroundProgress` operator:
    tests cancel a synchronous run once it has reported progress that often."""
    return IntProperty(
        name="Cancel After", default=0, min=0, options={'HIDDEN', 'SKIP_SAVE'},
        description="For tests: cancel once the run has reported progress this many times "
                    "(0: never)")


class DmorphOperator:
    """Mixin for a ``bpy.types.Operator`` of the extension.

    ``status_owner`` names the settings group on the active object whose
    ``status`` string a panel shows (``"dmorph"``, ``"dmorph_correspond"``,
    ...), or None when the outcome is only reported.
    """

    bl_options = {'REGISTER', 'UNDO'}
    status_owner = None

    def __init_subclass__(cls, **kwargs):
        # Blender's tooltip is the class docstring as written: its line breaks
        # and indentation would show. One clean line instead, for each operator
        # (not the mixins) that gives no bl_description of its own.
        super().__init_subclass__(**kwargs)
        doc = vars(cls).get("__doc__")
        if doc and issubclass(cls, bpy.types.Operator) and "bl_description" not in vars(cls):
            cls.bl_description = " ".join(doc.split())

    def execute(self, context):
        return self.guarded(context, self.run, context)

    def guarded(self, context, step, *args):
        """``step(*args)``, an :class:`InputError` refused: the one place
        the operators catch it (``execute`` here, ``invoke`` and ``modal``
        in :class:`ModalProgress`)."""
        try:
            return step(*args)
        except InputError as error:
            return self.refuse(context, error)

    def run(self, context):
        raise NotImplementedError

    def _set_status(self, ob, text):
        settings = getattr(ob, self.status_owner or "", None)
        if settings is not None:
            settings.status = text

    def done(self, context, text, warnings=(), ob=None):
        """Report ``warnings`` and ``text``, keep ``text`` as the status of
        ``ob`` (default the active object); ``{'FINISHED'}``."""
        for warning in warnings:
            self.report({'WARNING'}, warning)
        self._set_status(context.object if ob is None else ob, text)
        self.report({'INFO'}, text)
        return {'FINISHED'}

    @contextlib.contextmanager
    def reporting(self, context, doing):
        """Blender's progress bar and the status-bar text over a run that
        blocks (not modal): yields the ``progress(fraction, message)`` a
        service takes; both are taken down however the run ends.

        Blender does not redraw during a blocking run, so what moves is the
        progress shown on the mouse cursor; the status text says what is
        being done when the window is drawn.
        """
        wm = _window_manager(context)
        workspace = getattr(context, "workspace", None)

        def progress(fraction, message):
            wm.progress_update(round(100 * fraction))
            if workspace is not None:
                workspace.status_text_set(f"{doing}: {100 * fraction:.0f}%, {message}")

        wm.progress_begin(0, 100)
        try:
            yield progress
        finally:
            wm.progress_end()
            if workspace is not None:
                workspace.status_text_set(None)

    def refuse(self, context, error):
        """Report ``error`` (nothing was written) and keep it as the status; ``{'CANCELLED'}``."""
        self._set_status(context.object, f"Error: {error}")
        self.report({'ERROR'}, str(error))
        return {'CANCELLED'}

    @staticmethod
    def refuse_in_edit_mode(ob, doing):
        """Raise :class:`InputError` when ``ob`` is in Edit Mode."""
        if ob.mode == 'EDIT':
            raise InputError(f"'{ob.name}' is in Edit Mode: leave it to {doing}")


class TemplateOperator(DmorphOperator):
    """An operator on the active template (a mesh object); its status is the rig's."""

    status_owner = "dmorph"

    @classmethod
    def poll(cls, context):
        return active_template(context) is not None


class SliderOperator(TemplateOperator):
    """An operator on the sliders of the active template: only when it has some."""

    @classmethod
    def poll(cls, context):
        ob = active_template(context)
        return ob is not None and len(ob.dmorph.sliders) > 0


class ModalProgress:
    """Mixin for an operator that runs modally with progress: a window timer
    that wakes its ``modal()``, the window manager's progress bar and a
    status-bar line, started together and always taken down together.

    The operator writes ``start(context)`` (check, start the work, end with
    ``_begin_modal``) and ``step(context, event)`` (one tick); ``invoke``
    and ``modal`` are the mixin's. Headless Blender has no event loop, so
    there ``invoke`` runs ``execute`` to the end. ``_cleanup`` runs on every
    way out of ``modal`` and in ``cancel`` (safe to call twice).
    """

    _timer = None

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        return self.guarded(context, self.start, context)

    def modal(self, context, event):
        result = self.guarded(context, self.step, context, event)
        if not result & {'RUNNING_MODAL', 'PASS_THROUGH'}:
            self._cleanup(context)
        return result

    def start(self, context):
        raise NotImplementedError

    def step(self, context, event):
        raise NotImplementedError

    def _begin_modal(self, context, total, interval):
        """Progress bar over ``0..total``, a timer every ``interval`` seconds,
        this operator's modal handler; returns ``{'RUNNING_MODAL'}``."""
        wm = context.window_manager
        wm.progress_begin(0, total)
        self._timer = wm.event_timer_add(interval, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def _cleanup(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        context.workspace.status_text_set(None)


class BackgroundProgress(ModalProgress):
    """A :class:`ModalProgress` whose work runs in a worker thread (a
    :class:`services.correspond.BackgroundRun`: ``fraction``, ``message``,
    ``cancel_requested``, ``result``, ``error``), written on the main thread
    when it ends; Esc asks the worker to stop at its next step. ``execute``
    runs the same to the end on the main thread.

    The operator writes ``_prepare(context)`` (read and check: the job),
    ``_service()`` (the service module: ``run(job, progress, cancel)``, its
    worker class as ``_worker_class()``'s answer and ``CorrespondenceCancelled``),
    ``_doing(job)`` (the status line's start), ``_finish(context, job, result)``
    and ``_cancelled(job)``; and has a ``cancel_after`` property (tests:
    cancel once progress has been reported that many times).
    """

    _worker = None

    def _worker_class(self):
        raise NotImplementedError

    def run(self, context):
        service = self._service()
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
            result = service.run(job, progress, cancel)
        except service.CorrespondenceCancelled:
            return self._cancelled(job)
        finally:
            wm.progress_end()
        return self._finish(context, job, result)

    def start(self, context):
        job = self._prepare(context)
        self._worker = self._worker_class()(job)
        result = self._begin_modal(context, 100, 0.1)
        self._worker.thread.start()
        self._status(context)
        return result

    def _status(self, context):
        worker = self._worker
        state = "cancelling" if worker.cancel_requested else worker.message
        context.workspace.status_text_set(
            f"{self._doing(worker.job)}: {100 * worker.fraction:.0f}%, {state} (Esc to cancel)")
        context.window_manager.progress_update(int(100 * worker.fraction))

    def step(self, context, event):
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
        if isinstance(worker.error, self._service().CorrespondenceCancelled):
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
