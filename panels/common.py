# SPDX-License-Identifier: GPL-3.0-or-later
"""What every panel of the Morph tab shares: where it sits, and its status line."""

import textwrap


class MorphTabPanel:
    """Mixin placing a panel in the 3D view's sidebar, tab "Morph"."""

    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Morph"


def draw_status(layout, status, width=48):
    """Draw ``status`` as labels of at most ``width`` characters; an error icon
    when it starts with "Error", the info icon otherwise, nothing when empty."""
    if not status:
        return
    icon = 'ERROR' if status.startswith("Error") else 'INFO'
    for line in textwrap.wrap(status, width) or [status]:
        layout.label(text=line, icon=icon)
        icon = 'BLANK1'

