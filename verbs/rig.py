# SPDX-License-Identifier: GPL-3.0-or-later
"""Build a .blend with a rigged template: models as shape keys, ω-sliders,
keyframes, and optionally a camera and a light.

The template becomes a mesh object; every model (a unified model of the
template: same vertex count and order) becomes one of its shape keys. The
sliders come from a small JSON or TOML description (--spec); without one,
each model gets a linear whole-mesh slider named after it. The rig is built
by the extension's own Build Rig (services/rig.py), so the file plays and
renders in any Blender, with the extension installed or not.

Description (TOML; the same keys in JSON). Paths are relative to the file;
every key is checked (a wrong value is exit 2 naming it). Keys are named
after the panels' labels:

  template = "cat.obj"              # or the TEMPLATE argument
  object = "Cat"                    # object name (default: the file's stem)
  frames = [1, 48]                  # scene frame range (default: the keyframes')
  fps = 24
  camera = true                     # a camera framing every shape, and a sun
  light = true
  method = "normal"                 # Method: normal | smooth
  smoothness = 1.0                  # Smoothness w_s of the smooth method
  geodesics = "dijkstra"            # Geodesics of the conjunction ramps: dijkstra | heat
  interpolation = "bezier"          # keyframes: bezier (ease in and out) | linear
  up = "Y"                          # the mesh files' up and forward axes (as --up/--forward;
  forward = "-Z"                    # default Z and Y): the rig is built Z up in Blender
  markers = "cat_horse.txt"         # the template's markers: a marker-pair file
                                    # ('a b  # marker.nose'; the template's column) or
                                    # a table {"marker.nose" = 812, ...}; a
                                    # file.blend:Object template's marker.* groups too
  [models]                          # or --models NAME=FILE
  Horse = "horse.obj"
  [groups]                          # vertex groups (part.* parts, blend.* conjunctions)
  "part.body" = {file = "body.txt"}                  # a file of vertex indices
  "part.ear" = [12, 13, 14]                          # indices
  "part.top" = {axis = "Z", from = 0.7, to = 1.0}    # a share of an axis' extent
  "part.head" = {axis = "X", from = 0.7, holding = "marker.nose"}
                                    # ... only its piece connected to a point
  "part.snout" = {around = ["marker.nose"], radius = 0.1}
                                    # geodesic ball(s), radius a share of the diagonal
  "part.front" = {plane = ["marker.a", "marker.b", 17], keep = "marker.nose"}
                                    # the side of the plane through 3 points holding one
  "blend.neck" = {difference = [{around = ["marker.nose"], radius = 0.3}, "part.head"]}
  "part.ends" = {union = ["part.snout", {around = [5], radius = 0.1}]}
                                    # a point is a vertex index or a marker name
  [[sliders]]
  name = "Horse"                    # default: the model's name
  model = "Horse"                   # a [models] name
  kind = "morph"                    # morph | size | merge
  field = "whole"                   # whole | part | axis
  part = "part.head"                # field part, and size sliders
  axis = "Z"                        # field axis, with ramp = [low, high]
  mode = "linear"                   # linear | pose | triangle
  range = [0, 1]
  samples = 8                       # sampled (pose, triangle, size, refined) sliders
  size = 2.0                        # size sliders: the scale at ω = 1
  merge = {"part.head" = "Horse", rest = "template"}
                                    # rest: the vertices in no other part
  merge_blend = "linear"            # Merge Blend: linear | polar
  part_stiffness = 5.0              # Part Stiffness
  keep_sizes = false                # Keep Sizes: else every model is first brought to
                                    # the body's size (a horse head on a cat, cat-sized)
  refine = {moving = "part.ear", obstacle = "part.head", epsilon = 0.003,
            smooth_warp = 1.0, damping = 0.1, iterations = 20}
                                    # Refine Interpenetration
  interpolation = "bezier"          # this slider's keys (default: the file's)
  keyframes = [[1, 0.0], [48, 1.0]] # [frame, value]

'dmorph parts SPEC --out parts.png' shows the parts the [groups] make.

examples:
  dmorph rig cat.obj --models Horse=horse.obj --out cat.blend
  dmorph rig --spec rig.toml --out rig.blend --camera --light
"""

import json
import os
import sys

from . import (add_axes_arguments, add_console_argument, axes_of, quiet_blender,
               stdout_to_stderr)

HELP = "build a .blend with sliders and keyframes from mesh files and a JSON/TOML description"


def add_arguments(parser):
    parser.add_argument("template", nargs="?",
                        help="template mesh (OBJ, PLY, OFF, STL or file.blend:Object); "
                             "or 'template' in --spec")
    parser.add_argument("--models", nargs="+", default=[], metavar="NAME=FILE",
                        help="unified models of the template, each becomes a shape key NAME")
    parser.add_argument("--spec", metavar="FILE",
                        help="JSON or TOML description of models, groups, sliders, keyframes")
    parser.add_argument("--out", required=True, help="the .blend to write")
    parser.add_argument("--camera", action="store_true", help="add a camera framing the shapes")
    parser.add_argument("--light", action="store_true", help="add a sun and a sky colour")
    parser.add_argument("--bake", action="store_true",
                        help="also bake the exact per-frame morph to <OUT stem>.pc2 beside "
                             "the .blend, played by a Mesh Cache modifier (for non-linear "
                             "sliders moving at once; see services/bake.py)")
    parser.add_argument("--json", action="store_true", help="print a JSON report on stdout")
    add_console_argument(parser)
    add_axes_arguments(parser)


def needs_blender(args):
    return True


def run(args):
    from ..services import blendfile, rig_file

    out = os.path.abspath(args.out)
    blendfile.check_output(args.out, "--out")
    axes = axes_of(args) if args.up or args.forward else None  # else the description's
    inputs = rig_file.load_inputs(args.spec, args.template, args.models, axes)
    with stdout_to_stderr(), quiet_blender(args.verbose):
        report = rig_file.build_blend(inputs, out, args.spec, camera=args.camera,
                                      light=args.light, bake=args.bake)
    report["out"] = args.out
    if args.json:
        json.dump(report, sys.stdout)
        print()
    else:
        print(f"wrote {args.out}: '{report['object']}' with {len(report['sliders'])} slider(s), "
              f"{len(report['keys'])} rig key(s) in {report['seconds']:.2f} s, frames "
              f"{report['frames'][0]}-{report['frames'][1]}")
        for message in report["warnings"]:
            print(f"  warning: {message}")
    return 0
