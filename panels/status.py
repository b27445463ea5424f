# SPDX-License-Identifier: GPL-3.0-or-later
"""The status line every panel ends with: wrapped, with an error or info icon."""

import textwrap


def draw_status(layout, status, width=48):
    """Draw ``status`` as labels of at most ``width`` characters; an error icon
    when it starts with "Error", the info icon otherwise, nothing when empty."""
    if not status:
        return
    icon = 'ERROR' if status.startswith("Error") else 'INFO'
    for line in textwrap.wrap(status, width) or [status]:
        layout.label(text=line, icon=icon)
        icon = 'BLANK1'

