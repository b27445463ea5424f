# SPDX-License-Identifier: GPL-3.0-or-later
"""Wrap TEMPLATE onto TARGET by marker-guided non-rigid ICP (eq. 9).

The output is a unified model: the template's vertices, faces and vertex
order, shaped like the target. Markers are pairs of 0-based vertex indices,
template first, one pair a line ('12 345', '12, 345' or '12:345'; '#'
comments; a first line with only the pair count is checked). The summary
line gives the mean and largest distance to the target and the marker
residuals, all in percent of the target's bounding-box diagonal, and the
shares of vertices matched and of triangles flipped. The output file is written only when the
whole fit has finished, so an interrupted run leaves nothing behind.

examples:
  dmorph correspond horse.obj camel.obj --markers horse_camel.txt --out camel_unified.obj
  dmorph correspond cat.off lion.off --markers cat_lion.cons --out lion.ply --json
  dmorph correspond a.obj b.obj --markers m.txt --out b.obj --frame template
  dmorph correspond cat.obj dog.obj lion.obj --markers {stem}.txt --out-dir unified --jobs 2

Many targets: give --out-dir DIR (DIR/<target stem><suffix>) or an --out with
'{stem}' in it; --markers and --report may hold '{stem}' too (one marker file
per target). --jobs N runs N targets at once (in separate processes on Linux,
threads elsewhere). A target that fails does not stop the others; the exit
code is the worst of them.

The paper's method as written: --schedule paper --max-angle 90 --reverse 0.
"""

import json
import os
import sys

from ..core.errors import InputError
from . import Progress, add_axes_arguments, axes_of, output_folder, warn

HELP = "wrap a template onto a target mesh (marker-guided non-rigid ICP)"


def add_arguments(parser):
    parser.add_argument("template", help="template mesh (OBJ, PLY, OFF, STL or file.blend:Object)")
    parser.add_argument("targets", nargs="+", metavar="TARGET",
                        help="target mesh(es) (any topology and vertex count)")
    parser.add_argument("--markers", required=True, metavar="FILE",
                        help="marker pairs: template vertex, target vertex per line (0-based); "
                             "'{stem}' is replaced by each target's file stem")
    out = parser.add_mutually_exclusive_group(required=True)
    out.add_argument("--out",
                     help="output mesh with the template's topology (OBJ, PLY or OFF); with "
                          "several targets it must contain '{stem}'")
    out.add_argument("--out-dir", metavar="DIR",
                     help="write each result to DIR/<target stem><--suffix>")
    parser.add_argument("--suffix", default=".obj", choices=(".obj", ".ply", ".off"),
                        help="file type of the --out-dir results (default .obj)")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="targets solved at once, each in its own process on Linux, in "
                             "threads elsewhere (default 1)")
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
    parser.add_argument("--rigidity", type=float, default=0.0, metavar="W",
                        help="hold each triangle's map near a rotation, for targets that are "
                             "poses of the template's own body (default 0; 1 with --iterations 8 "
                             "took SCAPE's true error from 0.69%% to 0.45%%); a shape that is "
                             "not a pose of the template fits worse")
    parser.add_argument("--no-align", action="store_true",
                        help="do not move the template onto the target by the markers first")
    parser.add_argument("--report", metavar="FILE",
                        help="also write the fit report as JSON ('{stem}' allowed; several "
                             "targets without it: one file with the list of reports)")
    parser.add_argument("--json", action="store_true",
                        help="print the report as JSON on stdout (a list for several targets)")
    parser.add_argument("--verbose", action="store_true", help="progress lines on stderr")
    add_axes_arguments(parser)


def needs_blender(args):
    from ..services.meshfiles import is_blend_spec

    return any(is_blend_spec(spec) for spec in [args.template, *args.targets])


def _stem(path):
    """File stem of a mesh argument ('a/dog.off' -> 'dog'; 'x.blend:Dog' -> 'Dog')."""
    from ..services.meshfiles import split_blend_spec

    path, name = split_blend_spec(path)
    return name if name is not None else os.path.splitext(os.path.basename(path))[0]


def plan_targets(args):
    """(target, out, markers, report) per target, checked for clashes.

    Returns
    -------
    list of dict
    """
    if args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {args.jobs}")
    many = len(args.targets) > 1
    if args.out is not None and many and "{stem}" not in args.out:
        raise InputError(f"--out {args.out}: several targets need '{{stem}}' in --out, "
                         "or --out-dir")
    stems = [_stem(t) for t in args.targets]
    clash = sorted({s for s in stems if stems.count(s) > 1})
    if clash:
        raise InputError(f"several targets have the stem {clash}: their outputs would collide")
    plans = []
    for target, stem in zip(args.targets, stems):
        out = (os.path.join(args.out_dir, stem + args.suffix) if args.out is None
               else args.out.replace("{stem}", stem))
        report = args.report.replace("{stem}", stem) if args.report and "{stem}" in args.report \
            else (args.report if not many else None)
        plans.append({"target": target, "out": out,
                      "markers": args.markers.replace("{stem}", stem), "report": report})
    return plans


def options_of(args):
    """The :class:`services.correspond.CorrespondOptions` the arguments ask for, checked."""
    from ..services.correspond import CorrespondOptions

    options = CorrespondOptions(
        schedule=args.schedule, iterations=args.iterations, max_angle=args.max_angle,
        max_distance=args.max_distance, reverse=args.reverse, rigidity=args.rigidity,
        frame=args.frame, align=not args.no_align)
    return options.check(lambda field: "--" + field.replace("_", "-"))


def run(args):
    plans = plan_targets(args)
    options_of(args)
    axes_of(args)
    if args.out_dir is None:
        return _run(args, plans)
    with output_folder(args.out_dir):
        return _run(args, plans)


def _run(args, plans):
    if len(plans) == 1:
        correspond_one(args, **plans[0])
        return 0
    settings = {k: v for k, v in vars(args).items() if not k.startswith("_")}
    progress = Progress("correspond", len(plans))
    results = [None] * len(plans)
    if args.jobs == 1:
        for k, plan in enumerate(plans):
            results[k] = _job(settings, plan)
            progress.step(_summary(results[k]))
    else:
        import concurrent.futures

        from ..services.workers import stop_pool

        with executor(min(args.jobs, len(plans))) as pool:
            try:
                futures = {pool.submit(_job, settings, plan): k for k, plan in enumerate(plans)}
                for future in concurrent.futures.as_completed(futures):
                    k = futures[future]
                    try:
                        results[k] = future.result()
                    except Exception as exc:  # noqa: BLE001 - a worker that died
                        results[k] = {"target": plans[k]["target"], "status": 1,
                                      "error": f"failed: {type(exc).__name__}: {exc}"}
                    progress.step(_summary(results[k]))
            except BaseException:  # a signal or Ctrl-C: the workers go too, writing nothing
                stop_pool(pool)
                raise
    reports = [r.get("report") for r in results]
    if args.report and "{stem}" not in args.report:
        from ..services.outputs import write_json

        write_json(args.report, [r for r in reports if r is not None], indent=1)
    if args.json:
        json.dump([r["report"] if r["status"] == 0 else
                   {"target": r["target"], "error": r["error"]} for r in results], sys.stdout)
        print()
    for r in results:
        if r["status"] == 0:
            if not args.json:
                print(r["line"])
        else:
            print(f"dmorph correspond: {r['target']}: {r['error']}", file=sys.stderr)
    return max(r["status"] for r in results)


def executor(jobs, platform=None):
    """The pool ``--jobs`` runs targets on.

    Processes where they can be forked (Linux): each target in its own
    interpreter, no GIL shared. Threads elsewhere: a spawned worker (macOS,
    Windows) starts a fresh interpreter that must import this module again,
    by a path (``bl_ext.<repo>.deformation_morph``) that only Blender's own
    start-up puts on ``sys.path``; the core's heavy parts (numpy, scipy's
    k-d trees, the factorisations) run in C, so threads still overlap.
    """
    import concurrent.futures
    import multiprocessing

    from ..services.workers import start_worker

    platform = sys.platform if platform is None else platform
    if platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods():
        # Each worker dies with this process and writes nothing after it (services.workers).
        return concurrent.futures.ProcessPoolExecutor(
            max_workers=jobs, mp_context=multiprocessing.get_context("fork"),
            initializer=start_worker, initargs=(os.getpid(),))
    return concurrent.futures.ThreadPoolExecutor(max_workers=jobs)


def _summary(result):
    return (f"{result['target']} -> {result['report']['out']}" if result["status"] == 0
            else f"{result['target']}: {result['error']}")


def _job(settings, plan):
    """One target in a worker: the report and summary line, or the error and exit code."""
    import argparse
    import io

    args = argparse.Namespace(**settings)
    args.json = False
    line = io.StringIO()
    try:
        report = correspond_one(args, **plan, stdout=line, prefix=f"{plan['target']}: ")
    except InputError as exc:
        return {"target": plan["target"], "status": 2, "error": f"error: {exc}"}
    except Exception as exc:  # noqa: BLE001 - reported with the others
        return {"target": plan["target"], "status": 1,
                "error": f"failed: {type(exc).__name__}: {exc}"}
    return {"target": plan["target"], "status": 0, "report": report,
            "line": line.getvalue().rstrip("\n")}


def summary_line(out, target, fit):
    """The one line a wrap prints: every distance in one unit (percent of the
    target's bounding-box diagonal), with the shares matched and flipped."""
    return (f"wrote {out}: {fit['vertices']} vertices wrapped onto {target} in "
            f"{fit['seconds']:.2f} s; in % of the target's diagonal "
            f"({fit['target_diagonal']:.4g}): distance to the target mean "
            f"{100 * fit['mean_distance_rel']:.3f}, max {100 * fit['max_distance_rel']:.3f}; "
            f"markers off by {100 * fit['marker_mean_rel']:.3f} mean, "
            f"{100 * fit['marker_max_rel']:.3f} max ({fit['markers']} pairs); "
            f"{100 * fit['matched']:.1f}% of vertices matched, "
            f"{100 * fit['flipped']:.2f}% of triangles flipped")


def correspond_one(args, target, out, markers, report=None, stdout=None, prefix=""):
    """Wrap the template onto one target and write ``out`` (and ``report``).

    Parameters
    ----------
    args : argparse.Namespace
        The verb's options (template, schedule, weights, ...).
    target, out, markers : str
        Target mesh, output mesh and marker file of this run.
    report : str, optional
        Where to write the fit report as JSON.
    stdout : file, optional
        Where the summary line (or ``--json`` report) goes.
    prefix : str
        Put before the ``--verbose`` progress lines (the target, in batches).

    Returns
    -------
    dict
        The fit report.
    """
    from ..services import meshfiles
    from ..services.correspond import wrap_files
    from ..services.outputs import check_output

    stdout = sys.stdout if stdout is None else stdout
    meshfiles.check_output(out, "--out")
    if report:
        check_output(report, "--report")
    options = options_of(args)
    if not os.path.isfile(markers):
        raise InputError(f"{markers}: no such marker file")

    def progress(fraction, message):
        if args.verbose:
            print(f"{prefix}[{100 * fraction:5.1f}%] {message}", file=sys.stderr, flush=True)

    fit = wrap_files(args.template, target, markers, out, options, progress=progress,
                     advice="or give --no-align", axes=axes_of(args))
    warn("correspond", [f"{prefix}{w}" for w in fit["warnings"]])
    if report:
        from ..services.outputs import write_json

        write_json(report, fit, indent=1)
    if args.json:
        json.dump(fit, stdout)
        print(file=stdout)
    else:
        print(summary_line(out, target, fit), file=stdout)
    return fit
