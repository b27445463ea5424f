# SPDX-License-Identifier: GPL-3.0-or-later
"""Render a .blend's animation to PNG frames (and an MP4 with --video).

The file is opened as it is; the extension is not needed (a rig's sliders
are custom properties driving shape keys, which any Blender plays). Frames
are written as DIR/frame_####.png, the video as DIR/<blend name>.mp4 with
Blender's own FFmpeg (H.264). Workbench is fast; Cycles renders on the CPU
with --samples samples and no denoising.

examples:
  dmorph render cat.blend --out frames/
  dmorph render cat.blend --out shots --frames 1-24 --size 640x360 --video
  dmorph render cat.blend --out hq --engine CYCLES --samples 32 --frames 12-12
"""

import json
import os
import sys
import time

from ..core.errors import InputError
from . import Progress, stdout_to_stderr

HELP = "render frames (PNG) and a video (MP4) of a .blend"


def add_arguments(parser):
    parser.add_argument("blend", help="the .blend file to render")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (made if missing)")
    parser.add_argument("--engine", type=str.upper, choices=("WORKBENCH", "CYCLES"),
                        default="WORKBENCH", help="render engine (default WORKBENCH)")
    parser.add_argument("--frames", metavar="A-B",
                        help="frame range, e.g. 1-48 or 12 (default: the scene's)")
    parser.add_argument("--size", default=None, metavar="WxH",
                        help="frame size in pixels (default: the file's)")
    parser.add_argument("--samples", type=int, default=16, help="Cycles samples (default 16)")
    parser.add_argument("--scene", default=None, help="scene to render (default: the active one)")
    parser.add_argument("--video", action="store_true", help="also write an MP4")
    parser.add_argument("--fps", type=int, default=None, help="video frame rate (default: the "
                                                               "file's)")
    parser.add_argument("--json", action="store_true", help="print a JSON report on stdout")
    parser.add_argument("--quiet", action="store_true", help="no progress line on stderr")


def needs_blender(args):
    return True


def parse_frames(text):
    """'1-48' -> (1, 48); '12' -> (12, 12); None -> (None, None)."""
    if text is None:
        return None, None
    head, sep, tail = text.partition("-")
    try:
        start = int(head)
        end = int(tail) if sep else start
    except ValueError:
        raise InputError(f"--frames {text!r}: give A-B or a single frame, e.g. 1-48") from None
    if end < start:
        raise InputError(f"--frames {text!r}: the range is empty")
    return start, end


def parse_size(text):
    """'640x360' -> (640, 360)."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size {text!r}: give WxH, e.g. 640x360") from None
    if width < 4 or height < 4:
        raise InputError(f"--size {text!r}: at least 4x4 pixels")
    return width, height


def run(args):
    with stdout_to_stderr():
        report = render_blend(args)
    if args.json:
        json.dump(report, sys.stdout)
        print()
    else:
        size = report["size"]
        print(f"rendered {len(report['frames'])} frame(s) of {args.blend} "
              f"({args.engine.lower()}, {size[0]}x{size[1]}) to {os.path.abspath(args.out)} in "
              f"{report['seconds']:.1f} s" + (f"; video {report['video']}" if report["video"]
                                              else ""))
    return 0


def render_blend(args):
    """Open, render, and return the report dict."""
    from ..services import blendfile, render

    start_time = time.perf_counter()
    frame_start, frame_end = parse_frames(args.frames)
    size = parse_size(args.size) if args.size else None
    options = render.RenderOptions(engine=args.engine, samples=args.samples, video=args.video,
                                   frame_start=frame_start, frame_end=frame_end, size=size,
                                   fps=args.fps).check(lambda field: "--" + field)
    out = os.path.abspath(args.out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(f"--out {args.out}: is a file, not a folder")
    blendfile.open_blend(args.blend)
    scene = blendfile.pick_scene(args.blend, args.scene)
    if scene.camera is None:
        raise InputError(f"{args.blend}: scene '{scene.name}' has no camera to render from "
                         "(build it with 'dmorph rig ... --camera')")
    first = scene.frame_start if frame_start is None else frame_start
    last = scene.frame_end if frame_end is None else frame_end
    if last < first:
        raise InputError(f"{args.blend}: frame range {first}..{last} is empty")
    r = scene.render
    size = size or (r.resolution_x * r.resolution_percentage // 100,
                    r.resolution_y * r.resolution_percentage // 100)
    progress = Progress("render", last - first + 1 + bool(args.video), quiet=args.quiet)
    frames, video = render.render_animation(scene, out, options, progress=progress.step)
    return {"blend": args.blend, "scene": scene.name, "engine": args.engine,
            "frames": frames, "video": video, "size": list(size), "range": [first, last],
            "seconds": round(time.perf_counter() - start_time, 3)}
