# SPDX-License-Identifier: GPL-3.0-or-later
"""A rig described in a small JSON or TOML file, built into a .blend: the
``rig`` verb's workflow.

The template becomes a mesh object; every model (a unified model of the
template: same vertex count and order) becomes one of its shape keys; the
sliders, vertex groups and keyframes of the description are made and the
rig is built by Build Rig (:mod:`services.rig`), so the file plays and
renders in any Blender, with the extension installed or not. The
description's keys are the ``rig`` verb's help; its ``[groups]`` are
evaluated on the template by :mod:`core.part_spec`, with the markers it
names. Every setting of the panels has a key, checked here as the panels'
properties bound it.
"""

import json
import os
from dataclasses import dataclass

import bpy
import numpy as np

from ..bridge import compat
from ..bridge import framing as framing_io
from ..bridge import markers as bm_markers
from ..bridge import mesh as mesh_io
from ..bridge import shape_keys, vertex_groups
from ..core import atomic, framing, part_spec
from ..core.checks import require_finite
from ..core.errors import InputError
from ..properties.template import LIMIT
from . import bake as bake_service
from . import blendfile, meshfiles, rig
from . import sliders as sliders_service

__all__ = ["KINDS", "FIELDS", "MODES", "SLIDER_KEYS", "SPEC_KEYS", "REFINE_KEYS", "read_spec",
           "parse_models", "check_sliders", "template_markers", "template_groups", "RigInputs",
           "load_inputs", "build_blend", "add_camera", "add_light"]

KINDS = {"morph": 'MORPH', "size": 'SIZE', "merge": 'MERGE'}
FIELDS = {"whole": 'WHOLE', "part": 'PART', "axis": 'AXIS'}
MODES = {"linear": 'LINEAR', "pose": 'POSE', "triangle": 'TRIANGLE'}
METHODS = {"normal": 'NORMAL', "smooth": 'SMOOTH'}
GEODESICS = {"dijkstra": 'DIJKSTRA', "heat": 'HEAT'}
MERGE_BLENDS = {"linear": 'LINEAR', "polar": 'POLAR'}
# Keyframes of the sliders' values: Bezier eases in and out of every key
# (Blender's own default), linear moves at a constant rate between keys.
INTERPOLATIONS = {"bezier": 'BEZIER', "linear": 'LINEAR'}
SLIDER_KEYS = {"name", "model", "kind", "field", "part", "axis", "ramp", "mode", "range",
               "samples", "size", "merge", "merge_blend", "part_stiffness", "keep_sizes",
               "refine", "interpolation", "keyframes"}
# A slider's refine = {...}: the Refine Interpenetration settings, by their panel labels.
REFINE_KEYS = {"moving", "obstacle", "epsilon", "smooth_warp", "damping", "iterations"}
MERGE_ONLY = ("merge_blend", "part_stiffness", "keep_sizes")
SPEC_KEYS = {"template", "object", "frames", "fps", "camera", "light", "markers", "method",
             "smoothness", "geodesics", "interpolation", "models", "groups", "sliders",
             "up", "forward"}
MAX_NAME = 63  # bytes of a Blender name (objects, shape keys, vertex groups, properties)
# A slider's name becomes the keys "dmorph:<name>@<k>" (k up to 63): 53 bytes are left.
MAX_SLIDER_NAME = MAX_NAME - len("dmorph:") - len("@63")
MAX_FRAME = 1048574  # Blender's last frame


def read_spec(path):
    """The description as a dict, its paths made relative to the working folder."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such description file")
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in (".toml", ".json"):
        raise InputError(f"{path}: a description must be .toml or .json")
    try:
        if suffix == ".toml":
            import tomllib

            with open(path, "rb") as fh:
                spec = tomllib.load(fh)
        else:
            with open(path, encoding="utf-8") as fh:
                spec = json.load(fh)
    except (ValueError, UnicodeDecodeError) as error:  # TOMLDecodeError and JSONDecodeError
        raise InputError(f"{path}: cannot be read as {suffix[1:].upper()}: {error}") from None
    if not isinstance(spec, dict):
        raise InputError(f"{path}: the description must be a table / object")
    unknown = set(spec) - SPEC_KEYS
    if unknown:
        raise InputError(f"{path}: unknown key(s) {sorted(unknown)} (known: {sorted(SPEC_KEYS)})")
    _check_spec_values(path, spec)
    here = os.path.dirname(os.path.abspath(path))

    def local(p):
        return p if os.path.isabs(p) else os.path.join(here, p)

    if "template" in spec:
        spec["template"] = local(str(spec["template"]))
    spec["models"] = {str(k): local(str(v)) for k, v in dict(spec.get("models", {})).items()}
    if isinstance(spec.get("markers"), str):
        spec["markers"] = local(spec["markers"])
    # Group files (at any depth of a description) are found from here.
    spec["folder"] = here
    return spec


def _check_spec_values(path, spec):
    """The description's own values of the right type and range (its sliders
    are :func:`check_sliders`'): a wrong one is refused naming the key, not
    clamped, truncated or taken for true."""
    for key in ("camera", "light"):
        if key in spec:
            _flag(path, key, spec[key])
    if "object" in spec:
        _name(path, "object", spec["object"])
    for key in ("models", "groups"):
        for name in _table(path, key, spec.get(key, {})):
            _name(path, f"{key} name", name)
    for name, file in spec.get("models", {}).items():
        if not isinstance(file, str):
            raise InputError(f"{path}: model {name!r} must be a file name, got {file!r}")
    if "template" in spec and not isinstance(spec["template"], str):
        raise InputError(f"{path}: template must be a file name, got {spec['template']!r}")
    _table(path, "sliders", spec.get("sliders", []), list)
    if "frames" in spec:
        _pair(path, "frames", spec["frames"], -MAX_FRAME, MAX_FRAME, integer=True)
    if "fps" in spec:
        _number(path, "fps", spec["fps"], 1, 1000, integer=True)
    for key, table in (("method", METHODS), ("geodesics", GEODESICS),
                       ("interpolation", INTERPOLATIONS)):
        if key in spec:
            _choice(path, key, spec[key], table)
    if "smoothness" in spec:
        _number(path, "smoothness", spec["smoothness"], 1e-6, 1e6)
    spec_axes(path, spec)
    markers = spec.get("markers")
    if markers is not None and not isinstance(markers, str):
        for name, vertex in _table(path, "markers", markers).items():
            _name(path, "markers name", name)
            _number(path, f"marker {name!r}", vertex, 0, None, integer=True)


def spec_axes(where, spec, axes=None):
    """The frame of the description's mesh files: ``axes`` (the command
    line's ``--up``/``--forward``) when given, else its ``up`` and
    ``forward`` keys (:func:`core.axes.file_axes`; default Z up, Y forward)."""
    if axes is not None:
        return axes
    for key in ("up", "forward"):
        if key in spec and not isinstance(spec[key], str):
            raise InputError(f"{where}: {key} must be an axis name (X, Y, Z, -X, -Y, -Z), "
                             f"got {spec[key]!r}")
    return meshfiles.file_axes(spec.get("forward"), spec.get("up"), where=f"{where}: up/forward")


def parse_models(items):
    """['Horse=horse.obj', ...] -> {'Horse': 'horse.obj'}."""
    models = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not name.strip() or not path:
            raise InputError(f"--models {item!r}: give NAME=FILE")
        if name.strip() in models:
            raise InputError(f"--models: the name {name.strip()!r} is given twice")
        _name("--models", "name", name.strip())
        models[name.strip()] = path
    return models


def _choice(where, key, value, table):
    text = str(value).lower()
    if text not in table:
        raise InputError(f"{where}: {key} {value!r} is not one of {', '.join(table)}")
    return table[text]


def _number(where, key, value, low=None, high=None, integer=False):
    """A number of the description, checked (:func:`core.checks.require_finite`):
    a bool, a string or a list is not one, nor NaN, infinity or out of range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: {key} must be a number, got {value!r}")
    return require_finite(value, f"{where}: {key}", low, high, integer=integer)


def _pair(where, key, value, low=None, high=None, integer=False):
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__") \
            or len(value) != 2:
        raise InputError(f"{where}: {key} must be two numbers, got {value!r}")
    return tuple(_number(where, key, v, low, high, integer) for v in value)


def _flag(where, key, value):
    """``true`` / ``false``: a string such as "no" is not taken for either."""
    if not isinstance(value, bool):
        raise InputError(f"{where}: {key} must be true or false, got {value!r}")
    return value


def _name(where, key, value, longest=MAX_NAME):
    """A name Blender keeps as it is: text of at most ``longest`` bytes (UTF-8)."""
    if not isinstance(value, str) or not value:
        raise InputError(f"{where}: {key} must be a name (text), got {value!r}")
    size = len(value.encode("utf-8"))
    if size > longest:
        raise InputError(f"{where}: {key} {value[:20]!r}... is {size} bytes long; Blender keeps "
                         f"at most {longest} here")
    return value


def _table(where, key, value, kind=dict):
    if not isinstance(value, kind):
        raise InputError(f"{where}: {key} must be a "
                         f"{'table / object' if kind is dict else 'list'}, got {value!r}")
    return value


def check_sliders(spec, models, where_spec):
    """The slider descriptions, checked before anything is built.

    Returns
    -------
    list of dict
        With the keys of :data:`SLIDER_KEYS` filled in (Blender enum values).
    """
    raw = spec.get("sliders")
    if raw is None:
        raw = [{"model": name} for name in models]
    if not raw:
        raise InputError(f"{where_spec}: no sliders and no models to make them from")
    sliders, names = [], set()
    for k, item in enumerate(raw):
        where = f"{where_spec}: slider {k + 1}"
        if not isinstance(item, dict):
            raise InputError(f"{where}: must be a table / object")
        unknown = set(item) - SLIDER_KEYS
        if unknown:
            raise InputError(f"{where}: unknown key(s) {sorted(unknown)} "
                           f"(known: {sorted(SLIDER_KEYS)})")
        for key in ("model", "part", "name"):
            if item.get(key) is not None:
                _name(where, key, item[key], MAX_SLIDER_NAME if key == "name" else MAX_NAME)
        # Bounds as the slider's settings hold them (properties/template.py).
        s = {"kind": _choice(where, "kind", item.get("kind", "morph"), KINDS),
             "field": _choice(where, "field", item.get("field", "whole"), FIELDS),
             "mode": _choice(where, "mode", item.get("mode", "linear"), MODES),
             "model": item.get("model"), "part": str(item.get("part", "")),
             "axis": str(item.get("axis", "Z")).upper(),
             "ramp": _pair(where, "ramp", item.get("ramp", (0.0, 1.0)), 0.0, 1.0),
             "range": _pair(where, "range", item.get("range", (0.0, 1.0)), -LIMIT, LIMIT),
             "samples": _number(where, "samples", item.get("samples", 8), 2, 64, integer=True),
             "size": _number(where, "size", item.get("size", 2.0), 0.01, 100.0),
             "merge": dict(_table(where, "merge", item.get("merge", {}))),
             "merge_blend": _choice(where, "merge_blend", item.get("merge_blend", "linear"),
                                    MERGE_BLENDS),
             "part_stiffness": _number(where, "part_stiffness", item.get("part_stiffness", 5.0),
                                       0.01, 1000.0),
             "keep_sizes": _flag(where, "keep_sizes", item.get("keep_sizes", False)),
             "refine": _refine(where, item.get("refine")),
             "interpolation": _choice(where, "interpolation", item.get(
                 "interpolation", spec.get("interpolation", "bezier")), INTERPOLATIONS)}
        if s["kind"] == 'MORPH' and s["model"] not in models:
            raise InputError(f"{where}: model {s['model']!r} is not among the models "
                           f"({', '.join(models) or 'none given'})")
        s["name"] = _name(where, "name", str(item.get("name") or s["model"] or f"Slider {k + 1}"),
                          MAX_SLIDER_NAME)
        if s["name"] in names:
            raise InputError(f"{where}: a slider called {s['name']!r} is given twice")
        names.add(s["name"])
        where = f"{where_spec}: slider {s['name']!r}"
        if s["axis"] not in ("X", "Y", "Z"):
            raise InputError(f"{where}: axis must be X, Y or Z, got {s['axis']!r}")
        if not s["range"][0] < s["range"][1]:
            raise InputError(f"{where}: range {list(s['range'])} must go up")
        if (s["field"] == 'PART' or s["kind"] == 'SIZE') and not s["part"]:
            raise InputError(f"{where}: needs a part (a vertex group, e.g. part.head)")
        for part, source in s["merge"].items():
            if source != "template" and source not in models:
                raise InputError(f"{where}: merge part {part!r} comes from {source!r}, which is "
                               "neither 'template' nor a model")
        if s["kind"] == 'MERGE' and not s["merge"]:
            raise InputError(f"{where}: a merge slider needs merge = {{part = model, ...}}")
        misplaced = [key for key in MERGE_ONLY if key in item]
        if s["kind"] != 'MERGE' and misplaced:
            raise InputError(f"{where}: {', '.join(misplaced)} only apply to a merge slider "
                             "(kind = \"merge\")")
        keys = []
        for frame_value in _table(where, "keyframes", item.get("keyframes", []), list):
            if not isinstance(frame_value, (list, tuple)) or len(frame_value) != 2:
                raise InputError(f"{where}: keyframes must be [frame, value] pairs, got "
                                 f"{frame_value!r}")
            frame, value = frame_value
            keys.append((_number(where, "keyframe frame", frame, -MAX_FRAME, MAX_FRAME,
                                 integer=True), _number(where, "keyframe value", value)))
        s["keyframes"] = keys
        sliders.append(s)
    return sliders


def _refine(where, value):
    """A slider's ``refine = {moving, obstacle, ...}`` checked, with the
    defaults of the Refine Interpenetration settings; None without one."""
    if value is None:
        return None
    _table(where, "refine", value)
    unknown = set(value) - REFINE_KEYS
    if unknown:
        raise InputError(f"{where}: refine: unknown key(s) {sorted(unknown)} "
                         f"(known: {sorted(REFINE_KEYS)})")
    for key in ("moving", "obstacle"):
        if key not in value:
            raise InputError(f"{where}: refine needs {key} = a vertex group (e.g. part.ear)")
        _name(where, f"refine {key}", value[key])
    return {"moving": value["moving"], "obstacle": value["obstacle"],
            "epsilon": _number(where, "refine epsilon", value.get("epsilon", 0.003), 0.0, 1.0),
            "smooth_warp": _number(where, "refine smooth_warp", value.get("smooth_warp", 1.0),
                                   0.0, 1e6),
            "damping": _number(where, "refine damping", value.get("damping", 0.1), 1e-6, 1e6),
            "iterations": _number(where, "refine iterations", value.get("iterations", 20), 1,
                                  200, integer=True)}


def template_markers(spec, V, where, template_path=None):
    """The template's named markers: the ``marker.*`` vertex groups of a
    ``file.blend:Object`` template, then the description's ``markers`` (a
    marker-pair file, :func:`core.part_spec.read_template_markers`, or a
    table of marker names to vertex indices), which win on a shared name.

    Returns
    -------
    dict str -> int
    """
    n = len(V)
    found = {}
    if template_path and meshfiles.is_blend_spec(template_path):
        found.update(_blend_markers(template_path, V))
    markers = spec.get("markers")
    if isinstance(markers, str):
        if not os.path.isfile(markers):
            raise InputError(f"{where}: markers: {markers}: no such marker file")
        found.update(part_spec.read_template_markers(markers))
    elif markers is not None:
        found.update({str(name): int(vertex) for name, vertex in markers.items()})
    for name, vertex in found.items():
        if not 0 <= vertex < n:
            raise InputError(f"{where}: marker {name!r} is vertex {vertex}, outside the "
                             f"template's 0..{n - 1}")
    return found


def _blend_markers(template_path, V):
    """{marker group: vertex} of a .blend template's ``marker.*`` groups (a
    group of several vertices stands for the vertex nearest their centroid)."""
    path, name = meshfiles.split_blend_spec(template_path)
    with mesh_io.appended_object(path, name) as ob:
        members = bm_markers.marker_vertices(ob)
    return {group: int(bm_markers.marker_positions_index(V, indices, weights))
            for group, (indices, weights) in members.items() if len(indices)}


def template_groups(spec, V, F, where, template_path=None):
    """The description's ``[groups]`` on the template, (n,) weights each
    (:func:`core.part_spec.evaluate_groups`, markers from :func:`template_markers`)."""
    return part_spec.evaluate_groups(dict(spec.get("groups", {})), V, F,
                                     template_markers(spec, V, where, template_path), where,
                                     spec.get("folder"))


@dataclass
class RigInputs:
    """A rig's description with every mesh read and checked, before any scene is made.

    Attributes
    ----------
    spec : dict
    template : core.meshfile.Polygons
    template_path : str
    shapes : dict str -> (n, 3) float64 array
        The models, as the shape keys they become.
    groups : dict str -> (n,) float64 array
        Vertex-group weights.
    sliders : list of dict
        From :func:`check_sliders`.
    """

    spec: dict
    template: object
    template_path: str
    shapes: dict
    groups: dict
    sliders: list


def load_inputs(spec_path=None, template=None, model_items=(), axes=None):
    """Read the description and every mesh it names, and check them all.

    Parameters
    ----------
    spec_path : str, optional
        The JSON or TOML description.
    template : str, optional
        The template mesh (else the description's ``template``).
    model_items : sequence of str
        More models, ``NAME=FILE``.
    axes : core.axes.FileAxes, optional
        The mesh files' frame from the command line; else the description's
        ``up``/``forward`` (:func:`spec_axes`). The rig is built in
        Blender's frame, Z up.

    Returns
    -------
    RigInputs
    """
    spec = read_spec(spec_path) if spec_path else {"models": {}}
    where_spec = spec_path or "rig"
    models = dict(spec.get("models", {}))
    models.update(parse_models(model_items))
    if shape_keys.BASIS_NAME in models:
        # Its shape key would be the rig's rest shape.
        raise InputError(f"{where_spec}: a model is called '{shape_keys.BASIS_NAME}', the name "
                         "of the template's rest shape: rename it")
    template_path = template or spec.get("template")
    if not template_path:
        raise InputError("no template: give TEMPLATE or 'template' in --spec")
    sliders = check_sliders(spec, models, where_spec)
    axes = spec_axes(where_spec, spec, axes)
    mesh, F = meshfiles.load_checked(template_path, axes)
    shapes = {name: meshfiles.load_unified(path, mesh, F, template_path, axes=axes)
              for name, path in models.items()}
    groups = template_groups(spec, mesh.V, F, where_spec, template_path)
    for s in sliders:
        used = [s["part"]] * bool(s["part"]) + [g for g in s["merge"] if g != part_spec.REST]
        if s["refine"]:
            used += [s["refine"]["moving"], s["refine"]["obstacle"]]
        for group in used:
            if group not in groups:
                raise InputError(f"{where_spec}: slider {s['name']!r} uses the vertex group "
                                 f"{group!r}, which [groups] does not define")
    return RigInputs(spec, mesh, template_path, shapes, groups, sliders)


def build_blend(rig_inputs, out, spec_path=None, camera=False, light=False, bake=False):
    """Make the scene in Blender, build the rig, save; returns the report dict.

    Parameters
    ----------
    rig_inputs : RigInputs
        From :func:`load_inputs`.
    out : str
        The .blend to write.
    spec_path : str, optional
        The description file, for messages.
    camera, light : bool
        Add a camera framing every shape the rig takes, a sun and a sky.
    bake : bool
        Also bake the exact per-frame morph to ``<out stem>.pc2`` beside the
        .blend (:mod:`services.bake`).
    """
    spec, template, template_path = rig_inputs.spec, rig_inputs.template, rig_inputs.template_path
    shapes, groups, sliders = rig_inputs.shapes, rig_inputs.groups, rig_inputs.sliders
    out = os.path.abspath(out)
    where = spec_path or template_path
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    name = str(spec.get("object") or os.path.splitext(os.path.basename(
        template_path.rpartition(":")[2] if ".blend:" in template_path else template_path))[0])
    ob = mesh_io.new_mesh_object(name, template.V, template.polygon_list())
    settings = ob.dmorph
    settings.method = _choice(where, "method", spec.get("method", "normal"), METHODS)
    settings.w_s = spec.get("smoothness", 1.0)
    settings.geodesic = _choice(where, "geodesics", spec.get("geodesics", "dijkstra"), GEODESICS)
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    shape_keys.ensure_basis(ob)
    for key, V in shapes.items():
        shape_keys.write_key(ob, key, V)
    for group, w in groups.items():
        vertex_groups.write_weights(ob, group, w)
    for s in sliders:
        slider = sliders_service.add_slider(ob, s["name"], model_key=s["model"] or "",
                                       kind=s["kind"], mode=s["mode"])
        slider.field, slider.part, slider.axis = s["field"], s["part"], s["axis"]
        slider.ramp_low, slider.ramp_high = s["ramp"]
        slider.minimum, slider.maximum = s["range"]
        slider.samples, slider.size_factor = s["samples"], s["size"]
        slider.merge_mode, slider.merge_stiffness = s["merge_blend"], s["part_stiffness"]
        slider.merge_keep_sizes = s["keep_sizes"]
        if s["refine"]:
            r = s["refine"]
            slider.refine = True
            slider.refine_moving, slider.refine_obstacle = r["moving"], r["obstacle"]
            slider.refine_epsilon, slider.refine_iterations = r["epsilon"], r["iterations"]
            slider.refine_w_s, slider.refine_w_d = r["smooth_warp"], r["damping"]
        for part, source in s["merge"].items():
            if source == "template":
                sliders_service.add_merge_part(slider, part, 'TEMPLATE')
            else:
                sliders_service.add_merge_part(slider, part, 'SHAPE_KEY', source)
        if slider.name != s["name"]:
            raise InputError(f"{spec_path or 'rig'}: slider name {s['name']!r} cannot be used "
                           f"as it is (Blender made it {slider.name!r}: no quotes, '@' or "
                           "backslashes)")
    try:
        result = rig.build_rig(ob)
    except rig.RigError as error:
        raise InputError(f"{where}: {error}") from None

    frames_seen = []
    for s in sliders:
        prop = ob.dmorph.sliders[s["name"]].prop_name
        for frame, value in s["keyframes"]:
            ob[prop] = value
            ob.keyframe_insert(f'["{prop}"]', frame=frame)
            frames_seen.append(frame)
        if s["keyframes"]:
            ob[prop] = s["keyframes"][0][1]
            # Set on the keys themselves, so the file does not depend on the
            # preferences of the Blender that made it.
            for fcurve in compat.action_fcurves(ob):
                if fcurve.data_path == f'["{prop}"]':
                    for point in fcurve.keyframe_points:
                        point.interpolation = s["interpolation"]
    if "frames" in spec:
        start, end = (int(v) for v in _pair(spec_path, "frames", spec["frames"]))
    elif frames_seen:
        start, end = min(frames_seen), max(frames_seen)
    else:
        start, end = 1, 1
    if end < start:
        raise InputError(f"{spec_path}: frames {start}..{end} is an empty range")
    scene.frame_start, scene.frame_end = start, end
    fps = spec.get("fps", 24)
    if not isinstance(fps, int) or fps < 1:
        raise InputError(f"{spec_path}: fps must be a whole number of frames a second, got {fps!r}")
    scene.render.fps = fps
    scene.frame_set(start)

    if camera or spec.get("camera"):
        # Every shape the rig can take: the template and each rig key.
        points = np.concatenate([template.V] + [shape_keys.read_key(ob, k) for k in result.keys])
        add_camera(scene, points)
    if light or spec.get("light"):
        add_light(scene)

    baked, warnings = None, list(result.warnings)
    # The .blend and its cache under temporaries, replaced cache first, .blend
    # last: a reader never finds this .blend without its cache, and a failed
    # or stopped bake leaves neither.
    with atomic.staged() as stage:
        blendfile.save_blend(out, stage)
        if bake:
            # Saved first (beside ``out``), so the cache's path is relative to the .blend.
            relative = "//" + os.path.splitext(os.path.basename(out))[0] + ".pc2"
            try:
                baked_result = bake_service.bake_point_cache(ob, relative, start, end, stage=stage)
            except rig.RigError as error:
                raise InputError(f"{where}: bake: {error}") from None
            baked = baked_result.path
            warnings += [w for w in baked_result.warnings if w not in warnings]
            blendfile.save_blend(out, stage)
    return {"object": ob.name, "vertices": len(template.V),
            "sliders": [s["name"] for s in sliders], "keys": list(result.keys),
            "sampled": {k: v.tolist() for k, v in result.samples.items()},
            "warnings": warnings, "frames": [start, end],
            "camera": scene.camera is not None, "bake": baked,
            "seconds": round(result.seconds, 4)}


def add_camera(scene, P, direction=(0.5, -1.0, 0.25), lens=40.0, fill=0.8):
    """A camera looking along ``-direction`` at the points P (k, 3), placed so
    their silhouette takes share ``fill`` of the frame (:mod:`core.framing`)."""
    return framing_io.add_camera(scene, P, framing.view_rotation(direction), fill, lens=lens)


def add_light(scene):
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
