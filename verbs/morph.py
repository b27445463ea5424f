# SPDX-License-Identifier: GPL-3.0-or-later
"""Blend unified models through their deformation matrices (eq. 1-3).

Every MODEL must be in correspondence with TEMPLATE (same vertex count and
order: a unified model). Their matrices are blended with the given weights
and the mesh is rebuilt by least squares; the output has the template's
vertices and faces. With the default exact matrices, a model at weight 1
(the others at 0) comes out as that model.

examples:
  dmorph morph cat.obj horse.obj --weights 0.5 --out half.obj
  dmorph morph base.off a.off b.off --weights 0.3,0.7 --normalize --out mix.ply
"""

import json
import sys

from . import add_axes_arguments, axes_of

HELP = "blend unified models with weights and write the reconstructed mesh"


def add_arguments(parser):
    parser.add_argument("template", help="template mesh (OBJ, PLY, OFF, STL or file.blend:Object)")
    parser.add_argument("models", nargs="+", metavar="MODEL",
                        help="unified models of the template (same vertices, same order)")
    parser.add_argument("--weights", required=True,
                        help="comma-separated weight per model; the template takes 1 - their sum")
    parser.add_argument("--out", required=True, help="output mesh (OBJ, PLY or OFF)")
    parser.add_argument("--method", choices=("normal", "smooth"), default="normal",
                        help="deformation matrices: Sumner's exact closed form (default) or the "
                             "paper's smoothness-regularised eq. 1")
    parser.add_argument("--smoothness", type=float, default=1.0,
                        help="w_s of eq. 1 with --method smooth (default 1)")
    parser.add_argument("--normalize", action="store_true",
                        help="compare shapes in the unit-cube frame: size and placement "
                             "of the models do not enter")
    parser.add_argument("--json", action="store_true", help="print a JSON report on stdout")
    add_axes_arguments(parser)


def needs_blender(args):
    from ..services.meshfiles import is_blend_spec

    return any(is_blend_spec(spec) for spec in [args.template, *args.models])


def run(args):
    from ..services.morph import MorphOptions, morph_files, parse_weights

    weights = parse_weights(args.weights, len(args.models))
    # The files are read into Blender's frame (--up/--forward), where up is Z.
    options = MorphOptions(method=args.method, smoothness=args.smoothness,
                           normalize=args.normalize).check(lambda field: "--" + field)
    report = morph_files(args.template, args.models, weights, args.out, options, axes_of(args))
    if args.json:
        json.dump(report, sys.stdout)
        print()
    else:
        print(f"wrote {args.out} ({report['vertices']} vertices, {report['triangles']} "
              f"triangles) in {report['seconds']:.2f} s")
    return 0
