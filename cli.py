# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless verbs: ``./dmorph VERB ...`` (and, in a real Blender,
``blender --background --command dmorph VERB ...``).

Each verb is a module of ``verbs/`` with ``HELP``, ``add_arguments(parser)``,
``run(args) -> int`` and, when it may need Blender, ``needs_blender(args)``.
Exit codes: 0 done, 2 bad input (a message on stderr names the file and the
problem), 1 any other failure.

A verb on mesh files runs here without Blender (``--help`` and parsing
import no numpy either: a verb imports its service when it runs). A verb
that needs Blender (a ``.blend`` input, rig, render, drive) is handed, once,
to the registered copy of this package (:mod:`extension`), which runs the
same ``main`` there: its modules are the ones Blender registered.
"""

import argparse
import importlib
import sys

from .core.errors import InputError

VERBS = ("morph", "analyze", "correspond", "transfer", "check", "rig", "render", "drive")

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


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
    except KeyboardInterrupt:
        print(f"dmorph {args.verb}: cancelled", file=sys.stderr)
        return EXIT_FAILURE
    except Exception as exc:  # noqa: BLE001 - the last line of defence for a CLI
        print(f"dmorph {args.verb}: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":
    sys.exit(main())
