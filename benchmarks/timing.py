# SPDX-License-Identifier: GPL-3.0-or-later
"""Timing helpers the benchmark scripts share (they run as scripts, so this
folder is on sys.path)."""

import time


def best_of(fn, repeats, setup=None):
    """Smallest wall time of ``repeats`` calls of ``fn()``, and its last result.

    ``setup()``, when given, runs before each call and is not timed.
    """
    best, result = float("inf"), None
    for _ in range(max(1, repeats)):
        if setup is not None:
            setup()
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def fmt(seconds):
    """Seconds as a right-aligned millisecond figure."""
    return f"{seconds * 1e3:8.1f} ms"
