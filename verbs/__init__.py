# SPDX-License-Identifier: GPL-3.0-or-later
"""One module per headless verb; see cli.py."""


class BadInput(Exception):
    """Input the user can fix: the message names the file and the problem (exit code 2)."""
