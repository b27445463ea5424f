# SPDX-License-Identifier: GPL-3.0-or-later
"""A stand-in ``blender`` executable for tests on a machine with only the bpy module.

Runs the subset of Blender's command line the farm jobs use
(:mod:`core.farm_job`), in order, as Blender does, with bpy doing the work:

  FILE.blend            open it
  -b, --background      (always so here)
  -S, --scene NAME      the scene the next flags act on
  -o, --render-output P the render path (#### the frame number, // the .blend's folder)
  -F, --render-format F the image format (PNG here)
  -s / -e N             the first / last frame
  -a, --render-anim     render the frame range
  -f, --render-frame N  render one frame
  -P, --python FILE     run a script, sys.argv the whole command line
  --python-expr CODE    run code, likewise
  --python-exit-code N  exit N when a script fails (a failure is always exit 1 here)
  --factory-startup     (always so here)
  --                    the rest is the scripts'

Anything else is refused (exit 2), so a template using a flag this file does
not know fails its test instead of passing untried. With DMORPH_STANDIN_LOG
set, each render and script run appends a JSON line to that file (what a
test checks the chunks by).
"""

import json
import os
import sys

import bpy


class _State:
    def __init__(self):
        self.scene_name = None

    @property
    def scene(self):
        if self.scene_name is not None:
            return bpy.data.scenes[self.scene_name]
        return bpy.context.scene


def _image_output(scene, file_format):
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "IMAGE"
    settings.file_format = file_format


def _log(**entry):
    path = os.environ.get("DMORPH_STANDIN_LOG")
    if path:
        with open(path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(entry) + "\n")


def _render(scene):
    _log(render=[scene.frame_start, scene.frame_end], scene=scene.name,
         output=scene.render.filepath, blend=bpy.data.filepath)
    bpy.ops.render.render(animation=True, scene=scene.name)


def _run_python(code, filename, argv):
    _log(python=filename, args=argv[argv.index("--") + 1:] if "--" in argv else [])
    sys.argv = argv
    exec(compile(code, filename, "exec"), {"__name__": "__main__", "__file__": filename})


def main(argv):
    state = _State()
    args = argv[1:]
    i = 0

    def value():
        nonlocal i
        i += 1
        if i >= len(args):
            raise SystemExit(f"blender stand-in: {args[i - 1]} needs a value")
        return args[i]

    while i < len(args):
        arg = args[i]
        if arg == "--":
            break
        if arg in ("-b", "--background", "--factory-startup"):
            pass
        elif arg in ("-S", "--scene"):
            state.scene_name = value()
            if state.scene_name not in bpy.data.scenes:
                raise SystemExit(f"blender stand-in: no scene {state.scene_name!r}")
            bpy.context.window.scene = bpy.data.scenes[state.scene_name]
        elif arg in ("-o", "--render-output"):
            state.scene.render.filepath = value()
        elif arg in ("-F", "--render-format"):
            fmt = value()
            if fmt != "PNG":
                raise SystemExit(f"blender stand-in: -F {fmt}: only PNG here")
            _image_output(state.scene, "PNG")
        elif arg in ("-s", "--frame-start"):
            state.scene.frame_start = int(value())
        elif arg in ("-e", "--frame-end"):
            state.scene.frame_end = int(value())
        elif arg in ("-a", "--render-anim"):
            _render(state.scene)
        elif arg in ("-f", "--render-frame"):
            frame = int(value())
            scene = state.scene
            scene.frame_start = scene.frame_end = frame
            _render(scene)
        elif arg in ("-P", "--python"):
            path = value()
            with open(path, encoding="utf-8") as fh:
                _run_python(fh.read(), path, argv)
        elif arg == "--python-expr":
            _run_python(value(), "<string>", argv)
        elif arg == "--python-exit-code":
            value()
        elif arg.endswith(".blend") and not arg.startswith("-"):
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(arg), load_ui=False)
            state.scene_name = None
        else:
            print(f"blender stand-in: {arg!r} is not in the subset it runs", file=sys.stderr)
            return 2
        i += 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
