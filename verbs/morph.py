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

import sys
import time

import numpy as np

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
                        help="compare shapes in the unit-cube frame (§3.1): size and placement "
                             "of the models do not enter")
    parser.add_argument("--up", choices=("X", "Y", "Z"), default="Z",
                        help="up axis for --normalize (default Z)")
    parser.add_argument("--json", action="store_true", help="print a JSON report on stdout")


def parse_weights(text, count):
    """'0.2,0.8' -> array; the count must match the models."""
    from . import BadInput

    try:
        weights = np.array([float(w) for w in text.split(",")])
    except ValueError:
        raise BadInput(f"--weights {text!r}: not a comma-separated list of numbers") from None
    if len(weights) != count:
        raise BadInput(f"--weights has {len(weights)} values for {count} models")
    if not np.all(np.isfinite(weights)):
        raise BadInput(f"--weights {text!r}: weights must be finite")
    return weights


def run(args):
    from . import BadInput
    from ..core.mesh import require_valid
    from ..core.morph import morph
    from .meshio import load_mesh, save_mesh

    start = time.perf_counter()
    weights = parse_weights(args.weights, len(args.models))
    template = load_mesh(args.template)
    F, _ = template.triangles()
    require_valid(template.V, F, args.template)
    models = []
    for path in args.models:
        model = load_mesh(path)
        if len(model.V) != len(template.V):
            raise BadInput(f"{path}: has {len(model.V)} vertices, the template {args.template} has "
                           f"{len(template.V)}; models must be unified models of the template "
                           "(run 'dmorph correspond' first)")
        require_valid(model.V, F, path)
        models.append(model.V)
    options = {"w_s": args.smoothness} if args.method == "smooth" else {}
    X = morph(template.V, F, np.stack(models), weights, method=args.method,
              normalize=args.normalize, up=args.up, **options)
    save_mesh(args.out, X, template)
    seconds = time.perf_counter() - start
    if args.json:
        import json
        json.dump({"out": args.out, "vertices": len(X), "triangles": len(F),
                   "weights": weights.tolist(), "method": args.method,
                   "normalize": args.normalize, "seconds": round(seconds, 4)}, sys.stdout)
        print()
    else:
        print(f"wrote {args.out} ({len(X)} vertices, {len(F)} triangles) in {seconds:.2f} s")
    return 0
