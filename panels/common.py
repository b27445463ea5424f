# SPDX-License-Identifier: GPL-3.0-or-later
"""What every panel of the Morph tab shares: where it sits, and its status line."""

import textwrap

from ..bridge.context import active_template


class MorphTabPanel:
    """Mixin placing a panel in the 3D view's sidebar, tab "Morph"."""

    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Morph"


class TemplateSubPanel(MorphTabPanel):
    """Mixin for a sub-panel of the Morph panel, closed at first, shown while
    there is an active template."""

    bl_parent_id = "VIEW3D_PT_dmorph"
    bl_options = {'DEFAULT_CLOSED'}

    @classmethod
    def poll(cls, context):
        return active_template(context) is not None


def settings_or_hint(layout, ob, name, hint):
    """``ob.<name>`` (its settings group), or None after drawing ``hint``: what
    to select for the panel to have something to show."""
    if ob is None:
        layout.label(text=hint, icon='INFO')
        return None
    return getattr(ob, name)


def prop_column(layout, settings, *names):
    """One aligned column of ``settings``' properties ``names``; returns it."""
    col = layout.column(align=True)
    for name in names:
        col.prop(settings, name)
    return col


def prop_rows(layout, settings, *pairs):
    """An aligned row per pair (or tuple) of property names."""
    for names in pairs:
        row = layout.row(align=True)
        for name in names:
            row.prop(settings, name)


def list_with_buttons(layout, list_type, data, collection, active_data, active, buttons,
                      rows=4):
    """A UI list with a column of icon buttons (operator id, icon) beside it;
    ``None`` in ``buttons`` is a gap. Returns the list's row."""
    row = layout.row()
    row.template_list(list_type, "", data, collection, active_data, active, rows=rows)
    col = row.column(align=True)
    for button in buttons:
        if button is None:
            col.separator()
        else:
            col.operator(button[0], icon=button[1], text="")
    return row


def draw_status(layout, status, width=48):
    """Draw ``status`` as labels of at most ``width`` characters; an error icon
    when it starts with "Error", the info icon otherwise, nothing when empty."""
    if not status:
        return
    icon = 'ERROR' if status.startswith("Error") else 'INFO'
    for line in textwrap.wrap(status, width) or [status]:
        layout.label(text=line, icon=icon)
        icon = 'BLANK1'

