# SPDX-License-Identifier: GPL-3.0-or-later
"""Files written whole or not at all: a temporary beside the target, then renamed.

Every writer of the extension (meshes, PNG, CSV and JSON reports, point
caches, .blend files) writes to a temporary of a unique name in the target's
folder and moves it into place with :func:`os.replace`, which is atomic on
one file system. So a reader never sees half a file, two runs writing one
path each leave a whole file of one of them (never a mix, never the other's
file under the name of the one that ended last), and a run that fails or is
stopped leaves no file of its own behind.

A :class:`Stage` holds several temporaries and replaces them together at the
end, in an order the caller picks: a .blend and the point cache it plays are
replaced cache first, so no reader finds the new .blend without its cache.

The temporaries this process is writing are kept in one registry, so the
command line's signal handler (:func:`discard_all`) removes them when a run
is stopped, and a batch worker checks before each replace that the run that
started it is still there (:func:`set_commit_guard`).
"""

import contextlib
import os
import tempfile

from .errors import InputError

__all__ = ["OutputError", "Stage", "staged", "replacing", "open_replacing", "check_target",
           "discard_all", "forget_all", "set_commit_guard", "live_temporaries", "remove_leftovers",
           "TEMPORARY_MARK"]

# In every temporary's name, so a test (or a person) can tell one.
TEMPORARY_MARK = ".partial"

# Temporaries of this process not yet replaced or removed: path -> final path.
_live = {}
_guard = None
_mode = None


class OutputError(InputError):
    """An output that cannot be written (no such folder, a folder in its
    place, no permission, a full disk); the message names the path."""


def _file_mode():
    """The mode a plain ``open(path, "w")`` would give (``mkstemp`` gives 0600)."""
    global _mode
    if _mode is None:
        umask = os.umask(0)
        os.umask(umask)
        _mode = 0o666 & ~umask
    return _mode


def _problem(exc):
    return exc.strerror or type(exc).__name__


def check_target(path, what=None):
    """Refuse an output path that cannot be written, before any work is done.

    Parameters
    ----------
    path : str or os.PathLike
    what : str, optional
        How messages call it (``--out``); the path itself otherwise.

    Raises
    ------
    OutputError
        The folder is missing or not writable, or the path is a folder.
    """
    path = os.fspath(path)
    label = f"{what} {path}" if what else path
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise OutputError(f"{label}: is a folder, not a file")
    if not os.path.isdir(folder):
        raise OutputError(f"{label}: its folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{label}: its folder {folder} is not writable")


def set_commit_guard(guard):
    """Call ``guard()`` before every replace; it raises to stop the write.

    A batch worker sets one that refuses when the run that started it has
    gone, so nothing is written after the parent died. ``None`` removes it.
    """
    global _guard
    _guard = guard


def live_temporaries():
    """The temporaries this process is writing now, a list of paths."""
    return list(_live)


def discard_all():
    """Remove every temporary of this process (the signal handler's clean-up)."""
    for temporary in list(_live):
        _remove(temporary)


def forget_all():
    """Forget the registered temporaries without removing them: a forked
    worker starts with its parent's registry, whose files are not its own."""
    _live.clear()


def remove_leftovers(final):
    """Remove the temporaries of ``final`` that a process left in its folder
    when it was killed before its clean-up could run (SIGKILL, a lost batch
    worker): the files :meth:`Stage.path` names for it. Call it only when no
    process is writing ``final`` any more.

    Returns
    -------
    list of str
        The files removed.
    """
    folder, name = os.path.split(os.path.abspath(os.fspath(final)))
    suffix = f"{TEMPORARY_MARK}{os.path.splitext(name)[1]}"
    try:
        names = os.listdir(folder)
    except OSError:
        return []
    removed = []
    for other in names:
        if other.startswith(f".{name}.") and other.endswith(suffix):
            _remove(os.path.join(folder, other))
            removed.append(os.path.join(folder, other))
    return removed


def _remove(temporary):
    _live.pop(temporary, None)
    # Blender's save writes "<path>@" and renames it: that too.
    for name in (temporary, temporary + "@"):
        with contextlib.suppress(OSError):
            os.remove(name)


class Stage:
    """Temporaries for several outputs, replaced into place together.

    Use through :func:`staged`. :meth:`path` gives the temporary to write
    for a final path (the same one when asked again); :meth:`commit`
    replaces them in the order asked for, those marked ``last`` at the end.
    """

    def __init__(self):
        self._temporaries = {}  # final -> (temporary, last)

    def path(self, final, last=False):
        """The temporary to write in place of ``final``: its folder, a unique
        name ending in ``final``'s suffix (a writer that picks the format by
        the suffix still finds it).

        Raises
        ------
        OutputError
            Naming ``final``, when its folder takes no new file.
        """
        final = os.path.abspath(os.fspath(final))
        if final in self._temporaries:
            return self._temporaries[final][0]
        if os.path.isdir(final):
            raise OutputError(f"{final}: is a folder, not a file")
        folder, name = os.path.split(final)
        suffix = os.path.splitext(name)[1]
        try:
            handle, temporary = tempfile.mkstemp(prefix=f".{name}.", dir=folder,
                                                 suffix=f"{TEMPORARY_MARK}{suffix}")
        except OSError as exc:
            raise OutputError(f"{final}: cannot write: {_problem(exc)}") from None
        _live[temporary] = final
        os.close(handle)
        os.chmod(temporary, _file_mode())
        self._temporaries[final] = (temporary, last)
        return temporary

    def commit(self):
        """Move every temporary into place (``last`` ones at the end).

        Raises
        ------
        OutputError
            A target that cannot be replaced (a folder in its place, no
            permission); the temporaries not yet moved are removed.
        """
        if _guard is not None:
            _guard()
        order = sorted(self._temporaries.items(), key=lambda item: item[1][1])
        for final, (temporary, _) in order:
            try:
                os.replace(temporary, final)
            except OSError as exc:
                self.discard()
                raise OutputError(f"{final}: cannot write: {_problem(exc)}") from None
            _live.pop(temporary, None)
        self._temporaries.clear()

    def discard(self):
        """Remove the temporaries not yet moved into place."""
        for temporary, _ in self._temporaries.values():
            _remove(temporary)
        self._temporaries.clear()


@contextlib.contextmanager
def staged():
    """A :class:`Stage`, committed when the block ends, discarded when it raises
    (any exception, a ``KeyboardInterrupt`` or the stop a signal raises too)."""
    stage = Stage()
    try:
        yield stage
    except BaseException:
        stage.discard()
        raise
    stage.commit()


@contextlib.contextmanager
def replacing(path):
    """The temporary path to write in place of ``path``, replaced at the end.

    Examples
    --------
    >>> with replacing("out.pc2") as temporary:   # doctest: +SKIP
    ...     write_somehow(temporary)
    """
    with staged() as stage:
        temporary = stage.path(path)
        try:
            yield temporary
        except OSError as exc:  # the writer's: a full disk, a quota
            raise OutputError(f"{path}: cannot write: {_problem(exc)}") from None


@contextlib.contextmanager
def open_replacing(path, mode="w", **kwargs):
    """``open`` for writing, on a temporary replaced into ``path`` when the
    block ends without an error (``mode`` ``"w"`` or ``"wb"``; ``kwargs`` go
    to :func:`open`)."""
    with replacing(path) as temporary:
        try:
            fh = open(temporary, mode, **kwargs)
        except OSError as exc:
            raise OutputError(f"{path}: cannot write: {_problem(exc)}") from None
        with fh:
            yield fh
