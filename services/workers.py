# SPDX-License-Identifier: GPL-3.0-or-later
"""Worker processes of a batch (``correspond --jobs N``) that live no longer
than the run that started them and write nothing after it has gone.

A worker forked by a :class:`concurrent.futures.ProcessPoolExecutor` does
not die with its parent by itself: killed, the parent left its workers
running under PID 1, writing their outputs long after and then hanging on a
result queue nobody reads. So each worker, as it starts (:func:`start_worker`):

- asks Linux to send it SIGTERM when its parent dies (``prctl`` with
  ``PR_SET_PDEATHSIG``, through ctypes); elsewhere, or when that fails, a
  thread polls the parent instead;
- answers SIGTERM and SIGINT by removing its temporaries
  (:func:`core.atomic.discard_all`) and exiting at once;
- checks, before it moves any file into place, that its parent is still the
  one that started it (:func:`core.atomic.set_commit_guard`), so even a
  signal held up behind a long solve cannot let a file through.

The parent, stopped itself, stops its pool first (:func:`stop_pool`).
"""

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

from ..core import atomic

__all__ = ["start_worker", "stop_pool", "PoolStopped", "POLL_SECONDS"]

# How often a worker without PR_SET_PDEATHSIG looks for its parent.
POLL_SECONDS = 0.2
_PR_SET_PDEATHSIG = 1


def _leave(signum=signal.SIGTERM, frame=None):
    """Remove this worker's temporaries and exit now (no clean-up that could block)."""
    atomic.discard_all()
    os._exit(128 + int(signum))


def _die_with_parent():
    """Ask Linux for SIGTERM when the parent dies; False where that is not possible."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent):
    while os.getppid() == parent:
        time.sleep(POLL_SECONDS)
    _leave()


def start_worker(parent):
    """The initializer of every worker process of a batch.

    Parameters
    ----------
    parent : int
        The process id of the run that starts the pool (``os.getpid()``
        there, passed in: a worker whose parent died before this ran sees
        another parent already).
    """
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, _leave)
    # The temporaries of the parent are the parent's to remove.
    atomic.forget_all()

    def parent_still_there():
        if os.getppid() != parent:
            _leave()

    atomic.set_commit_guard(parent_still_there)
    if not _die_with_parent():
        threading.Thread(target=_watch, args=(parent,), name="dmorph-parent-watch",
                         daemon=True).start()
    parent_still_there()  # it may have died before the request above took


class PoolStopped(BaseException):
    """Raised in a thread of a stopped pool that is about to move a file into
    place (threads cannot be killed: they are refused the write)."""


def _refuse():
    raise PoolStopped("the run was stopped: nothing more is written")


def stop_pool(pool, grace=5.0):
    """Stop a pool's work now: queued jobs cancelled, worker processes sent
    SIGTERM (each removes its temporaries and exits), killed after ``grace``
    seconds if one has not; a worker thread (no processes off Linux) may
    finish its solve but is refused any write.

    Parameters
    ----------
    pool : concurrent.futures.Executor
    grace : float
    """
    # The executor has no public way to stop running workers before Python
    # 3.14 (terminate_workers); its process table is the way in.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    atomic.set_commit_guard(_refuse)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(grace)
        if process.is_alive():
            process.kill()
            process.join(grace)
