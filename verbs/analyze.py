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

examples:
  dmorph analyze --template horse.off --out result cat.off:cat.pairs dog.off:dog.pairs
  dmorph analyze --template base.obj --out result a.obj b.obj c.obj --descriptor matrix --groups 2
"""

import json
import os
import sys
import time

import numpy as np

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


def split_model_spec(spec):
    """'cat.off:cat.pairs' -> ('cat.off', 'cat.pairs'); 'cat.off' -> ('cat.off', None).

    A ``file.blend:Object`` spec (optionally followed by ``:PAIRS``) and a
    Windows drive letter are not taken for a pairs file.
    """
    head, sep, tail = spec.rpartition(":")
    if not sep or not head or not tail:
        return spec, None
    if head.lower().endswith(".blend"):
        return spec, None          # file.blend:Object
    if len(head) == 1 and head.isalpha() and tail[:1] in ("\\", "/"):
        return spec, None          # C:\models\cat.obj
    return head, tail


def model_name(mesh_spec):
    """The name a model goes by in tables: its file stem, or the Blender object's name."""
    from .meshio import split_blend_spec

    path, object_name = split_blend_spec(mesh_spec)
    if object_name is not None:
        return object_name
    return os.path.splitext(os.path.basename(path))[0] or path


def unique_names(names):
    """Names made unique by a -2, -3… suffix on repeats, order kept."""
    seen, out = {}, []
    for name in names:
        if name in seen:
            seen[name] += 1
            candidate = f"{name}-{seen[name]}"
            while candidate in seen:
                seen[name] += 1
                candidate = f"{name}-{seen[name]}"
            name = candidate
        seen.setdefault(name, 1)
        out.append(name)
    return out


def _correspondence_module():
    from . import BadInput

    try:
        from ..core import correspond
    except ImportError as exc:
        raise BadInput("a MODEL:PAIRS needs correspondence (core/correspond.py), which this "
                       f"build does not have ({exc}); give unified models instead") from None
    return correspond


def wrap_model(template, F, mesh_spec, pairs_path, log=None):
    """The template wrapped onto ``mesh_spec`` through the marker pairs.

    Returns
    -------
    V : (n, 3) float64 array
        The unified model at the target's size, placed like the template:
        the rotation and translation of the markers' similarity are undone
        (so where the target stands does not enter the matrix descriptor),
        its scale is kept (so ``--scale none`` compares real sizes).
    report : dict
    """
    from . import BadInput
    from ..core.mesh import require_valid
    from .meshio import load_mesh

    correspond = _correspondence_module()
    if not os.path.isfile(pairs_path):
        raise BadInput(f"{pairs_path}: no such marker-pair file (for model {mesh_spec})")
    target = load_mesh(mesh_spec)
    F_target, _ = target.triangles()
    require_valid(target.V, F_target, mesh_spec)
    markers = correspond.check_markers(correspond.read_markers(pairs_path), len(template.V),
                                       len(target.V), pairs_path)
    if log:
        log(f"wrapping the template onto {mesh_spec} with {len(markers)} marker pairs…")
    result = correspond.correspond(template.V, F, target.V, F_target, markers,
                                   name="template", target_name=mesh_spec)
    _, R, t = result.similarity
    return (result.vertices - t) @ R, dict(result.report)


def run(args):
    from . import BadInput
    from ..core import analysis as core_analysis
    from ..core import chart
    from ..core.mesh import require_valid
    from .meshio import load_mesh, save_mesh

    start = time.perf_counter()
    if len(args.models) < 2:
        raise BadInput(f"the analysis compares models: give at least 2, got {len(args.models)}")
    if args.components < 1:
        raise BadInput(f"--components must be at least 1, got {args.components}")
    if args.groups is not None and args.group_distance is not None:
        raise BadInput("give --groups or --group-distance, not both")
    if args.groups is not None and args.groups < 1:
        raise BadInput(f"--groups must be at least 1, got {args.groups}")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise BadInput(f"--out {args.out}: exists and is not a folder")

    def log(message):
        if not args.json:
            print(message, file=sys.stderr)

    template = load_mesh(args.template)
    F, _ = template.triangles()
    require_valid(template.V, F, args.template)

    specs = [split_model_spec(s) for s in args.models]
    names = unique_names([model_name(mesh) for mesh, _ in specs])
    reference = args.reference if args.reference is not None else names[0]
    if reference not in names:
        raise BadInput(f"--reference {reference!r}: not one of the models ({', '.join(names)})")
    # Check every file before the slow part (correspondence) starts.
    for mesh, pairs in specs:
        if pairs is not None and not os.path.isfile(pairs):
            raise BadInput(f"{pairs}: no such marker-pair file (for model {mesh})")
    if any(pairs is not None for _, pairs in specs):
        _correspondence_module()

    models, wrapped = [], {}
    for (mesh, pairs), name in zip(specs, names):
        if pairs is None:
            model = load_mesh(mesh)
            if len(model.V) != len(template.V):
                raise BadInput(f"{mesh}: has {len(model.V)} vertices, the template {args.template} "
                               f"has {len(template.V)}; a model without a marker-pair file must "
                               "be a unified model of the template (give MESH:PAIRS to wrap it)")
            require_valid(model.V, F, mesh)
            models.append(model.V)
        else:
            V, report = wrap_model(template, F, mesh, pairs, log)
            models.append(V)
            wrapped[name] = report
    os.makedirs(args.out, exist_ok=True)
    if wrapped:
        os.makedirs(os.path.join(args.out, "unified"), exist_ok=True)
        for name, V in zip(names, models):
            if name in wrapped:
                save_mesh(os.path.join(args.out, "unified", f"{name}.ply"), V, template)

    options = {"w_s": args.smoothness} if args.method == "smooth" else {}
    try:
        result = core_analysis.analyze(
            template.V, F, np.stack(models), names, n_components=args.components,
            descriptor=args.descriptor, method=args.method, scale=args.scale,
            area_weighted=args.area_weighted, groups=args.groups,
            group_distance=args.group_distance, linkage_method=args.linkage, **options)
    except core_analysis.AnalysisError as exc:
        raise BadInput(str(exc)) from None
    for note in result.pca.notes:
        print(f"dmorph analyze: note: {note}", file=sys.stderr)

    paths = core_analysis.write_tables(args.out, result, reference)
    ref = result.index(reference)
    paths.update(chart.analysis_charts(args.out, result, reference))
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
    with open(paths["report.json"], "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=2, default=float)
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
