# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless verbs: ``./dmorph VERB ...`` (and, in a real Blender,
``blender --background --command dmorph VERB ...``).

Each verb is a module of ``verbs/`` with ``HELP``, ``add_arguments(parser)``
and ``run(args) -> int``. Exit codes: 0 done, 2 bad input (a message on
stderr names the file and the problem), 1 any other failure.
"""

import argparse
import importlib
import sys

VERBS = ("morph", "analyze", "correspond", "check", "rig", "render", "drive")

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
        p.set_defaults(_run=module.run)
    return parser


def main(argv=None):
    """Run one verb; returns the process exit code."""
    from .core.errors import InputError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args._run(args) or EXIT_OK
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
