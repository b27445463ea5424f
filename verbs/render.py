# SPDX-License-Identifier: GPL-3.0-or-later
"""Render a .blend's animation to PNG frames (and an MP4 with --video).

The file is opened as it is; the extension is not needed (a rig's sliders
are custom properties driving shape keys, which any Blender plays). Frames
are written as DIR/frame_####.png, the video as DIR/<blend name>.mp4 with
Blender's own FFmpeg (H.264). Workbench is fast; Cycles renders on the CPU
with --samples samples and no denoising.

--view places a camera for this render (the file's camera, if any, lends its
lens): front, side, back, top or three-quarter, in Blender's conventions (a
model faces -Y: front looks along +Y, side from +X, top down with +Y up).
--fill F makes the subject's silhouette, over every frame of the range,
take share F of the frame's width or height, whichever binds (default 0.8);
with --fill or --focus alone the file's camera keeps its direction. The
subject is the rigged mesh object (else every mesh); --focus GROUP (or
OBJECT:GROUP) frames one vertex group. --ground adds a floor with a shadow
under the lowest point; --transparent writes RGBA frames. The file is not
changed. Blender's own console lines (Saved:, Fra:, EGL warnings) are
hidden unless --verbose; its errors are shown.

--farm-job DIR renders nothing: it writes a render-farm job into DIR, a copy
of the .blend set up as these options would render it (camera and ground
included) with its external files (PC2 caches, images) copied beside it and
made relative, an Open Job Description template (template.json: frame
chunks with blender -b, then the MP4 with Blender's FFmpeg), a Flamenco job
type and a manifest.json of the files; --out is then the job's default
output folder (services/farm_job.py).

examples:
  dmorph render cat.blend --out frames/
  dmorph render cat.blend --out shots --frames 1-24 --size 640x360 --video
  dmorph render cat.blend --out hq --engine CYCLES --samples 32 --frames 12-12
  dmorph render cat.blend --out side --view side --fill 0.9 --ground
  dmorph render cat.blend --out head --view three-quarter --focus head --transparent
  dmorph render cat.blend --farm-job job --size 1280x720 --view side --ground
"""

import json
import os
import sys
import time

from ..core.errors import InputError
from . import Progress, quiet_blender, stdout_to_stderr

HELP = "render frames (PNG) and a video (MP4) of a .blend"


def add_arguments(parser):
    parser.add_argument("blend", help="the .blend file to render")
    parser.add_argument("--out", metavar="DIR", help="output folder (made if missing; with "
                        "--farm-job the job's default output folder)")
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
    parser.add_argument("--view", choices=("front", "side", "back", "top", "three-quarter"),
                        help="place a camera for this render (Blender's views: models face -Y)")
    parser.add_argument("--fill", type=float, default=None, metavar="F",
                        help="the subject's share of the frame, 0 < F <= 1 (default 0.8 with "
                             "--view)")
    parser.add_argument("--focus", metavar="GROUP", default=None,
                        help="frame one vertex group (GROUP or OBJECT:GROUP) of the rigged mesh")
    parser.add_argument("--ground", action="store_true",
                        help="a ground plane with a shadow under the subject")
    parser.add_argument("--transparent", action="store_true",
                        help="transparent film: RGBA PNG frames")
    parser.add_argument("--json", action="store_true", help="print a JSON report on stdout")
    parser.add_argument("--quiet", action="store_true", help="no progress line on stderr")
    parser.add_argument("--verbose", action="store_true",
                        help="show Blender's own console lines while it renders")
    parser.add_argument("--farm-job", metavar="DIR", help="render nothing: write a render-farm "
                        "job into DIR (Open Job Description template, Flamenco job type, a copy "
                        "of the .blend with its external files)")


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
    if args.farm_job:
        return write_farm_job(args)
    if args.out is None:
        raise InputError("--out DIR is required (or --farm-job DIR)")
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


def write_farm_job(args):
    """Write the farm job (``--farm-job``) and say what was written."""
    from ..services import farm_job

    options = farm_job.FarmJobOptions(render_options(args), scene=args.scene,
                                      output=os.path.abspath(args.out) if args.out else None)
    with stdout_to_stderr(), quiet_blender(args.verbose):
        report = farm_job.write_farm_job(args.blend, args.farm_job, options, name=option_name)
    if args.json:
        json.dump(report, sys.stdout)
        print()
    else:
        print(f"wrote a farm job for {args.blend} (frames {report['frames'][0]}-"
              f"{report['frames'][1]}, {len(report['files'])} external file(s)) to "
              f"{report['directory']}: {farm_job.TEMPLATE} (Open Job Description), "
              f"{farm_job.FLAMENCO} (Flamenco)")
    return 0


def option_name(field):
    """What messages call an option field: ``--view``."""
    return "--" + field


def render_options(args):
    """The ``RenderOptions`` of the arguments, checked."""
    from ..services import render

    frame_start, frame_end = parse_frames(args.frames)
    size = parse_size(args.size) if args.size else None
    return render.RenderOptions(engine=args.engine, samples=args.samples, video=args.video,
                                frame_start=frame_start, frame_end=frame_end, size=size,
                                fps=args.fps, view=args.view, fill=args.fill,
                                focus=args.focus, ground=args.ground,
                                transparent=args.transparent).check(option_name)


def render_blend(args):
    """Open, render, and return the report dict."""
    from ..services import blendfile, render

    start_time = time.perf_counter()
    options = render_options(args)
    frame_start, frame_end, size = options.frame_start, options.frame_end, options.size
    out = os.path.abspath(args.out)
    if os.path.exists(out) and not os.path.isdir(out):
        raise InputError(f"--out {args.out}: is a file, not a folder")
    with quiet_blender(args.verbose) as console:
        blendfile.open_blend(args.blend)
        scene = blendfile.pick_scene(args.blend, args.scene)
        if scene.camera is None and args.view is None:
            raise InputError(f"{args.blend}: scene '{scene.name}' has no camera to render from "
                             "(give --view to place one, or build the file with 'dmorph rig "
                             "... --camera')")
        first = scene.frame_start if frame_start is None else frame_start
        last = scene.frame_end if frame_end is None else frame_end
        if last < first:
            raise InputError(f"{args.blend}: frame range {first}..{last} is empty")
        r = scene.render
        size = size or (r.resolution_x * r.resolution_percentage // 100,
                        r.resolution_y * r.resolution_percentage // 100)
        progress = Progress("render", last - first + 1 + bool(args.video), quiet=args.quiet,
                            stream=console.stream)
        try:
            frames, video = render.render_animation(scene, out, options, progress=progress.step,
                                                    name=option_name)
        except InputError as error:
            raise InputError(f"{args.blend}: {error}") from None
    return {"blend": args.blend, "scene": scene.name, "engine": args.engine,
            "frames": frames, "video": video, "size": list(size), "range": [first, last],
            "view": args.view, "seconds": round(time.perf_counter() - start_time, 3)}
