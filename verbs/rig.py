# SPDX-License-Identifier: GPL-3.0-or-later
"""Build a .blend with a rigged template: models as shape keys, ω-sliders,
keyframes, and optionally a camera and a light.

The template becomes a mesh object; every model (a unified model of the
template: same vertex count and order) becomes one of its shape keys. The
sliders come from a small JSON or TOML description (--spec); without one,
each model gets a linear whole-mesh slider named after it. The rig is built
by the extension's own Build Rig (operators/rig.py), so the file plays and
renders in any Blender, with the extension installed or not.

Description (TOML; the same keys in JSON). Paths are relative to the file:

  template = "cat.obj"              # or the TEMPLATE argument
  object = "Cat"                    # object name (default: the file's stem)
  frames = [1, 48]                  # scene frame range (default: the keyframes')
  fps = 24
  camera = true                     # a camera framing every shape, and a sun
  light = true
  [models]                          # or --models NAME=FILE
  Horse = "horse.obj"
  [groups]                          # vertex groups: indices, a file of indices,
  "part.head" = {axis = "X", from = 0.7, to = 1.0}   # or a share of an axis
  "part.body" = {file = "body.txt"}
  [[sliders]]
  name = "Horse"                    # default: the model's name
  model = "Horse"                   # a [models] name
  kind = "morph"                    # morph | size | merge
  field = "whole"                   # whole | part | axis
  part = "part.head"                # field part, and size sliders
  axis = "Z"                        # field axis, with ramp = [low, high]
  mode = "linear"                   # linear | pose | triangle
  range = [0, 1]
  samples = 8                       # sampled (pose, triangle, size) sliders
  size = 2.0                        # size sliders: the scale at ω = 1
  merge = {"part.head" = "Horse", "part.body" = "template"}
  keyframes = [[1, 0.0], [48, 1.0]] # [frame, value]

examples:
  dmorph rig cat.obj --models Horse=horse.obj --out cat.blend
  dmorph rig --spec rig.toml --out rig.blend --camera --light
"""

import json
import os
import sys

import numpy as np

HELP = "build a .blend with sliders and keyframes from mesh files and a JSON/TOML description"

KINDS = {"morph": 'MORPH', "size": 'SIZE', "merge": 'MERGE'}
FIELDS = {"whole": 'WHOLE', "part": 'PART', "axis": 'AXIS'}
MODES = {"linear": 'LINEAR', "pose": 'POSE', "triangle": 'TRIANGLE'}
SLIDER_KEYS = {"name", "model", "kind", "field", "part", "axis", "ramp", "mode", "range",
               "samples", "size", "merge", "keyframes"}
SPEC_KEYS = {"template", "object", "frames", "fps", "camera", "light", "models", "groups",
             "sliders"}


def add_arguments(parser):
    parser.add_argument("template", nargs="?",
                        help="template mesh (OBJ, PLY, OFF, STL or file.blend:Object); "
                             "or 'template' in --spec")
    parser.add_argument("--models", nargs="+", default=[], metavar="NAME=FILE",
                        help="unified models of the template, each becomes a shape key NAME")
    parser.add_argument("--spec", metavar="FILE",
                        help="JSON or TOML description of models, groups, sliders, keyframes")
    parser.add_argument("--out", required=True, help="the .blend to write")
    parser.add_argument("--camera", action="store_true", help="add a camera framing the shapes")
    parser.add_argument("--light", action="store_true", help="add a sun and a sky colour")
    parser.add_argument("--bake", action="store_true",
                        help="also bake the exact per-frame morph to <OUT stem>.pc2 beside "
                             "the .blend, played by a Mesh Cache modifier (for non-linear "
                             "sliders moving at once; see operators/bake.py)")
    parser.add_argument("--json", action="store_true", help="print a JSON report on stdout")


def read_spec(path):
    """The description as a dict, its paths made relative to the working folder."""
    from . import BadInput

    if not os.path.isfile(path):
        raise BadInput(f"{path}: no such description file")
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in (".toml", ".json"):
        raise BadInput(f"{path}: a description must be .toml or .json")
    try:
        if suffix == ".toml":
            import tomllib

            with open(path, "rb") as fh:
                spec = tomllib.load(fh)
        else:
            with open(path, encoding="utf-8") as fh:
                spec = json.load(fh)
    except (ValueError, UnicodeDecodeError) as error:  # TOMLDecodeError and JSONDecodeError
        raise BadInput(f"{path}: cannot be read as {suffix[1:].upper()}: {error}") from None
    if not isinstance(spec, dict):
        raise BadInput(f"{path}: the description must be a table / object")
    unknown = set(spec) - SPEC_KEYS
    if unknown:
        raise BadInput(f"{path}: unknown key(s) {sorted(unknown)} (known: {sorted(SPEC_KEYS)})")
    here = os.path.dirname(os.path.abspath(path))

    def local(p):
        return p if os.path.isabs(p) else os.path.join(here, p)

    if "template" in spec:
        spec["template"] = local(str(spec["template"]))
    spec["models"] = {str(k): local(str(v)) for k, v in dict(spec.get("models", {})).items()}
    for name, group in dict(spec.get("groups", {})).items():
        if isinstance(group, dict) and "file" in group:
            group["file"] = local(str(group["file"]))
    return spec


def parse_models(items):
    """['Horse=horse.obj', ...] -> {'Horse': 'horse.obj'}."""
    from . import BadInput

    models = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name.strip() or not path:
            raise BadInput(f"--models {item!r}: give NAME=FILE")
        if name.strip() in models:
            raise BadInput(f"--models: the name {name.strip()!r} is given twice")
        models[name.strip()] = path
    return models


def _choice(where, key, value, table):
    from . import BadInput

    text = str(value).lower()
    if text not in table:
        raise BadInput(f"{where}: {key} {value!r} is not one of {', '.join(table)}")
    return table[text]


def _pair(where, key, value):
    from . import BadInput

    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise BadInput(f"{where}: {key} must be two numbers, got {value!r}") from None
    return a, b


def _number(where, key, value, kind):
    from . import BadInput

    try:
        return kind(value)
    except (TypeError, ValueError):
        raise BadInput(f"{where}: {key} must be a number, got {value!r}") from None


def check_sliders(spec, models, where_spec):
    """The slider descriptions, checked before anything is built.

    Returns
    -------
    list of dict
        With the keys of :data:`SLIDER_KEYS` filled in (Blender enum values).
    """
    from . import BadInput

    raw = spec.get("sliders")
    if raw is None:
        raw = [{"model": name} for name in models]
    if not raw:
        raise BadInput(f"{where_spec}: no sliders and no models to make them from")
    sliders, names = [], set()
    for k, item in enumerate(raw):
        where = f"{where_spec}: slider {k + 1}"
        if not isinstance(item, dict):
            raise BadInput(f"{where}: must be a table / object")
        unknown = set(item) - SLIDER_KEYS
        if unknown:
            raise BadInput(f"{where}: unknown key(s) {sorted(unknown)} "
                           f"(known: {sorted(SLIDER_KEYS)})")
        s = {"kind": _choice(where, "kind", item.get("kind", "morph"), KINDS),
             "field": _choice(where, "field", item.get("field", "whole"), FIELDS),
             "mode": _choice(where, "mode", item.get("mode", "linear"), MODES),
             "model": item.get("model"), "part": str(item.get("part", "")),
             "axis": str(item.get("axis", "Z")).upper(),
             "ramp": _pair(where, "ramp", item.get("ramp", (0.0, 1.0))),
             "range": _pair(where, "range", item.get("range", (0.0, 1.0))),
             "samples": _number(where, "samples", item.get("samples", 8), int),
             "size": _number(where, "size", item.get("size", 2.0), float),
             "merge": dict(item.get("merge", {}))}
        if s["kind"] == 'MORPH' and s["model"] not in models:
            raise BadInput(f"{where}: model {s['model']!r} is not among the models "
                           f"({', '.join(models) or 'none given'})")
        s["name"] = str(item.get("name") or s["model"] or f"Slider {k + 1}")
        if s["name"] in names:
            raise BadInput(f"{where}: a slider called {s['name']!r} is given twice")
        names.add(s["name"])
        where = f"{where_spec}: slider {s['name']!r}"
        if s["axis"] not in ("X", "Y", "Z"):
            raise BadInput(f"{where}: axis must be X, Y or Z, got {s['axis']!r}")
        if not s["range"][0] < s["range"][1]:
            raise BadInput(f"{where}: range {list(s['range'])} must go up")
        if (s["field"] == 'PART' or s["kind"] == 'SIZE') and not s["part"]:
            raise BadInput(f"{where}: needs a part (a vertex group, e.g. part.head)")
        for part, source in s["merge"].items():
            if source != "template" and source not in models:
                raise BadInput(f"{where}: merge part {part!r} comes from {source!r}, which is "
                               "neither 'template' nor a model")
        if s["kind"] == 'MERGE' and not s["merge"]:
            raise BadInput(f"{where}: a merge slider needs merge = {{part = model, ...}}")
        keys = []
        for frame_value in item.get("keyframes", []):
            try:
                frame, value = frame_value
                keys.append((int(frame), float(value)))
            except (TypeError, ValueError):
                raise BadInput(f"{where}: keyframes must be [frame, value] pairs, got "
                               f"{frame_value!r}") from None
            if not np.isfinite(keys[-1][1]):
                raise BadInput(f"{where}: keyframe value {value!r} is not finite")
        s["keyframes"] = keys
        sliders.append(s)
    return sliders


def group_weights(name, group, V, where):
    """(n,) weights of a vertex group from its description."""
    from . import BadInput

    n = len(V)
    if isinstance(group, list):
        group = {"indices": group}
    if not isinstance(group, dict):
        raise BadInput(f"{where}: group {name!r} must be a list of indices or a table")
    if "indices" in group or "file" in group:
        if "file" in group:
            if not os.path.isfile(group["file"]):
                raise BadInput(f"{where}: group {name!r}: {group['file']}: no such file")
            try:
                indices = np.loadtxt(group["file"], dtype=np.int64, comments="#", ndmin=1)
            except ValueError as error:
                raise BadInput(f"{where}: group {name!r}: {group['file']}: not a list of "
                               f"vertex indices ({error})") from None
        else:
            try:
                indices = np.asarray(group["indices"], dtype=np.int64).ravel()
            except (TypeError, ValueError):
                raise BadInput(f"{where}: group {name!r}: indices must be whole numbers") from None
        if len(indices) and (indices.min() < 0 or indices.max() >= n):
            raise BadInput(f"{where}: group {name!r} has vertex indices outside 0..{n - 1}")
        w = np.zeros(n)
        w[indices] = 1.0
        return w
    if "axis" in group:
        axis = str(group["axis"]).upper()
        if axis not in ("X", "Y", "Z"):
            raise BadInput(f"{where}: group {name!r}: axis must be X, Y or Z")
        x = V[:, "XYZ".index(axis)]
        share = (x - x.min()) / max(x.max() - x.min(), 1e-300)
        lo, hi = float(group.get("from", 0.0)), float(group.get("to", 1.0))
        return ((share >= lo) & (share <= hi)).astype(float)
    raise BadInput(f"{where}: group {name!r} needs indices, file, or axis with from/to")


def run(args):
    from . import BadInput, stdout_to_stderr
    from ..core.mesh import require_valid
    from .meshio import load_mesh, split_blend_spec

    out = os.path.abspath(args.out)
    if not out.lower().endswith(".blend"):
        raise BadInput(f"--out {args.out}: must be a .blend file")
    if not os.path.isdir(os.path.dirname(out)):
        raise BadInput(f"--out {args.out}: its folder does not exist")
    spec = read_spec(args.spec) if args.spec else {"models": {}}
    where_spec = args.spec or "rig"
    models = dict(spec.get("models", {}))
    models.update(parse_models(args.models))
    template_path = args.template or spec.get("template")
    if not template_path:
        raise BadInput("no template: give TEMPLATE or 'template' in --spec")
    sliders = check_sliders(spec, models, where_spec)

    if any(split_blend_spec(p)[1] is not None for p in [template_path, *models.values()]):
        # A mesh read from a .blend starts bpy: enable the extension first, so
        # bpy comes up with the throwaway user folder, not the user's own.
        from ..bridge.session import extension_module

        extension_module(__package__, prefix="dmorph-rig-")
    # Read and check every mesh before the scene is made.
    template = load_mesh(template_path)
    F, _ = template.triangles()
    require_valid(template.V, F, template_path)
    shapes = {}
    for name, path in models.items():
        model = load_mesh(path)
        if len(model.V) != len(template.V):
            raise BadInput(f"{path}: has {len(model.V)} vertices, the template {template_path} "
                           f"has {len(template.V)}; models must be unified models of the "
                           "template (run 'dmorph correspond' first)")
        require_valid(model.V, F, path)
        shapes[name] = model.V
    groups = {name: group_weights(name, g, template.V, where_spec)
              for name, g in dict(spec.get("groups", {})).items()}
    for s in sliders:
        for group in [s["part"]] * bool(s["part"]) + list(s["merge"]):
            if group not in groups:
                raise BadInput(f"{where_spec}: slider {s['name']!r} uses the vertex group "
                               f"{group!r}, which [groups] does not define")

    with stdout_to_stderr():
        report = build_blend(args, spec, template, template_path, shapes, groups, sliders, out)
    if args.json:
        json.dump(report, sys.stdout)
        print()
    else:
        print(f"wrote {args.out}: '{report['object']}' with {len(report['sliders'])} slider(s), "
              f"{len(report['keys'])} rig key(s) in {report['seconds']:.2f} s, frames "
              f"{report['frames'][0]}-{report['frames'][1]}")
        for message in report["warnings"]:
            print(f"  warning: {message}")
    return 0


def build_blend(args, spec, template, template_path, shapes, groups, sliders, out):
    """Make the scene in Blender, build the rig, save; returns the report dict."""
    import importlib

    from ..bridge.session import extension_module

    ext = extension_module(__package__, prefix="dmorph-rig-")
    import bpy

    root = ext.__name__
    mesh_io = importlib.import_module(f"{root}.bridge.mesh")
    shape_keys = importlib.import_module(f"{root}.bridge.shape_keys")
    vertex_groups = importlib.import_module(f"{root}.bridge.vertex_groups")
    slider_ops = importlib.import_module(f"{root}.operators.sliders")
    rig = importlib.import_module(f"{root}.operators.rig")

    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    name = str(spec.get("object") or os.path.splitext(os.path.basename(
        template_path.rpartition(":")[2] if ".blend:" in template_path else template_path))[0])
    ob = mesh_io.new_mesh_object(name, template.V, template.polygon_list())
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    shape_keys.ensure_basis(ob)
    for key, V in shapes.items():
        shape_keys.write_key(ob, key, V)
    for group, w in groups.items():
        vertex_groups.write_weights(ob, group, w)
    for s in sliders:
        slider = slider_ops.add_slider(ob, s["name"], model_key=s["model"] or "",
                                       kind=s["kind"], mode=s["mode"])
        slider.field, slider.part, slider.axis = s["field"], s["part"], s["axis"]
        slider.ramp_low, slider.ramp_high = s["ramp"]
        slider.minimum, slider.maximum = s["range"]
        slider.samples, slider.size_factor = s["samples"], s["size"]
        for part, source in s["merge"].items():
            if source == "template":
                slider_ops.add_merge_part(slider, part, 'TEMPLATE')
            else:
                slider_ops.add_merge_part(slider, part, 'SHAPE_KEY', source)
        if slider.name != s["name"]:
            from . import BadInput

            raise BadInput(f"{args.spec or 'rig'}: slider name {s['name']!r} cannot be used "
                           f"as it is (Blender made it {slider.name!r}: no quotes, '@' or "
                           "backslashes)")
    try:
        result = rig.build_rig(ob)
    except rig.RigError as error:
        from . import BadInput

        raise BadInput(f"{args.spec or template_path}: {error}") from None

    frames_seen = []
    for s in sliders:
        prop = ob.dmorph.sliders[s["name"]].prop_name
        for frame, value in s["keyframes"]:
            ob[prop] = value
            ob.keyframe_insert(f'["{prop}"]', frame=frame)
            frames_seen.append(frame)
        if s["keyframes"]:
            ob[prop] = s["keyframes"][0][1]
    if "frames" in spec:
        start, end = (int(v) for v in _pair(args.spec, "frames", spec["frames"]))
    elif frames_seen:
        start, end = min(frames_seen), max(frames_seen)
    else:
        start, end = 1, 1
    if end < start:
        from . import BadInput

        raise BadInput(f"{args.spec}: frames {start}..{end} is an empty range")
    scene.frame_start, scene.frame_end = start, end
    fps = spec.get("fps", 24)
    if not isinstance(fps, int) or fps < 1:
        from . import BadInput

        raise BadInput(f"{args.spec}: fps must be a whole number of frames a second, got {fps!r}")
    scene.render.fps = fps
    scene.frame_set(start)

    if args.camera or spec.get("camera"):
        # Every shape the rig can take: the template and each rig key.
        points = np.concatenate([template.V] + [shape_keys.read_key(ob, k) for k in result.keys])
        add_camera(bpy, scene, points)
    if args.light or spec.get("light"):
        add_light(bpy, scene)

    bpy.context.preferences.filepaths.save_version = 0  # no .blend1 backups
    bpy.ops.wm.save_as_mainfile(filepath=out, check_existing=False)
    baked = None
    if args.bake:
        bake = importlib.import_module(f"{root}.operators.bake")
        # Saved first, so the cache's path can be relative to the .blend.
        relative = "//" + os.path.splitext(os.path.basename(out))[0] + ".pc2"
        try:
            baked = bake.bake_point_cache(ob, relative, start, end).path
        except rig.RigError as error:
            from . import BadInput

            os.remove(out)  # no half-made result
            raise BadInput(f"{args.spec or template_path}: bake: {error}") from None
        bpy.ops.wm.save_as_mainfile(filepath=out, check_existing=False)
    return {"out": args.out, "object": ob.name, "vertices": len(template.V),
            "sliders": [s["name"] for s in sliders], "keys": list(result.keys),
            "sampled": {k: v.tolist() for k, v in result.samples.items()},
            "warnings": list(result.warnings), "frames": [start, end],
            "camera": scene.camera is not None, "bake": baked,
            "seconds": round(result.seconds, 4)}


def add_camera(bpy, scene, P, direction=(0.5, -1.0, 0.25), lens=40.0):
    """A camera looking along ``-direction`` at the points P (k, 3), far enough
    back that their bounding sphere fits the narrower side of the frame."""
    from mathutils import Vector

    lo, hi = P.min(axis=0), P.max(axis=0)
    centre, radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
    data = bpy.data.cameras.new("Camera")
    data.lens = lens
    cam = bpy.data.objects.new("Camera", data)
    scene.collection.objects.link(cam)
    d = Vector(direction).normalized()
    r = scene.render
    aspect = min(1.0, r.resolution_y / r.resolution_x)
    half = 0.5 * 36.0 / lens * aspect  # tan of half the narrower field of view
    distance = radius / np.sin(np.arctan(half)) * 1.05
    cam.location = Vector(centre) + d * distance
    cam.rotation_euler = (-d).to_track_quat('-Z', 'Y').to_euler()
    data.clip_end = max(100.0, 4.0 * distance)
    scene.camera = cam
    return cam


def add_light(bpy, scene):
    """A sun and a pale sky colour (the world's, which Workbench and Cycles both show)."""
    data = bpy.data.lights.new("Sun", 'SUN')
    data.energy = 4.0
    sun = bpy.data.objects.new("Sun", data)
    sun.rotation_euler = (0.75, 0.2, 0.6)
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("World")
    world.color = (0.62, 0.72, 0.85)
    scene.world = world
    return sun
