# SPDX-License-Identifier: GPL-3.0-or-later
"""Preview a rig description's parts: the template coloured by part.

Renders the template (Workbench) with one colour per part.* group of the
description's [groups] (and 'rest' for the vertices in none), the colours
mixed across each conjunction (blend.*) by its ramp, from a camera that
frames the mesh; prints each part with its vertex count. The description is
the rig verb's (see 'dmorph rig --help' for the [groups] kinds).

examples:
  dmorph parts rig.toml --out parts.png
  dmorph parts rig.toml --template cat.obj --out parts.png --size 800x600 --json
  dmorph parts rig.toml --out side.png --view side --fill 0.9 --up Y
"""

import json
import sys

from . import (add_axes_arguments, add_console_argument, axes_of, quiet_blender,
               stdout_to_stderr)

HELP = "render a rig description's template coloured by part, and list the parts"


def add_arguments(parser):
    parser.add_argument("spec", help="the rig's JSON or TOML description")
    parser.add_argument("--template", help="template mesh (else the description's 'template')")
    parser.add_argument("--out", required=True, help="the PNG to write")
    parser.add_argument("--size", default="640x480", metavar="WxH",
                        help="picture size in pixels (default 640x480)")
    parser.add_argument("--view", default="three-quarter",
                        choices=("front", "side", "back", "top", "three-quarter"),
                        help="where the camera looks from, in Blender's frame (models face -Y; "
                             "default three-quarter)")
    parser.add_argument("--fill", type=float, default=0.8,
                        help="share of the picture the template takes (default 0.8)")
    parser.add_argument("--json", action="store_true", help="print a JSON report on stdout")
    add_console_argument(parser)
    add_axes_arguments(parser)


def needs_blender(args):
    return True


def run(args):
    from ..services import outputs, parts_preview
    from .render import parse_size

    outputs.check_output(args.out, "--out", suffixes=(".png",))
    size = parse_size(args.size)
    with stdout_to_stderr(), quiet_blender(args.verbose):
        report = parts_preview.render_parts(
            args.spec, args.out, args.template, size, view=args.view, fill=args.fill,
            axes=axes_of(args) if args.up or args.forward else None)
    report["out"] = args.out
    if args.json:
        json.dump(report, sys.stdout)
        print()
    else:
        print(f"wrote {args.out} ({size[0]}x{size[1]}): {len(report['parts'])} part(s)")
        for part in report["parts"]:
            print(f"  {part['group'] or part['name']:<24} {part['vertices']:>8} vertices  "
                  f"{part['colour']}")
        for conjunction in report["conjunctions"]:
            print(f"  {conjunction['group']:<24} {conjunction['vertices']:>8} vertices  "
                  "(conjunction: the colours mixed by its ramp)")
    return 0
