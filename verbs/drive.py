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
result is saved to OUT.blend; RIG.blend is not touched.

examples:
  dmorph drive rig.blend frames/ --camera Kinect --out driven.blend
  dmorph drive rig.blend frames/ --intrinsics 525,525,319.5,239.5 --far 3.5 --out driven.blend
"""

import json
import os
import sys
import time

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


def run(args):
    from . import BadInput, Progress
    from ..core import depth as core_depth
    from ..core import skinning as core_skinning

    if not os.path.isfile(args.rig):
        raise BadInput(f"{args.rig}: no such file")
    if not args.rig.lower().endswith(".blend"):
        raise BadInput(f"{args.rig}: the rig must be a .blend file")
    if not os.path.isdir(args.depth_dir):
        raise BadInput(f"{args.depth_dir}: not a folder of depth frames")
    try:
        paths = core_depth.depth_frame_paths(args.depth_dir)
        intrinsics = core_depth.Intrinsics.parse(args.intrinsics) if args.intrinsics else None
    except core_depth.DepthError as exc:
        raise BadInput(str(exc)) from None

    import bpy

    from ..bridge import depth_io
    from ..operators.drive import DriveInputError, armature_and_mesh, run_drive

    start = time.perf_counter()
    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(args.rig), load_ui=False)
    scene = bpy.context.scene
    armatures = [ob for ob in scene.objects if ob.type == 'ARMATURE']
    if args.armature:
        arm_ob = bpy.data.objects.get(args.armature)
        if arm_ob is None or arm_ob.type != 'ARMATURE':
            raise BadInput(f"{args.rig}: has no armature named {args.armature!r} (armatures: "
                           f"{', '.join(sorted(a.name for a in armatures)) or 'none'})")
    elif len(armatures) != 1:
        raise BadInput(f"{args.rig}: has {len(armatures)} armatures; name one with --armature")
    else:
        arm_ob = armatures[0]
    camera = None
    if args.camera:
        camera = bpy.data.objects.get(args.camera)
        if camera is None or camera.type != 'CAMERA':
            cams = sorted(o.name for o in bpy.data.objects if o.type == 'CAMERA')
            raise BadInput(f"{args.rig}: has no camera named {args.camera!r} (cameras: "
                           f"{', '.join(cams) or 'none'})")
    progress = Progress("drive", len(paths), quiet=args.json)
    try:
        arm_ob, mesh_ob = armature_and_mesh(arm_ob, args.mesh or "")
        poses, reports, _ = run_drive(
            arm_ob, mesh_ob, scene, args.depth_dir, camera=camera, intrinsics=intrinsics,
            near=args.near, far=args.far, threshold=args.threshold,
            remove_floor=args.remove_floor, frame_start=args.frame_start,
            align=not args.no_align, iterations=args.iterations,
            progress=lambda done, total, rep: progress.step(
                f"frame {done}: {rep.points} points, {rep.iterations} iterations, "
                f"rms {1000 * rep.rms:.1f} mm", done))
    except (DriveInputError, depth_io.DriveError, core_depth.DepthError,
            core_skinning.SkinningError) as exc:
        raise BadInput(f"{args.rig}: {exc}") from None
    out = os.path.abspath(args.out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=out, check_existing=False)
    seconds = time.perf_counter() - start
    report = {
        "armature": arm_ob.name, "mesh": mesh_ob.name, "frames": len(poses),
        "frame_start": scene.frame_start if args.frame_start is None else args.frame_start,
        "seconds": round(seconds, 3), "out": out,
        "per_frame": [{"file": os.path.basename(p), "points": r.points, "iterations": r.iterations,
                       "rms_m": r.rms, "mean_distance_m": r.mean_distance}
                      for p, r in zip(paths, reports)],
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"keyed {len(poses)} frames of {arm_ob.name!r} ({mesh_ob.name!r}) in {seconds:.1f} s "
              f"-> {out}", file=sys.stderr)
    return 0
