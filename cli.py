# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless verbs: ``./dmorph VERB ...`` (and, in a real Blender,
``blender --background --command dmorph VERB ...``).

Each verb is a module of ``verbs/`` with ``HELP``, ``add_arguments(parser)``,
``run(args) -> int`` and, when it may need Blender, ``needs_blender(args)``.
Exit codes: 0 done, 2 bad input or usage (a message on stderr names the file
or option and the problem, an unwritable output included), 1 a failure that
is a bug of ours, 128 + N stopped by signal N (130 Ctrl-C, 143 SIGTERM).

Every file is written under a temporary name and renamed into place
(:mod:`core.atomic`); SIGTERM, SIGINT and SIGHUP stop a run by an exception,
so the writers' own clean-up runs, and the temporaries still registered are
removed before the exit: a stopped run leaves nothing. Numerical warnings
(numpy's ``RuntimeWarning``) are not shown: a result they would warn of is
refused as non-finite where it is checked.

A verb on mesh files runs here without Blender (``--help`` and parsing
import no numpy either: a verb imports its service when it runs). A verb
that needs Blender (a ``.blend`` input, rig, render, drive) is handed, once,
to the registered copy of this package (:mod:`extension`), which runs the
same ``main`` there: its modules are the ones Blender registered.
"""

import argparse
import importlib
import signal
import sys
import warnings

from .core import atomic
from .core.errors import InputError

VERBS = ("morph", "analyze", "correspond", "transfer", "check", "rig", "parts", "render",
         "drive")

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGINT", "SIGHUP")
                     if hasattr(signal, name))


class Stopped(BaseException):
    """A signal stopped the run (a ``BaseException``, so ``except Exception``
    clean-ups do not swallow it; ``finally`` and the writers' handlers run)."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = int(signum)


def _stop(signum, frame):
    raise Stopped(signum)


def _catch_stop_signals():
    """SIGTERM, SIGINT, SIGHUP raise :class:`Stopped` (the main thread only can).

    Returns
    -------
    dict
        The handlers they had, for :func:`_restore_signals` (a caller in the
        same process, Blender or a test, gets its own back).
    """
    previous = {}
    try:
        for signum in STOP_SIGNALS:
            previous[signum] = signal.signal(signum, _stop)
    except ValueError:  # not the main thread: the embedding program handles signals
        pass
    return previous


def _restore_signals(previous):
    for signum, handler in previous.items():
        signal.signal(signum, handler if handler is not None else signal.SIG_DFL)


def build_parser():
    parser = argparse.ArgumentParser(
        prog="dmorph", description="Morph and merge meshes through deformation matrices.")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    for name in VERBS:
        module = importlib.import_module(f"{__package__}.verbs.{name}")
        p = sub.add_parser(name, help=module.HELP, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_verb=module)
    return parser


def _hand_to_blender(verb, args):
    """True when the verb needs the registered extension and this copy is not it."""
    needs = getattr(verb, "needs_blender", None)
    return needs is not None and needs(args) and not __package__.startswith("bl_ext.")


def main(argv=None):
    """Run one verb; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    previous = _catch_stop_signals()
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=RuntimeWarning)
            return _run(args, argv)
    finally:
        atomic.discard_all()
        _restore_signals(previous)


def _run(args, argv):
    """The verb, with every way it can end turned into an exit code."""
    try:
        if _hand_to_blender(args._verb, args):
            # Only a verb that needs Blender pays for finding the registered copy.
            from .extension import extension_module

            registered = extension_module(__package__, prefix=f"dmorph-{args.verb}-")
            return importlib.import_module(f"{registered.__name__}.cli").main(argv)
        return args._verb.run(args) or EXIT_OK
    except InputError as exc:
        print(f"dmorph {args.verb}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (Stopped, KeyboardInterrupt) as exc:
        signum = getattr(exc, "signum", int(signal.SIGINT))
        print(f"dmorph {args.verb}: stopped by {signal.Signals(signum).name} (unfinished files "
              "removed)", file=sys.stderr)
        return 128 + signum
    except Exception as exc:  # noqa: BLE001 - the last line of defence for a CLI
        print(f"dmorph {args.verb}: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
