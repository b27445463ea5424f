# SPDX-License-Identifier: GPL-3.0-or-later
"""The rig's settings on the template object: ``Object.dmorph``.

A slider's value ω is deliberately *not* a ``bpy.props`` property but a plain
custom property ``ob["dm_<slider name>"]``: custom properties are ordinary
ID data, so the rig's drivers and keyframes keep working (and the file keeps
playing and rendering) on a machine where this extension is not installed.
This module keeps that custom property in step with the slider item
(creation, limits, renaming).
"""

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup

from ..bridge import compat

PROP_PREFIX = "dm_"
RIG_KEY_PREFIX = "dmorph:"
# In-between keys of a sampled slider: ``dmorph:<name>@<k>``.
SAMPLE_SEPARATOR = "@"
# Vertex-group prefixes of the parts workflow: rigid parts, conjunctions, their ramps.
PART_PREFIX = "part."
BLEND_PREFIX = "blend."
RAMP_PREFIX = "ramp."
# Shape keys accept slider limits in [-10, 10].
LIMIT = 10.0
# On the template's Key ID: {rig key name: 1} for the keys a point-cache bake
# muted (services.bake), renamed with its slider.
BAKE_MUTED = "dmorph_bake_muted"


def slider_prop_name(name):
    """Custom property that holds the value of the slider called ``name``."""
    return PROP_PREFIX + name


def rig_key_name(name):
    """Shape key the rig writes for the slider called ``name``."""
    return RIG_KEY_PREFIX + name


def sample_key_name(name, k):
    """In-between shape key ``k`` of the sampled slider called ``name``."""
    return f"{RIG_KEY_PREFIX}{name}{SAMPLE_SEPARATOR}{k}"


def slider_key_names(name, key_names):
    """Which of ``key_names`` belong to the slider called ``name``: its
    linear key ``dmorph:<name>`` and its in-betweens ``dmorph:<name>@<k>``."""
    own = rig_key_name(name)
    return [k for k in key_names
            if k == own or (k.startswith(own + SAMPLE_SEPARATOR)
                            and k[len(own) + 1:].isdigit())]


def _clean_name(name):
    # Quotes and backslashes would break the '["dm_..."]' data paths; '@'
    # separates a sampled slider's name from its in-between number.
    name = name.replace('"', "'").replace("\\", "/").replace(SAMPLE_SEPARATOR, "_").strip()
    return name or "Slider"


def unique_slider_name(ob, base, ignore=None):
    """``base``, or ``base.001`` etc. if another slider of ``ob`` has that name."""
    taken = {s.name for s in ob.dmorph.sliders if s != ignore}
    if base not in taken:
        return base
    stem, _, suffix = base.rpartition(".")
    if not (stem and suffix.isdigit()):
        stem = base
    k = 1
    while f"{stem}.{k:03d}" in taken:
        k += 1
    return f"{stem}.{k:03d}"


def ensure_slider_prop(ob, slider):
    """Make sure the slider's custom property exists with the slider's limits.

    Returns
    -------
    str
        The property name, e.g. ``"dm_Smile"``.
    """
    key = slider_prop_name(slider.name)
    if key not in ob.keys():
        ob[key] = 0.0
    elif not isinstance(ob[key], float):
        ob[key] = float(ob[key])
    lo, hi = slider.minimum, slider.maximum
    ob.id_properties_ui(key).update(
        min=lo, max=hi, soft_min=lo, soft_max=hi, default=0.0,
        description=f"Deformation Morph slider '{slider.name}' (ω)")
    if not lo <= ob[key] <= hi:
        ob[key] = min(max(ob[key], lo), hi)
    if slider.prop_name != key:
        slider.prop_name = key
    return key


def _rename_slider(slider, context):
    """Carry the custom property, its keyframes and the rig key over to a new name."""
    ob = slider.id_data
    clean = unique_slider_name(ob, _clean_name(slider.name), ignore=slider)
    if clean != slider.name:
        slider.name = clean  # runs this callback again with the clean name
        return
    old, new = slider.prop_name, slider_prop_name(slider.name)
    if not old or old == new:
        return
    if old in ob.keys():
        value = ob[old]
        del ob[old]
        ob[new] = value
    slider.prop_name = new
    ensure_slider_prop(ob, slider)
    compat.rename_fcurves(ob, f'["{old}"]', f'["{new}"]')
    old_name = old[len(PROP_PREFIX):]
    keys = ob.data.shape_keys if ob.type == 'MESH' else None
    if keys is None:
        return
    old_key, new_key = rig_key_name(old_name), rig_key_name(slider.name)
    muted = keys[BAKE_MUTED] if BAKE_MUTED in keys.keys() else None
    for key in slider_key_names(old_name, [kb.name for kb in keys.key_blocks]):
        # Renaming a key block also re-paths the drivers on it.
        keys.key_blocks[key].name = new_key + key[len(old_key):]
        if muted is not None and key in muted.keys():
            del muted[key]
            muted[new_key + key[len(old_key):]] = 1
    if keys.animation_data is not None:
        for fc in keys.animation_data.drivers:
            for var in fc.driver.variables:
                for target in var.targets:
                    if target.id == ob and target.data_path == f'["{old}"]':
                        target.data_path = f'["{new}"]'


def _update_limits(slider, context):
    ob = slider.id_data
    if slider.prop_name:
        ensure_slider_prop(ob, slider)
    keys = ob.data.shape_keys if ob.type == 'MESH' else None
    block = keys.key_blocks.get(rig_key_name(slider.name)) if keys else None
    if block is not None and slider.minimum < slider.maximum:
        block.slider_min, block.slider_max = -LIMIT, LIMIT
        block.slider_min, block.slider_max = slider.minimum, slider.maximum
    if keys is not None and any(k != rig_key_name(slider.name) for k in slider_key_names(
            slider.name, [kb.name for kb in keys.key_blocks])):
        # In-betweens hold samples over the old range; only a rebuild re-samples.
        ob.dmorph.status = (f"Slider '{slider.name}' has a new range: build the rig again "
                            "to re-sample it")


def _poll_model_object(slider, ob):
    return ob.type == 'MESH' and ob != slider.id_data


def _poll_mesh_object(item, ob):
    return ob.type == 'MESH' and ob != item.id_data


class DMORPH_PG_merge_part(PropertyGroup):
    """One row of a merge slider: a painted part and the model it comes from."""

    part: StringProperty(name="Part", description="Vertex group of the part, e.g. part.head")
    source: EnumProperty(
        name="From",
        items=[('TEMPLATE', "Template", "The template's own shape (the Basis)"),
               ('SHAPE_KEY', "Shape Key", "A shape key of the template"),
               ('OBJECT', "Object", "Another mesh object with the same vertex count and order")],
        default='SHAPE_KEY',
        description="Where this part's shape comes from: the template, one of its shape keys or "
                    "another mesh")
    model_key: StringProperty(name="Shape Key", description="Shape key the part comes from")
    model_object: PointerProperty(
        name="Object", type=bpy.types.Object, poll=_poll_mesh_object,
        description="Mesh object the part comes from, in correspondence with the template")


class DMORPH_PG_slider(PropertyGroup):
    """One ω-slider: a unified model blended into the template over a field."""

    name: StringProperty(name="Name", default="Slider", update=_rename_slider,
                         description="Slider name: its value is the template's custom property "
                                     "dm_<name>, its rig key dmorph:<name>")
    prop_name: StringProperty(
        name="Value Property", options={'HIDDEN'},
        description="Custom property of the template that holds this slider's value")
    model_kind: EnumProperty(
        name="Model",
        items=[('SHAPE_KEY', "Shape Key", "A shape key of the template"),
               ('OBJECT', "Object", "Another mesh object with the same vertex count and order")],
        default='SHAPE_KEY',
        description="Whether the model is a shape key of the template or another mesh object")
    model_key: StringProperty(name="Shape Key", description="Shape key of the template used as model")
    model_object: PointerProperty(
        name="Object", type=bpy.types.Object, poll=_poll_model_object,
        description="Mesh object in correspondence with the template")
    field: EnumProperty(
        name="Field",
        items=[('WHOLE', "Whole Mesh", "The same ω everywhere"),
               ('PART', "Part", "ω painted as a vertex group (part.*) of the template"),
               ('AXIS', "Axis Ramp", "ω rising with height along an axis")],
        default='WHOLE',
        description="Where on the mesh the slider acts: everywhere, a painted part, or a ramp "
                    "along an axis")
    part: StringProperty(name="Part", description="Vertex group of the template, e.g. part.head")
    axis: EnumProperty(
        name="Axis", items=[('X', "X", ""), ('Y', "Y", ""), ('Z', "Z", "")], default='Z',
        description="Axis along which the ramp rises")
    ramp_low: FloatProperty(
        name="Ramp Start", min=0.0, max=1.0, default=0.0, subtype='FACTOR',
        description="Height (share of the extent along the axis) where ω starts to rise")
    ramp_high: FloatProperty(
        name="Ramp End", min=0.0, max=1.0, default=1.0, subtype='FACTOR',
        description="Height (share of the extent along the axis) where ω reaches 1")
    kind: EnumProperty(
        name="Kind",
        items=[('MORPH', "Morph", "Blend a model into the template"),
               ('SIZE', "Size", "Scale a part through its ramp: factor s^ω "
                                "(core.parts.resize_part)"),
               ('MERGE', "Merge", "Each part from its chosen model, blended across the "
                                  "conjunctions (core.parts.merge); ω goes from the template "
                                  "to the merged creature")],
        default='MORPH',
        description="What the slider does: blend a model in, resize a part, or merge parts of "
                    "several models")
    mode: EnumProperty(
        name="Mode",
        items=[('LINEAR', "Linear", "Eq. 2: one exact shape key (a turning part collapses "
                                    "half-way)"),
               ('POSE', "Pose-Separated", "Eq. 8: each rigid part (part.* groups) turns by a "
                                         "slerped rotation, its shape blends linearly; sampled "
                                         "as in-between keys"),
               ('TRIANGLE', "Per-Triangle", "Polar Q = RS per triangle, R slerped, S linear; "
                                            "needs no parts; sampled as in-between keys")],
        default='LINEAR',
        description="How ω blends the deformation matrices: linearly, or rotations apart from "
                    "shape")
    samples: IntProperty(
        name="Samples", min=2, max=64, default=8,
        description="Values of ω a non-linear slider is solved at, ends included; each "
                    "becomes an in-between shape key, played by hat functions of the slider")
    size_factor: FloatProperty(
        name="Size at 1", min=0.01, max=100.0, soft_min=0.1, soft_max=10.0, default=2.0,
        description="Scale of the part at ω = 1 (ω = -1 gives its inverse, 0 the template)")
    merge_parts: CollectionProperty(type=DMORPH_PG_merge_part,
                                    description="Rows of a merge slider: each part and the model "
                                                "it comes from")
    active_merge_part: IntProperty(name="Active Merge Part", default=0, min=0,
                                   description="Row selected in the merge parts list")
    merge_mode: EnumProperty(
        name="Merge Blend",
        items=[('LINEAR', "Linear", "Eq. 2: matrices blended linearly in the conjunctions"),
               ('POLAR', "Polar", "Rotations and stretches blended apart in the conjunctions "
                                  "(models whose parts differ in pose)")],
        default='LINEAR',
        description="How the parts' deformations blend in the conjunctions")
    merge_stiffness: FloatProperty(
        name="Part Stiffness", min=0.01, soft_max=20.0, default=5.0,
        description="Weight of the parts' edges against the conjunction's in the solve: "
                    "above 1 each part keeps its own shape and the conjunction takes the "
                    "mismatch (1 is the paper's plain solve)")
    merge_keep_sizes: BoolProperty(
        name="Keep Sizes", default=False,
        description="Merge the models at their own sizes (a part from a creature twice the "
                    "size stays twice the size); off, every model is first brought to the "
                    "body's size, as the paper does (core.parts.normalise_sizes)")
    refine: BoolProperty(
        name="Refine Interpenetration", default=False,
        description="Push the moving part out of the obstacle in every sample (eq. 4-7); "
                    "makes even a linear slider a sampled one")
    refine_moving: StringProperty(name="Moving", description="Vertex group that must stay "
                                                             "outside, e.g. part.ear")
    refine_obstacle: StringProperty(name="Obstacle", description="Vertex group it must not "
                                                                 "enter, e.g. part.head")
    refine_epsilon: FloatProperty(
        name="Epsilon", min=0.0, soft_max=0.05, default=0.003, precision=4,
        description="How far outside an offending vertex is put, as a share of the "
                    "template's bounding-box diagonal")
    refine_w_s: FloatProperty(name="Smooth Warp", min=0.0, default=1.0,
                              description="Weight w_s of the smooth-warping term (eq. 5)")
    refine_w_d: FloatProperty(name="Damping", min=1e-6, default=0.1,
                              description="Weight w_d of the damping term (eq. 6)")
    refine_iterations: IntProperty(name="Iterations", min=1, max=200, default=20,
                                   description="Bound on the refinement's solves")
    minimum: FloatProperty(
        name="Min", min=-LIMIT, max=LIMIT, default=0.0, update=_update_limits,
        description="Lowest slider value (below 0 extrapolates away from the model)")
    maximum: FloatProperty(
        name="Max", min=-LIMIT, max=LIMIT, default=1.0, update=_update_limits,
        description="Highest slider value (above 1 extrapolates past the model)")


class DMORPH_PG_template(PropertyGroup):
    """Deformation Morph settings of a template mesh object."""

    sliders: CollectionProperty(type=DMORPH_PG_slider,
                                description="The template's ω-sliders, one rig shape key each")
    active_slider: IntProperty(name="Active Slider", default=0, min=0,
                               description="Slider selected in the sliders list")
    method: EnumProperty(
        name="Method",
        items=[('NORMAL', "Normal Frames", "Sumner's closed form: each model at ω = 1 is "
                                           "reproduced exactly"),
               ('SMOOTH', "Smooth", "Regularised least squares (eq. 1) with smoothness w_s")],
        default='NORMAL',
        description="How a slider's morph is solved from the blended deformation matrices")
    w_s: FloatProperty(
        name="Smoothness", min=1e-6, default=1.0, soft_max=100.0,
        description="Weight w_s of the smoothness term of eq. 1")
    geodesic: EnumProperty(
        name="Geodesics",
        items=[('DIJKSTRA', "Dijkstra", "Shortest paths along edges (the paper)"),
               ('HEAT', "Heat", "Heat method: smoother ramps")],
        default='DIJKSTRA',
        description="How distances across a conjunction (blend.*) are measured for its ramp")
    group_name: StringProperty(
        name="Name", default="head",
        description="Name of the part or conjunction the selection buttons make "
                    "(part.<name> / blend.<name>)")
    status: StringProperty(name="Status", default="",
                           description="Outcome of the last Build Rig, Bake or slider operation")
