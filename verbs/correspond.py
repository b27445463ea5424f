# SPDX-License-Identifier: GPL-3.0-or-later
"""Wrap TEMPLATE onto TARGET by marker-guided non-rigid ICP (eq. 9).

The output is a unified model: the template's vertices, faces and vertex
order, shaped like the target. Markers are pairs of 0-based vertex indices,
template first, one pair a line ('12 345', '12, 345' or '12:345'; '#'
comments; a first line with only the pair count is checked). The fit report
gives the mean and largest distance to the target, the share of vertices
matched and the marker residuals. The output file is written only when the
whole fit has finished, so an interrupted run leaves nothing behind.

examples:
  dmorph correspond horse.obj camel.obj --markers horse_camel.txt --out camel_unified.obj
  dmorph correspond cat.off lion.off --markers cat_lion.cons --out lion.ply --json
  dmorph correspond a.obj b.obj --markers m.txt --out b.obj --frame template

The paper's method as written: --schedule paper --max-angle 90 --reverse 0.
"""

import json
import os
import sys
import time

HELP = "wrap a template onto a target mesh (marker-guided non-rigid ICP)"


def add_arguments(parser):
    parser.add_argument("template", help="template mesh (OBJ, PLY, OFF, STL or file.blend:Object)")
    parser.add_argument("target", help="target mesh (any topology and vertex count)")
    parser.add_argument("--markers", required=True, metavar="FILE",
                        help="marker pairs: template vertex, target vertex per line (0-based)")
    parser.add_argument("--out", required=True,
                        help="output mesh with the template's topology (OBJ, PLY or OFF)")
    parser.add_argument("--frame", choices=("target", "template"), default="target",
                        help="put the result where the target is (default) or map it back by the "
                             "inverse of the markers' similarity, to where the template is")
    parser.add_argument("--schedule", choices=("default", "paper"), default="default",
                        help="weights: the measured default, or the paper's own (w_C 1 to 50 in "
                             "four steps); see core/correspond.py")
    parser.add_argument("--iterations", type=int, default=4, metavar="N",
                        help="ICP iterations per weight level of the default schedule: more is "
                             "slower and a little more accurate (default 4)")
    parser.add_argument("--max-angle", type=float, default=60.0, metavar="DEG",
                        help="closest pairs whose normals differ more are ignored (default 60; "
                             "the paper's 90 lets thin parts snap to their far side)")
    parser.add_argument("--max-distance", type=float, default=None, metavar="SHARE",
                        help="ignore closest pairs farther than this share of the target's "
                             "bounding-box diagonal (default: no limit)")
    parser.add_argument("--reverse", type=float, default=1.0,
                        help="weight of the target-to-template pull that brings extremities "
                             "in (default 1, 0 for the paper's one-way closest points)")
    parser.add_argument("--no-align", action="store_true",
                        help="do not move the template onto the target by the markers first")
    parser.add_argument("--report", metavar="FILE", help="also write the fit report as JSON")
    parser.add_argument("--json", action="store_true", help="print the report as JSON on stdout")
    parser.add_argument("--verbose", action="store_true", help="progress lines on stderr")


def run(args):
    from . import BadInput
    from ..core import correspond as core
    from ..core.mesh import require_valid
    from .meshio import ORDER_KEEPING_SUFFIXES, load_mesh, save_mesh

    start = time.perf_counter()
    suffix = os.path.splitext(args.out)[1].lower()
    if suffix not in ORDER_KEEPING_SUFFIXES:
        raise BadInput(f"--out {args.out}: must be {', '.join(ORDER_KEEPING_SUFFIXES)} (a format "
                       "that keeps the template's vertex order)")
    if not os.path.isdir(os.path.dirname(os.path.abspath(args.out))):
        raise BadInput(f"--out {args.out}: its folder does not exist")
    if args.max_distance is not None and not args.max_distance > 0:
        raise BadInput(f"--max-distance must be positive, got {args.max_distance}")
    if not 0 < args.max_angle <= 180:
        raise BadInput(f"--max-angle must be in (0, 180], got {args.max_angle}")
    if args.iterations < 1:
        raise BadInput(f"--iterations must be at least 1, got {args.iterations}")
    if not args.reverse >= 0:
        raise BadInput(f"--reverse must be 0 or more, got {args.reverse}")
    if not os.path.isfile(args.markers):
        raise BadInput(f"{args.markers}: no such marker file")

    template = load_mesh(args.template)
    F, _ = template.triangles()
    require_valid(template.V, F, args.template)
    target = load_mesh(args.target)
    F_target, _ = target.triangles()
    require_valid(target.V, F_target, args.target)
    markers = core.check_markers(core.read_markers(args.markers), len(template.V),
                                 len(target.V), args.markers)
    if len(markers) < 3 and not args.no_align:
        raise BadInput(f"{args.markers}: {len(markers)} marker pairs; aligning the template "
                       "needs at least 3 (or give --no-align)")

    def progress(fraction, message):
        if args.verbose:
            print(f"[{100 * fraction:5.1f}%] {message}", file=sys.stderr, flush=True)

    schedule = core.paper_schedule() if args.schedule == "paper" \
        else core.default_schedule(args.iterations)
    result = core.correspond(template.V, F, target.V, F_target, markers, schedule=schedule,
                             align="none" if args.no_align else "similarity",
                             max_angle=args.max_angle, max_distance=args.max_distance,
                             reverse=args.reverse, progress=progress,
                             name=args.template, target_name=args.target)
    V = result.in_template_frame() if args.frame == "template" else result.vertices

    # Write beside the destination, then rename: a reader never sees half a file.
    root, ext = os.path.splitext(args.out)
    partial = f"{root}.partial{ext}"
    try:
        save_mesh(partial, V, template)
        os.replace(partial, args.out)
    finally:
        if os.path.exists(partial):
            os.remove(partial)

    report = dict(result.report)
    scale, rotation, translation = result.similarity
    report.update({"out": args.out, "frame": args.frame, "schedule": args.schedule,
                   "similarity": {"scale": scale, "rotation": rotation.tolist(),
                                  "translation": translation.tolist()},
                   "seconds_total": round(time.perf_counter() - start, 4)})
    if args.report:
        with open(args.report, "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=1)
    if args.json:
        json.dump(report, sys.stdout)
        print()
    else:
        print(f"wrote {args.out}: {report['vertices']} vertices wrapped onto {args.target} in "
              f"{report['seconds']:.2f} s; distance to the target mean "
              f"{report['mean_distance_rel']:.2e}, max {report['max_distance_rel']:.2e} of its "
              f"diagonal; {100 * report['matched']:.1f}% of vertices matched; markers off by "
              f"{report['marker_mean']:.3g} on average ({report['markers']} pairs)")
    return 0
