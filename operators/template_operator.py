# SPDX-License-Identifier: GPL-3.0-or-later
"""What the operators on the active template share: their poll, their undo
flags and the way they end, with the outcome both reported and kept on the
panel's status line (so it is still there after the report has faded)."""

from ..bridge.context import active_template

__all__ = ["TemplateOperator"]


class TemplateOperator:
    """Mixin for a ``bpy.types.Operator`` working on the active template.

    ``status_owner`` names the settings whose ``status`` string the panel
    shows: ``"dmorph"`` (the rig's) unless a subclass says otherwise.
    """

    bl_options = {'REGISTER', 'UNDO'}
    status_owner = "dmorph"

    @classmethod
    def poll(cls, context):
        return active_template(context) is not None

    def _set_status(self, ob, text):
        setattr(getattr(ob, self.status_owner), "status", text)

    def _finished(self, ob, text):
        """Report ``text`` and keep it as the status; ``{'FINISHED'}``."""
        self._set_status(ob, text)
        self.report({'INFO'}, text)
        return {'FINISHED'}

    def _refused(self, ob, error):
        """Report ``error`` (nothing was written) and keep it as the status; ``{'CANCELLED'}``."""
        self._set_status(ob, f"Error: {error}")
        self.report({'ERROR'}, str(error))
        return {'CANCELLED'}

    def _refuse_in_edit_mode(self, ob, doing):
        """``{'CANCELLED'}`` with a message when ``ob`` is in Edit Mode, else None."""
        if ob.mode != 'EDIT':
            return None
        return self._refused(ob, f"'{ob.name}' is in Edit Mode: leave it to {doing}")
