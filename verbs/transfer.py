# SPDX-License-Identifier: GPL-3.0-or-later
"""Carry a source's poses onto a target of another topology (deformation transfer).

Two ways:

  dmorph transfer SOURCE TARGET --markers PAIRS --poses POSE [POSE ...] --out-dir DIR
      SOURCE is the source at rest, each POSE the source in a pose (its
      vertices, in its order), TARGET a mesh of any topology. Writes
      DIR/<pose stem>.obj: the target in each pose, its own vertices, faces
      and vertex order. No Blender is needed (unless an argument is a
      file.blend:Object).

  dmorph transfer SOURCE.blend:Object TARGET.blend:Object [--markers PAIRS] --out OUT.blend
      The source object's shape keys become shape keys of the target object
      (same names, relative keys, ranges, values, vertex groups, drivers),
      saved as OUT.blend (the target's file with the keys; the inputs are not
      touched). Without --markers the marker.* vertex groups both objects
      share are the markers. --keys picks keys, --mirror splits each into
      .L and .R halves.

Markers are pairs of 0-based vertex indices, source first, one pair a line
(as for 'dmorph correspond'). The source is wrapped onto the target once
(the marker-guided correspondence), the target's system is factored once,
and every pose is one right-hand side; nothing is written until every pose
is solved, so a bad pose (another vertex count, NaNs) or an interrupted run
leaves nothing behind.

examples:
  dmorph transfer horse.obj camel.obj --markers horse_camel.txt --poses horse-0*.obj --out-dir camel
  dmorph transfer cat.blend:Cat dog.blend:Dog --out dog_keys.blend --keys 'brow*' --mirror plane

There is no --jobs: one target per run, and its poses are one batched solve.
"""

import json
import os
import sys

from ..core.errors import InputError
from . import add_axes_arguments, axes_of, output_folder, warn

HELP = "carry a source's poses or shape keys onto a mesh of another topology"


def add_arguments(parser):
    parser.add_argument("source", help="source at rest (OBJ, PLY, OFF, STL or file.blend:Object "
                                       "with shape keys)")
    parser.add_argument("target", help="target mesh of any topology (or file.blend:Object)")
    parser.add_argument("--markers", metavar="FILE", default="",
                        help="marker pairs: source vertex, target vertex per line (0-based); "
                             "optional for .blend objects sharing marker.* vertex groups")
    parser.add_argument("--poses", nargs="+", metavar="POSE", default=[],
                        help="the source in other poses (mesh files with its vertex order)")
    out = parser.add_mutually_exclusive_group(required=True)
    out.add_argument("--out-dir", metavar="DIR",
                     help="write DIR/<pose stem><--suffix> per pose (mesh files)")
    out.add_argument("--out", metavar="OUT.blend",
                     help="the target's file with the transferred keys (.blend objects)")
    parser.add_argument("--suffix", default=".obj", choices=(".obj", ".ply", ".off"),
                        help="file type of the --out-dir results (default .obj)")
    parser.add_argument("--keys", nargs="+", metavar="KEY", default=[],
                        help="source keys to transfer, names or patterns ('brow*'); default all")
    parser.add_argument("--quality", choices=("accurate", "fast"), default="accurate",
                        help="the wrap: accurate (rigidity 1, 8 iterations) or fast (1 "
                             "iteration, 4-5 times less time)")
    parser.add_argument("--frame", choices=("world", "markers"), default="world",
                        help="world: source and target stand in one frame (default); markers: "
                             "turn the deformations by the markers' rotation")
    parser.add_argument("--mirror", choices=("none", "plane", "group"), default="none",
                        help="split each key into .L and .R halves (.blend objects only)")
    parser.add_argument("--mirror-axis", choices=("x", "y", "z"), default="x",
                        help="normal of the splitting plane through the target's origin "
                             "(default x; its + side is .L)")
    parser.add_argument("--seam", type=float, default=0.05, metavar="SHARE",
                        help="width of the smooth seam, a share of the target's diagonal "
                             "(default 0.05)")
    parser.add_argument("--mirror-group", default="", metavar="GROUP",
                        help="vertex group of the target whose weight goes to .L")
    parser.add_argument("--min-matched", type=float, default=0.85, metavar="SHARE",
                        help="refuse (exit 2, nothing written) a wrap in which less than this "
                             "share of the source's vertices matched the target (default 0.85, "
                             "as for 'dmorph correspond'); lower it for a partial target")
    parser.add_argument("--report", metavar="FILE", help="also write the report as JSON")
    parser.add_argument("--json", action="store_true", help="print the report as JSON on stdout")
    add_axes_arguments(parser)
    parser.add_argument("--verbose", action="store_true", help="progress lines on stderr")


def needs_blender(args):
    from ..services.meshfiles import is_blend_spec

    return any(is_blend_spec(spec) for spec in [args.source, args.target, *args.poses])


def options_of(args):
    """The :class:`services.transfer.TransferOptions` the arguments ask for, checked."""
    from ..services.transfer import TransferOptions

    options = TransferOptions(keys=tuple(args.keys), quality=args.quality, frame=args.frame,
                              mirror=args.mirror, mirror_axis=args.mirror_axis, seam=args.seam,
                              mirror_group=args.mirror_group, min_matched=args.min_matched)
    return options.check(lambda field: "--" + field.replace("_", "-"))


def _check_files_mode(args):
    if args.out_dir is None:
        raise InputError("--out OUT.blend is for SOURCE.blend:Object TARGET.blend:Object; "
                         "for mesh files give --out-dir DIR")
    if not args.poses:
        raise InputError("give the source's poses to transfer: --poses POSE [POSE ...]")
    if not args.markers:
        raise InputError("--markers: mesh files need a marker pair file")
    if args.keys or args.mirror != "none":
        raise InputError("--keys and --mirror are for shape keys of .blend objects")


def run(args):
    from ..services.meshfiles import is_blend_spec

    blend = is_blend_spec(args.source) and is_blend_spec(args.target) and not args.poses
    options = options_of(args)
    if args.markers and not os.path.isfile(args.markers):
        raise InputError(f"{args.markers}: no such marker file")

    def progress(fraction, message):
        if args.verbose:
            print(f"[{100 * fraction:5.1f}%] {message}", file=sys.stderr, flush=True)

    if blend:
        if args.out is None:
            raise InputError("SOURCE.blend:Object TARGET.blend:Object write --out OUT.blend")
        report = _transfer_keys(args, options, progress)
        line = (f"wrote {report['out']}: {len(report['keys'])} keys of {args.source} on "
                f"{args.target} ({len(report['updated'])} updated), {report['drivers']} drivers, "
                f"in {report['seconds_total']:.1f} s")
    else:
        _check_files_mode(args)
        from ..services.transfer import plan_outputs, transfer_files

        outs = plan_outputs(args.poses, args.out_dir, args.suffix)
        axes = axes_of(args)
        with output_folder(args.out_dir):
            report = transfer_files(args.source, args.target, args.markers, args.poses, outs,
                                    options, progress=progress, axes=axes)
        line = (f"wrote {len(outs)} poses of {args.target} to {args.out_dir} in "
                f"{report['seconds_total']:.2f} s (correspondence {report['seconds']:.2f} s, "
                f"set-up {report['setup_seconds']:.2f} s, "
                f"{1000 * report['solve_seconds'] / len(outs):.1f} ms a pose); "
                f"{report['unpaired']} target triangles without a facing source triangle")
    warn("transfer", report["warnings"])
    if args.report:
        from ..services.outputs import write_json

        write_json(args.report, report, indent=1)
    if args.json:
        json.dump(report, sys.stdout)
        print()
    else:
        print(line)
    return 0


def _transfer_keys(args, options, progress):
    from ..services.transfer_file import transfer_blend
    from . import stdout_to_stderr

    with stdout_to_stderr():
        return transfer_blend(args.source, args.target, args.markers, args.out, options,
                              progress=progress)
