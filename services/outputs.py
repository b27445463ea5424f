# SPDX-License-Identifier: GPL-3.0-or-later
"""The outputs of the verbs: checked before any work (an unwritable path is
an error naming it, exit 2, not a failure after minutes of solving), and
JSON reports written whole or not at all (:mod:`core.atomic`)."""

import json
import os

from ..core.atomic import OutputError, check_target, open_replacing

__all__ = ["check_output", "write_json"]


def check_output(path, what="--out", suffixes=None, folder=True):
    """Refuse an output path before the work: a wrong suffix, a missing or
    read-only folder, a folder in its place.

    Parameters
    ----------
    path : str
    what : str
        How messages call it (the option).
    suffixes : sequence of str, optional
        The suffixes allowed (lower case, with the dot).
    folder : bool
        Check the folder too (False: the writer makes it).

    Raises
    ------
    core.atomic.OutputError
        Naming the option, the path and the problem.
    """
    if suffixes and not str(path).lower().endswith(tuple(suffixes)):
        raise OutputError(f"{what} {path}: must be a {' or '.join(suffixes)} file")
    if folder:
        check_target(path, what)
    elif os.path.isdir(path):
        raise OutputError(f"{what} {path}: is a folder, not a file")


def write_json(path, data, **dump_options):
    """Write ``data`` as JSON to ``path`` through a temporary renamed into place.

    Parameters
    ----------
    path : str
    data : object
        What :func:`json.dump` takes.
    **dump_options
        For :func:`json.dump` (``indent``, ``default``).

    Raises
    ------
    core.atomic.OutputError
        Naming the path, when it cannot be written.
    """
    with open_replacing(path, "w", encoding="utf-8") as fh:
        json.dump(data, fh, **dump_options)
