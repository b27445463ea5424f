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


def draw_status(layout, status, width=48):
    """Draw ``status`` as labels of at most ``width`` characters; an error icon
    when it starts with "Error", the info icon otherwise, nothing when empty."""
    if not status:
        return
    icon = 'ERROR' if status.startswith("Error") else 'INFO'
    for line in textwrap.wrap(status, width) or [status]:
        layout.label(text=line, icon=icon)
        icon = 'BLANK1'

