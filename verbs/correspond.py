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
  dmorph correspond cat.obj scans/*.ply --markers {stem}.txt --out-dir /shared/unified \
      --scheduler tcp://head:8786 --resume --batch-report /shared/batch.json

Many targets: give --out-dir DIR (DIR/<target stem><suffix>) or an --out with
'{stem}' in it; --markers and --report may hold '{stem}' too (one marker file
per target). --jobs N runs N targets at once (in separate processes on Linux,
threads elsewhere). A target that fails does not stop the others; the exit
code is the worst of them.

On a Dask cluster (pip install "dask[distributed]"): --scheduler tcp://HOST:PORT
sends one task per target to a running scheduler, --scheduler local:N starts N
worker processes here. Workers need this package, numpy and scipy, never
Blender, and read the inputs and write the outputs (whole or not at all) at the
same absolute paths: a shared folder. --gather brings each result back to be
written here instead. A task whose worker dies runs again on another; --retries
K (default 2) reruns a task that failed other than by bad input. --resume skips
targets whose output is complete and newer than its inputs; --batch-report
FILE.json (and FILE.csv) lists every target: done, skipped or failed and why,
seconds, worker, fit figures.

The wrap pairs points whose normals agree, so it refuses a template and a
target that face opposite ways (one wound inside out: 'dmorph check' says
which way each faces), unless --flip-target; and it refuses a result in which
less than --min-matched (0.85) of the template matched the target (markers on
the wrong places, a target inside out that could not be told so): exit 2,
nothing written.

The paper's method as written: --schedule paper --max-angle 90 --reverse 0.
"""

import json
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
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="send one task per target to a Dask distributed scheduler "
                             "(tcp://HOST:PORT), or local:N for a cluster of N processes here; "
                             "workers write --out-dir, a shared folder (needs "
                             "'pip install \"dask[distributed]\"')")
    parser.add_argument("--retries", type=int, default=None, metavar="K",
                        help="with --scheduler: runs again of a task that failed other than "
                             "by bad input, and for local:N of a task whose worker died "
                             "(default 2)")
    parser.add_argument("--gather", action="store_true",
                        help="with --scheduler: workers send each result back and it is "
                             "written here (the inputs must still be readable on them)")
    parser.add_argument("--resume", action="store_true",
                        help="skip targets whose output is complete (the template's vertex "
                             "count) and newer than the template, the target and its markers")
    parser.add_argument("--batch-report", metavar="FILE.json",
                        help="write every target's status (done, skipped, failed and why), "
                             "seconds, worker and fit figures to FILE.json and FILE.csv")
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
    parser.add_argument("--flip-target", action="store_true",
                        help="wind the target's faces the other way round for the wrap (its "
                             "file is not changed): for a target whose normals face otherwise "
                             "than the template's, which the wrap refuses")
    parser.add_argument("--min-matched", type=float, default=0.85, metavar="SHARE",
                        help="refuse a result (exit 2, nothing written) in which less than "
                             "this share of the template's vertices matched the target "
                             "(default 0.85; every real wrap measured matched 0.97 or more, "
                             "failed ones 0.75 or less); lower it for a partial scan")
    parser.add_argument("--report", metavar="FILE",
                        help="also write the fit report as JSON ('{stem}' allowed; several "
                             "targets without it: one file with the list of reports)")
    parser.add_argument("--json", action="store_true",
                        help="print the report as JSON on stdout (a list for several targets)")
    parser.add_argument("--verbose", action="store_true", help="progress lines on stderr")
    add_axes_arguments(parser)


def needs_blender(args):
    from ..services.meshfiles import is_blend_spec

    # Cluster workers read mesh files only: the batch refuses a .blend there itself.
    return args.scheduler is None and any(is_blend_spec(spec)
                                          for spec in [args.template, *args.targets])


def plan_targets(args):
    """The :class:`services.batch.Target` of each target, checked for clashes.

    Returns
    -------
    list of services.batch.Target
    """
    from ..services.batch import plan_targets

    return plan_targets(args.targets, args.markers, args.out, args.out_dir, args.suffix,
                        args.report)


def options_of(args):
    """The :class:`services.correspond.CorrespondOptions` the arguments ask for, checked."""
    from ..services.correspond import CorrespondOptions

    options = CorrespondOptions(
        schedule=args.schedule, iterations=args.iterations, max_angle=args.max_angle,
        max_distance=args.max_distance, reverse=args.reverse, rigidity=args.rigidity,
        frame=args.frame, align=not args.no_align, flip_target=args.flip_target,
        min_matched=args.min_matched)
    return options.check(lambda field: "--" + field.replace("_", "-"))


def runner_of(args):
    """The runner ``--jobs`` or ``--scheduler`` asks for, the batch options
    checked (:func:`services.batch.make_runner`)."""
    from ..services.batch import make_runner

    if args.gather and args.scheduler is None:
        raise InputError("--gather needs --scheduler")
    return make_runner(args.jobs, args.scheduler, args.retries)


def run(args):
    runner = runner_of(args)
    plans = plan_targets(args)
    options_of(args)
    axes_of(args)
    if args.out_dir is None:
        return _run(args, plans, runner)
    with output_folder(args.out_dir):
        return _run(args, plans, runner)


def _batch(args):
    """Whether the run goes through the batch service (any target count)."""
    return bool(args.scheduler or args.resume or args.batch_report)


def _run(args, plans, runner):
    if len(plans) == 1 and not _batch(args):
        correspond_one(args, plans[0])
        return 0
    import time

    from ..services import batch

    if args.batch_report:
        batch.check_batch_report(args.batch_report)
    spec = batch.WrapSpec(args.template, options_of(args), axes_of(args), gather=args.gather,
                          verbose=args.verbose, advice="or give --no-align")
    progress = Progress("correspond", len(plans))

    def on_result(result):
        if result.status == batch.DONE:
            warn("correspond", [f"{result.target}: {w}" for w in result.fit["warnings"]])
        progress.step(_summary(result))

    start = time.perf_counter()
    results = batch.run_batch(spec, plans, runner, resume=args.resume, on_result=on_result)
    wall = time.perf_counter() - start
    if args.batch_report:
        batch.write_batch_report(args.batch_report, results, template=args.template,
                                 scheduler=runner.scheduler, workers=runner.workers,
                                 wall_seconds=round(wall, 4))
    reports = [r.fit for r in results if r.status == batch.DONE]
    if args.report and "{stem}" not in args.report and len(plans) > 1:
        from ..services.outputs import write_json

        write_json(args.report, reports, indent=1)
    if args.json:
        json.dump([_json_entry(r) for r in results], sys.stdout)
        print()
    for r in results:
        if r.status == batch.FAILED:
            print(f"dmorph correspond: {r.target}: {r.error}", file=sys.stderr)
        elif not args.json:
            print(summary_line(r.out, r.target, r.fit) if r.status == batch.DONE else
                  f"skipped {r.out}: complete and newer than {r.target}, its markers and the "
                  "template (--resume)")
    return max(r.code for r in results)


def _json_entry(result):
    """A target's entry in the ``--json`` list: its fit report, or what became of it."""
    if result.status == "done":
        return result.fit
    entry = {"target": result.target, "out": result.out, "status": result.status}
    return dict(entry, error=result.error) if result.error else entry


def _summary(result):
    where = f" on {result.worker}" if result.worker else ""
    if result.status == "done":
        return f"{result.target} -> {result.out}{where}"
    if result.status == "skipped":
        return f"{result.target}: skipped, {result.out} is complete"
    return f"{result.target}: {result.error}"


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


def correspond_one(args, plan):
    """Wrap the template onto one target, write its output (and report) and
    print its summary line or, ``--json``, its report.

    Parameters
    ----------
    args : argparse.Namespace
        The verb's options (template, schedule, weights, ...).
    plan : services.batch.Target
        The target, its output, marker file and report.

    Returns
    -------
    dict
        The fit report.
    """
    from ..services.batch import WrapSpec, wrap_one
    from ..services.outputs import check_output, write_json

    if plan.report:
        check_output(plan.report, "--report")
    spec = WrapSpec(args.template, options_of(args), axes_of(args), verbose=args.verbose,
                    advice="or give --no-align")
    fit, _ = wrap_one(spec, plan)
    warn("correspond", fit["warnings"])
    if plan.report:
        write_json(plan.report, fit, indent=1)
    if args.json:
        json.dump(fit, sys.stdout)
        print()
    else:
        print(summary_line(plan.out, plan.target, fit))
    return fit
