# SPDX-License-Identifier: GPL-3.0-or-later
"""The part every long-running modal operator shares: a window timer that
wakes its ``modal()``, the window manager's progress bar and a status-bar
line, started together and always taken down together."""

__all__ = ["ModalProgress"]


class ModalProgress:
    """Mixin for a ``bpy.types.Operator`` that runs modally with progress.

    ``_begin_modal`` in ``invoke``; ``_cleanup`` on every way out of
    ``modal`` and in ``cancel`` (safe to call twice).
    """

    _timer = None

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
