# SPDX-License-Identifier: GPL-3.0-or-later
"""Drive a rigged model by a depth-image sequence and keyframe its armature.

RIG.blend holds an armature and a mesh bound to it (Armature modifier and
vertex groups named after the bones). DEPTH_DIR holds the frames, 16-bit
PNG in millimetres or float EXR in metres, in natural file-name order. The
camera is either typed in (--intrinsics, placed where the scene's camera
is, or at the world origin looking down -Z when there is none) or a camera
object of the file (--camera). Every frame is fitted starting from the
previous one (articulated ICP on point-to-plane distances with linear-blend
skinning, joint limits from Limit Rotation constraints) and keyed, and the
result is saved to OUT.blend; RIG.blend is not touched. EXR depths are read
as stored (an sRGB colour tag's encoding undone); a sequence that disagrees
with the rig (points at another scale than the model, the first frame far
from where the rig stands) is reported as warnings (stderr, and "warnings"
in the --json report).

examples:
  dmorph drive rig.blend frames/ --camera Kinect --out driven.blend
  dmorph drive rig.blend frames/ --intrinsics 525,525,319.5,239.5 --far 3.5 --out driven.blend
"""

import json
import os
import sys
import time

from ..core.errors import InputError
from . import Progress

HELP = "fit a rigged model to a depth-image sequence and keyframe its armature"


def add_arguments(parser):
    parser.add_argument("rig", metavar="RIG.blend",
                        help="file with the armature and its bound mesh")
    parser.add_argument("depth_dir", metavar="DEPTH_DIR",
                        help="folder of depth frames (.png mm, .exr m)")
    cam = parser.add_mutually_exclusive_group(required=True)
    cam.add_argument("--intrinsics", metavar="FX,FY,CX,CY",
                     help="pinhole intrinsics in pixels (camera placed at the scene camera)")
    cam.add_argument("--camera", metavar="NAME", help="camera object of RIG.blend")
    parser.add_argument("--out", required=True, metavar="OUT.blend",
                        help="where the keyed file goes")
    parser.add_argument("--armature", metavar="NAME",
                        help="armature object (default: the only one)")
    parser.add_argument("--mesh", metavar="NAME", help="bound mesh to fit (default: the largest)")
    parser.add_argument("--near", type=float, default=0.1, help="near cut in metres (default 0.1)")
    parser.add_argument("--far", type=float, default=10.0, help="far cut in metres (default 10)")
    parser.add_argument("--threshold", type=float, default=None, metavar="M",
                        help="foreground: keep only depths nearer than this (metres)")
    parser.add_argument("--remove-floor", action="store_true",
                        help="drop the floor's points (the lowest plane facing the armature's +Z)")
    parser.add_argument("--frame-start", type=int, default=None,
                        help="frame of the first depth image (default: the scene's start)")
    parser.add_argument("--iterations", type=int, default=30, help="most iterations per frame")
    parser.add_argument("--no-align", action="store_true",
                        help="do not move the root onto the first frame's points before fitting")
    parser.add_argument("--json", action="store_true", help="print a JSON report on stdout")


def needs_blender(args):
    return True


def run(args):
    from ..services import blendfile, drive

    if not os.path.isfile(args.rig):
        raise InputError(f"{args.rig}: no such file")
    if not args.rig.lower().endswith(".blend"):
        raise InputError(f"{args.rig}: the rig must be a .blend file")
    if not os.path.isdir(args.depth_dir):
        raise InputError(f"{args.depth_dir}: not a folder of depth frames")
    blendfile.check_output(args.out, "--out", folder_made=True)
    options = drive.DriveOptions(near=args.near, far=args.far, threshold=args.threshold,
                                 remove_floor=args.remove_floor, frame_start=args.frame_start,
                                 align=not args.no_align, iterations=args.iterations
                                 ).check(lambda field: "--" + field.replace("_", "-"))
    start = time.perf_counter()
    blendfile.open_blend(args.rig)
    scene = blendfile.pick_scene(args.rig)
    try:
        arm_ob = drive.pick_armature(scene, args.armature or "")
        run = drive.start_for(arm_ob, scene, args.depth_dir, options, args.camera or "",
                              args.intrinsics or "", args.mesh or "")
        progress = Progress("drive", run.total, quiet=args.json)
        run.run(progress=lambda done, total, rep: progress.step(
            f"frame {done}: {rep.points} points, {rep.iterations} iterations, "
            f"rms {1000 * rep.rms:.1f} mm", done))
    except InputError as exc:
        raise InputError(f"{args.rig}: {exc}") from None
    drive.show_keyed_frames(run, scene)
    out = blendfile.save_blend(args.out)
    seconds = time.perf_counter() - start
    report = {
        "armature": run.armature_name, "mesh": run.mesh_name, "frames": len(run.poses),
        "frame_start": run.frame_start, "seconds": round(seconds, 3), "out": out,
        "warnings": run.warnings, "first_frame_root_jump": run.root_jump,
        "per_frame": [{"file": os.path.basename(p), "points": r.points, "iterations": r.iterations,
                       "rms_m": r.rms, "mean_distance_m": r.mean_distance, "scale": scale}
                      for p, r, scale in zip(run.paths, run.reports, run.scales)],
    }
    for warning in run.warnings:
        print(f"dmorph drive: warning: {warning}", file=sys.stderr)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"keyed {len(run.poses)} frames of {run.armature_name!r} ({run.mesh_name!r}) in "
              f"{seconds:.1f} s -> {out}", file=sys.stderr)
    return 0
