# SPDX-License-Identifier: GPL-3.0-or-later
"""Quantify how different models are (the paper's eq. 10-11, Fig. 3).

Every MODEL is compared with every other through PCA over its deformation
matrices from TEMPLATE: each model gets a low-dimensional β, and the
difference of two models is ||β_i - β_j||. A MODEL given as MESH:PAIRS (a
marker-pair file, 'template target' 0-based vertex indices, one pair a
line) is first wrapped by correspondence; a MODEL without pairs must already
be a unified model of the template (same vertex count and order).

The default descriptor, 'stretch', is the symmetric factor S of each
matrix's polar decomposition Q = R S: the rotation of every triangle is
dropped, so an animal in another pose stays near itself. 'logstretch' is
log S (log-Euclidean; a few badly wrapped triangles no longer dominate),
the better choice for models wrapped by correspondence. 'matrix' is the
paper's Q as is. Each model is scaled to the template's surface area first
(--scale none keeps sizes).

Written to OUT: distances.csv (square table; header row and first column
are the models' names, their file stems), beta.csv, groups.csv,
distance_bars.png (distances to --reference, Fig. 3a), beta_scatter.png
(Fig. 3b), report.json; with correspondence also unified/NAME.ply (the
wrapped template, placed like the template, at the target's size).

The wraps of MESH:PAIRS models run one after another, or --jobs N at once
here, or as tasks of a Dask cluster (--scheduler tcp://HOST:PORT or local:N,
as 'dmorph correspond' does); the same wraps whichever way.

examples:
  dmorph analyze --template horse.off --out result cat.off:cat.pairs dog.off:dog.pairs
  dmorph analyze --template cat.obj --out result scans/*.ply:pairs.txt --scheduler tcp://head:8786
  dmorph analyze --template base.obj --out result a.obj b.obj c.obj --descriptor matrix --groups 2
"""

import json
import os
import sys
import time

from ..core.errors import InputError
from . import add_axes_arguments, axes_of

HELP = "compare models by PCA over their deformation matrices (distances, β, groups, charts)"


def add_arguments(parser):
    parser.add_argument("models", nargs="+", metavar="MODEL[:PAIRS]",
                        help="models to compare (2 or more): unified models of the template, or "
                             "MESH:PAIRS to wrap the template onto MESH with the marker pairs first")
    parser.add_argument("--template", required=True,
                        help="template mesh (OBJ, PLY, OFF, STL or file.blend:Object)")
    parser.add_argument("--out", required=True, help="folder for the tables and charts (made if absent)")
    parser.add_argument("--components", type=int, default=5,
                        help="β dimension, the paper's 5 (default); at most models - 1 are used")
    parser.add_argument("--descriptor", choices=("matrix", "stretch", "logstretch"),
                        default="stretch",
                        help="'stretch' (default): S of Q = R S, pose-independent; 'logstretch': "
                             "log S, pose-independent and robust to badly wrapped triangles "
                             "(recommended for models wrapped by correspondence); 'matrix': Q")
    parser.add_argument("--groups", type=int, default=None,
                        help="cut the hierarchy into this many groups (default: at its widest gap)")
    parser.add_argument("--group-distance", type=float, default=None,
                        help="cut the hierarchy at this β distance instead")
    parser.add_argument("--linkage", default="average",
                        choices=("average", "single", "complete", "ward", "weighted"),
                        help="hierarchical clustering linkage (default average)")
    parser.add_argument("--reference", default=None,
                        help="model the bar chart measures from (a name; default the first model)")
    parser.add_argument("--method", choices=("normal", "smooth"), default="normal",
                        help="deformation matrices: Sumner's closed form (default) or eq. 1")
    parser.add_argument("--smoothness", type=float, default=1.0,
                        help="w_s of eq. 1 with --method smooth (default 1)")
    parser.add_argument("--scale", choices=("area", "none"), default="area",
                        help="scale each model to the template's surface area first (default) or not")
    parser.add_argument("--area-weighted", action="store_true",
                        help="weight triangles by template area (resolution-independent) instead "
                             "of the paper's uniform stacking")
    parser.add_argument("--json", action="store_true", help="print the JSON report on stdout")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="MESH:PAIRS wraps run at once, each in its own process (default 1)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="run the MESH:PAIRS wraps as tasks of a Dask distributed cluster "
                             "(tcp://HOST:PORT, or local:N for N processes here; pip install "
                             "\"dask[distributed]\"), the results sent back here")
    parser.add_argument("--retries", type=int, default=None, metavar="K",
                        help="with --scheduler: runs again of a task that failed (default 2)")
    add_axes_arguments(parser)


def needs_blender(args):
    from ..services.analysis import split_model_spec
    from ..services.meshfiles import is_blend_spec

    return any(is_blend_spec(spec) for spec in
               [args.template, *(split_model_spec(m)[0] for m in args.models)])


def options_of(args):
    """The :class:`services.analysis.AnalysisOptions` the arguments ask for, checked."""
    from ..services.analysis import AnalysisOptions

    options = AnalysisOptions(
        components=args.components, descriptor=args.descriptor, scale=args.scale,
        groups=args.groups, group_distance=args.group_distance, linkage=args.linkage,
        method=args.method, smoothness=args.smoothness, area_weighted=args.area_weighted)
    return options.check(lambda field: "--" + field.replace("_", "-"))


def run(args):
    import numpy as np

    from ..services import analysis, batch, meshfiles, outputs

    start = time.perf_counter()
    if len(args.models) < 2:
        raise InputError(f"the analysis compares models: give at least 2, got {len(args.models)}")
    options = options_of(args)
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise InputError(f"--out {args.out}: exists and is not a folder")

    def log(message):
        if not args.json:
            print(message, file=sys.stderr)

    axes = axes_of(args)
    # Checked whether or not there is a wrap to run; one after another needs no runner.
    runner = batch.make_runner(args.jobs, args.scheduler, args.retries)
    if args.jobs == 1 and args.scheduler is None:
        runner = None
    template, F = meshfiles.load_checked(args.template, axes)
    specs = [analysis.split_model_spec(s) for s in args.models]
    names = analysis.unique_names([analysis.model_name(mesh) for mesh, _ in specs])
    reference = args.reference if args.reference is not None else names[0]
    if reference not in names:
        raise InputError(f"--reference {reference!r}: not one of the models ({', '.join(names)})")
    # Every file read or checked before the slow part (correspondence) starts:
    # the unified models here, the marker-pair files by wrap_models first.
    unified = {name: meshfiles.load_unified(mesh, template, F, args.template,
                                            advice="give MESH:PAIRS to wrap it", axes=axes)
               for (mesh, pairs), name in zip(specs, names) if pairs is None}
    to_wrap = [(mesh, pairs) for mesh, pairs in specs if pairs is not None]
    done = iter(analysis.wrap_models(args.template, template, F, to_wrap, axes, runner, log))
    models, wrapped = [], {}
    for (mesh, pairs), name in zip(specs, names):
        if pairs is None:
            models.append(unified[name])
        else:
            V, report = next(done)
            models.append(V)
            wrapped[name] = report
    os.makedirs(args.out, exist_ok=True)
    if wrapped:
        os.makedirs(os.path.join(args.out, "unified"), exist_ok=True)
        for name, V in zip(names, models):
            if name in wrapped:
                meshfiles.save_mesh(os.path.join(args.out, "unified", f"{name}.ply"), V, template,
                                    axes)

    result = analysis.analyze(template.V, F, np.stack(models), names, options)
    for note in result.pca.notes:
        print(f"dmorph analyze: note: {note}", file=sys.stderr)

    paths = analysis.write_files(result, args.out, reference)
    ref = result.index(reference)
    seconds = time.perf_counter() - start
    report = {
        "template": args.template,
        "models": names,
        "descriptor": args.descriptor,
        "method": args.method,
        "scale": args.scale,
        "components": result.pca.n_components,
        "components_requested": args.components,
        "explained_ratio": [round(float(r), 6) for r in result.pca.explained_ratio],
        "reference": reference,
        "distances_to_reference": {n: float(d) for n, d in zip(names, result.distances[ref])},
        "nearest": {n: names[int(j)] for n, j in zip(names, result.neighbours)},
        "groups": result.group_lists(),
        "correspondence": wrapped,
        "notes": result.pca.notes,
        "files": {k: os.path.abspath(v) for k, v in paths.items()},
        "seconds": round(seconds, 3),
    }
    paths["report.json"] = os.path.join(args.out, "report.json")
    report["files"]["report.json"] = os.path.abspath(paths["report.json"])
    outputs.write_json(paths["report.json"], report, indent=2, default=float)
    if args.json:
        json.dump(report, sys.stdout, default=float)
        print()
    else:
        explained = sum(result.pca.explained_ratio)
        print(f"{len(names)} models, {result.pca.n_components} components carrying "
              f"{100 * explained:.1f}% of the variance ({args.descriptor} descriptor)")
        width = max(len(n) for n in names)
        for i, name in enumerate(names):
            j = int(result.neighbours[i])
            print(f"  {name:<{width}}  group {int(result.groups[i])}  nearest {names[j]} "
                  f"({result.distances[i, j]:.4g})  to {reference}: {result.distances[ref, i]:.4g}")
        print("groups: " + "; ".join(", ".join(g) for g in result.group_lists()))
        print(f"wrote {args.out} in {seconds:.2f} s")
    return 0
