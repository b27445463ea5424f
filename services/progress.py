# SPDX-License-Identifier: GPL-3.0-or-later
"""How a long service reports its progress, free of any UI: a callable
``progress(fraction, message)``, fraction 0 to 1 and a short message of the
step just done. An operator turns it into Blender's progress bar and status
text (``operators/base.py``); a caller that wants nothing passes None.
"""

__all__ = ["reporter", "part_of"]


def _nothing(fraction, message):
    pass


def reporter(progress):
    """``progress``, or a callable that reports nothing when it is None."""
    return _nothing if progress is None else progress


def part_of(progress, start, stop):
    """A ``progress`` for one stage of a longer run: its 0..1 reported as
    ``start..stop`` of the whole."""
    return lambda fraction, message: progress(start + (stop - start) * fraction, message)
