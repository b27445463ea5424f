# SPDX-License-Identifier: GPL-3.0-or-later
"""One module per headless verb (see cli.py): its arguments, and a ``run``
that imports its service when it runs, so ``dmorph --help`` stays light;
a problem the user can fix is a :class:`core.errors.InputError` (exit 2)."""

import contextlib
import os
import re
import sys
import tempfile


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


# Lines Blender writes while it works that say nothing a user needs: the
# EGL probe of a headless GPU context, per-frame progress and timings, the
# files written (the report lists them), FFmpeg's frame appends. Blender 5.0
# prefixes its log lines with a clock and a category ("00:02.5  render  | ").
_LOG_PREFIX = re.compile(r"^\s*\d+:\d+\.\d+\s+[\w.]+\s+\|\s?")
_NOISE = re.compile(r"^(EGL Error|Fra:\s*\d|Saved: |Time: \d|(Video a|A)ppend frame \d|"
                    r"Output file: |Info: Saved|Read blend: |"
                    r"Warning: Unable to open a display|WARNING CUEW initialization|"
                    r"Remaining:|Finished$)")


def is_noise(line):
    """Whether ``line`` (one line Blender wrote) is chatter to hide."""
    text = _LOG_PREFIX.sub("", line.strip())
    return not text or bool(_NOISE.match(text))


def add_console_argument(parser):
    """``--verbose``: Blender's own console lines shown (:class:`quiet_blender`)."""
    parser.add_argument("--verbose", action="store_true",
                        help="show Blender's own console lines (hidden otherwise; errors shown)")


class quiet_blender:
    """Collect what is written to file descriptors 1 and 2 (Blender writes
    from C, past ``sys.stdout``) while the block runs, then write it to
    stderr: every line with ``verbose``, else only those :func:`is_noise`
    does not hide; also when the block fails, so errors are still seen.

    ``stream`` is a Python file on the real stderr for the block's own
    messages (the progress line), which are not collected.
    """

    def __init__(self, verbose=False):
        self.verbose = verbose

    def __enter__(self):
        sys.stdout.flush()
        sys.stderr.flush()
        self._saved = os.dup(2), os.dup(1)
        self.stream = os.fdopen(os.dup(self._saved[0]), "w", buffering=1)
        self._log = tempfile.TemporaryFile(prefix="dmorph-console-")
        os.dup2(self._log.fileno(), 1)
        os.dup2(self._log.fileno(), 2)
        return self

    def __exit__(self, *exc):
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(self._saved[0], 2)
        os.dup2(self._saved[1], 1)
        for fd in self._saved:
            os.close(fd)
        self.stream.close()
        self._log.seek(0)
        lines = self._log.read().decode("utf-8", "replace").splitlines()
        self._log.close()
        shown = [line for line in lines if self.verbose or not is_noise(line)]
        if shown:
            sys.stderr.write("\n".join(shown) + "\n")
            sys.stderr.flush()
        return False


def warn(verb, messages):
    """Each message as ``dmorph VERB: warning: ...`` on stderr."""
    for message in messages:
        print(f"dmorph {verb}: warning: {message}", file=sys.stderr)
