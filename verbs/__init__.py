# SPDX-License-Identifier: GPL-3.0-or-later
"""One module per headless verb (see cli.py): its arguments, and a ``run``
that imports its service when it runs, so ``dmorph --help`` stays light;
a problem the user can fix is a :class:`core.errors.InputError` (exit 2)."""

import contextlib
import os
import sys


AXIS_CHOICES = ("X", "Y", "Z", "-X", "-Y", "-Z")


def _axis(text):
    """An axis argument: X, -Y, ... or Blender's own NEGATIVE_Y / POSITIVE_Z."""
    value = str(text).strip().upper().replace("NEGATIVE_", "-").replace("POSITIVE_", "")
    return value.lstrip("+")


def add_axes_arguments(parser):
    """``--up`` and ``--forward``: the frame of the mesh files a verb reads and writes."""
    parser.add_argument("--up", type=_axis, choices=AXIS_CHOICES, default=None, metavar="AXIS",
                        help="the mesh files' up axis, as Blender's OBJ importer takes it: X, Y, "
                             "Z, -X, -Y or -Z (write --up=-Y for a negative one; default Z). "
                             "Files are turned so it points up in Blender's frame, results "
                             "written back in the files' own frame")
    parser.add_argument("--forward", type=_axis, choices=AXIS_CHOICES, default=None,
                        metavar="AXIS",
                        help="the mesh files' forward axis, the one that becomes Blender's +Y "
                             "(default Y, or -Z with --up Y as Blender's OBJ importer has it)")


def axes_of(args):
    """The :class:`core.axes.FileAxes` of a verb's ``--up`` and ``--forward``."""
    from ..services.meshfiles import file_axes

    return file_axes(getattr(args, "forward", None), getattr(args, "up", None))


@contextlib.contextmanager
def output_folder(path, option="--out-dir"):
    """Make the folder ``path`` for a verb's outputs (and its parents) when
    it is missing; a run that fails leaves no folder it made that is still
    empty. A file in its place is refused, naming ``option``."""
    from ..core.errors import InputError

    if os.path.exists(path) and not os.path.isdir(path):
        raise InputError(f"{option} {path}: is a file, not a folder")
    made = []
    head = os.path.abspath(path)
    while not os.path.exists(head):
        made.append(head)
        head = os.path.dirname(head)
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as error:
        raise InputError(f"{option} {path}: cannot be made: {error.strerror or error}") from None
    try:
        yield path
    except BaseException:
        for folder in made:  # deepest first
            try:
                os.rmdir(folder)
            except OSError:
                break
        raise


class Progress:
    """One progress line on stderr for long verbs: ``dmorph VERB: [ 40%] message``.

    On a terminal the line is rewritten in place (carriage return); when
    stderr is a file or pipe each update is its own line, so logs keep them.
    ``quiet`` silences it (``--json`` runs that want a clean stderr).

    Parameters
    ----------
    verb : str
    total : int
        Steps of the whole job (targets, frames, ...).
    quiet : bool
    """

    def __init__(self, verb, total, quiet=False, stream=None):
        self.verb, self.total, self.quiet = verb, max(int(total), 1), quiet
        self.stream = sys.stderr if stream is None else stream
        self.done = 0
        self._tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def step(self, message, done=None):
        """Report ``message`` with ``done`` steps finished (one more when omitted)."""
        self.done = self.done + 1 if done is None else int(done)
        if self.quiet:
            return
        share = 100.0 * min(self.done, self.total) / self.total
        line = f"dmorph {self.verb}: [{share:3.0f}%] {self.done}/{self.total} {message}"
        if self._tty:
            self.stream.write("\r\033[K" + line + ("\n" if self.done >= self.total else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


class stdout_to_stderr:
    """Send what is written to file descriptor 1 (Blender's own C-level
    messages: 'Read blend', 'Saved: ...') to stderr while the block runs, so
    a verb's stdout holds only its report (``--json`` stays parseable)."""

    def __enter__(self):
        sys.stdout.flush()
        self._saved = os.dup(1)
        os.dup2(2, 1)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        os.dup2(self._saved, 1)
        os.close(self._saved)
        return False


def warn(verb, messages):
    """Each message as ``dmorph VERB: warning: ...`` on stderr."""
    for message in messages:
        print(f"dmorph {verb}: warning: {message}", file=sys.stderr)
