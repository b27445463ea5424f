# SPDX-License-Identifier: GPL-3.0-or-later
"""One module per headless verb (see cli.py): its arguments, and a ``run``
that imports its service when it runs, so ``dmorph --help`` stays light;
a problem the user can fix is a :class:`core.errors.InputError` (exit 2)."""

import os
import sys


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
