# SPDX-License-Identifier: GPL-3.0-or-later
"""Build Rig: shape keys that play each ω-slider (DESIGN §3.4–§3.7).

Linear sliders (eq. 2): eq. 2 and eq. 3 are linear in the weights, so the
least-squares morph at slider values ω is ``x(ω) = x_basis + sum_s ω_s Δ_s``.
Each slider's Δ_s (its model over its ω field at value 1) becomes the shape
key ``dmorph:<slider>`` relative to the Basis, and an AVERAGE driver (no
Python, so no script auto-run) sets the key's value from the template's
custom property ``["dm_<slider>"]``. Blender's own shape-key mix then *is*
the morph, live and without this extension.

Sampled sliders: pose-separated (eq. 8) and per-triangle blends, size
sliders (``s^ω``) and any slider with interpenetration refinement are not
linear in ω. They are solved at N values ω_0 < … < ω_{N-1} (0 always among
them when it is in range) and written as in-between keys
``dmorph:<slider>@<k>``. Each in-between's driver is an AVERAGE driver on the
same property whose F-curve holds the breakpoints of the sample's hat
function (LINEAR interpolation, CONSTANT extrapolation,
:func:`core.parts.hat_keyframes`): the mix is exact at every sample and
piecewise linear between, still with no Python. The sample at ω = 0 is the
Basis and gets no key.

Merge sliders take their model from :func:`core.parts.merge` (each painted
part from its chosen model); size sliders scale a part through its ramp
(:func:`core.parts.resize_part`). Parts come from ``part.*`` / ``blend.*``
vertex groups (:mod:`.parts`).

:func:`build_rig` computes everything before it writes anything, so a bad
input raises :class:`RigError` and leaves the object as it was.
"""

import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from ..core.errors import InputError
from ..bridge import compat, shape_keys, vertex_groups
from ..bridge import mesh as mesh_io
from ..core import blend, morph
from ..core import parts as core_parts
from ..core.collide import refine_shapes
from ..core.deformation import matrices_to_models
from ..core.mesh import MeshError, bounding_box_diagonal, require_valid
from ..properties import (RIG_KEY_PREFIX, ensure_slider_prop, rig_key_name,
                          sample_key_name)
from ..bridge.context import active_template as _template
from .template_operator import TemplateOperator

__all__ = ["RigError", "RigResult", "read_template", "slider_inputs", "slider_plan",
           "is_sampled", "build_rig", "clear_rig", "is_rig_key",
           "DMORPH_OT_rig_build", "DMORPH_OT_rig_clear"]

# Warnings worth a user's attention; boundaries and several pieces are normal.
WARN_KINDS = ("degenerate", "non-manifold")


class RigError(InputError):
    """An input the rig cannot be built from; the message names the object."""


@dataclass
class RigResult:
    """What :func:`build_rig` wrote.

    Attributes
    ----------
    keys : list of str
        Names of the rig's shape keys: one per linear slider, the
        in-betweens of the sampled ones.
    removed : list of str
        Old rig keys that no slider names any more.
    warnings : list of str
    seconds : float
        Wall time of the whole build.
    samples : dict str -> (N,) float array
        The sample values ω of each sampled slider.
    """

    keys: list
    removed: list
    warnings: list = field(default_factory=list)
    seconds: float = 0.0
    samples: dict = field(default_factory=dict)


def is_rig_key(name):
    """True for the shape keys the rig owns (``dmorph:...``)."""
    return name.startswith(RIG_KEY_PREFIX)


def read_template(ob):
    """Basis positions and triangles of the template, checked.

    Returns
    -------
    V : (n, 3) float64 array
        The Basis shape key if there is one, else the mesh vertices.
    F : (m, 3) int64 array
    warnings : list of str
    """
    if ob is None:
        raise RigError("no template object: select a mesh object")
    if ob.type != 'MESH':
        raise RigError(f"'{ob.name}' is a {ob.type.lower()} object, the template must be a mesh")
    arrays = mesh_io.read_mesh(ob)
    if len(arrays.V) == 0:
        raise RigError(f"template '{ob.name}' has no vertices")
    if len(arrays.F) == 0:
        raise RigError(f"template '{ob.name}' has no faces")
    basis = shape_keys.reference_key(ob)
    V = shape_keys.read_key(ob, basis.name) if basis is not None else arrays.V
    try:
        problems = require_valid(V, arrays.F, name=f"template '{ob.name}'")
    except MeshError as error:
        raise RigError(str(error)) from None
    warnings = [p.message for p in problems if p.kind in WARN_KINDS]
    return V, arrays.F, warnings


def _source_positions(ob, where, kind, key_name, model_object, n):
    """(n, 3) positions of a model (a shape key of ``ob`` or another object)
    in the template's frame; ``where`` starts the error messages."""
    if kind == 'SHAPE_KEY':
        name = key_name
        if not name:
            raise RigError(f"{where}: no model shape key chosen")
        if is_rig_key(name):
            raise RigError(f"{where}: '{name}' is one of the rig's own keys, not a model")
        if name not in shape_keys.key_names(ob):
            raise RigError(f"{where}: '{ob.name}' has no shape key '{name}'")
        M = shape_keys.read_key(ob, name)
        what = f"shape key '{name}'"
    else:
        model = model_object
        if model is None:
            raise RigError(f"{where}: no model object chosen")
        if model.type != 'MESH':
            raise RigError(f"{where}: model '{model.name}' is not a mesh object")
        count = len(model.data.vertices)
        if count != n:
            raise RigError(f"{where}: '{model.name}' has {count} vertices, "
                           f"the template '{ob.name}' has {n}")
        M = mesh_io.vertices_in_space_of(model, ob)
        what = f"model '{model.name}'"
    if not np.isfinite(M).all():
        bad = np.flatnonzero(~np.isfinite(M).all(axis=1))
        raise RigError(f"{where}: {what} has {len(bad)} vertices with NaN or infinite "
                       f"coordinates (first: {bad[:5].tolist()})")
    return M


def _where(ob, slider):
    return f"slider '{slider.name}' of '{ob.name}'"


def _model_positions(ob, slider, n):
    """(n, 3) positions of a slider's unified model in the template's frame."""
    return _source_positions(ob, _where(ob, slider), slider.model_kind, slider.model_key,
                             slider.model_object, n)


def _face_field(ob, slider, V, F):
    """(m,) ω field of a slider at value 1."""
    where = f"slider '{slider.name}' of '{ob.name}'"
    if slider.field == 'WHOLE':
        return blend.omega_global(len(F), 1.0)
    if slider.field == 'PART':
        if not slider.part:
            raise RigError(f"{where}: no part (vertex group) chosen")
        if ob.vertex_groups.get(slider.part) is None:
            raise RigError(f"{where}: '{ob.name}' has no vertex group '{slider.part}'")
        return blend.omega_from_vertex_weights(F, vertex_groups.read_weights(ob, slider.part))
    return blend.omega_axis_ramp(V, F, slider.axis, slider.ramp_low, slider.ramp_high)


def _check_sliders(ob):
    sliders = ob.dmorph.sliders
    if len(sliders) == 0:
        raise RigError(f"'{ob.name}' has no sliders: add one and choose its model")
    names = [s.name for s in sliders]
    duplicate = {name for name in names if names.count(name) > 1}
    if duplicate:
        raise RigError(f"'{ob.name}': several sliders are called {sorted(duplicate)}")
    for slider in sliders:
        if not slider.minimum < slider.maximum:
            raise RigError(f"slider '{slider.name}' of '{ob.name}': minimum "
                           f"{slider.minimum:g} is not below maximum {slider.maximum:g}")
    if any(s.model_kind == 'OBJECT' or s.kind == 'MERGE' for s in sliders):
        # matrix_world is refreshed by depsgraph evaluation; a script may just
        # have moved an object.
        bpy.context.view_layer.update()
    return sliders


def slider_inputs(ob, V, F):
    """Models and ω fields of the sliders of ``ob`` (all of kind Morph), checked.

    Returns
    -------
    models : (s, n, 3) float64 array
    fields : (s, m) float64 array
    """
    sliders = _check_sliders(ob)
    models, fields = [], []
    for slider in sliders:
        if slider.kind != 'MORPH':
            raise RigError(f"{_where(ob, slider)} is a {slider.kind.lower()} slider, "
                           "it has no model of its own")
        models.append(_model_positions(ob, slider, len(V)))
        fields.append(_face_field(ob, slider, V, F))
    return np.stack(models), np.stack(fields)


def slider_plan(ctx, ob, sliders, V, F):
    """What every slider needs before its keys or frames are made.

    Parameters
    ----------
    ctx : _Context
    ob : bpy.types.Object
    sliders : sequence of the template's slider items
    V : (n, 3) float64 array
    F : (m, 3) int64 array

    Returns
    -------
    inputs : list of (slider, where, model, field)
        ``where`` names the slider in messages; ``model`` (n, 3) is its
        model's positions (None for a Size slider); ``field`` (m,) its ω
        field over the faces (None for a Size slider).
    Q : dict of int -> (m, 3, 3) float64 array
        The deformation matrices of each input that has a model.
    linear_deltas : dict of int -> (n, 3) float64 array
        For each linear slider, its exact offset at ω = 1 (one batched
        solve for all of them).
    """
    inputs = []
    for slider in sliders:
        where = _where(ob, slider)
        model = None
        if slider.kind == 'MORPH':
            model = _model_positions(ob, slider, len(V))
        elif slider.kind == 'MERGE':
            model = _merged_model(ctx, slider, where)
        field_ = _face_field(ob, slider, V, F) if slider.kind != 'SIZE' else None
        inputs.append((slider, where, model, field_))
    with_model = [i for i, (_, _, model, _) in enumerate(inputs) if model is not None]
    Q = {}
    if with_model:
        Q = dict(zip(with_model, ctx.matrices(np.stack([inputs[i][2] for i in with_model]))))
    linear = [i for i in with_model if not is_sampled(inputs[i][0])]
    linear_deltas = {}
    if linear:
        deltas = morph.slider_deltas(
            V, F, np.stack([inputs[i][2] for i in linear]),
            np.stack([inputs[i][3] for i in linear]), method=ctx.method, backend=ctx.backend,
            Q=np.stack([Q[i] for i in linear]))
        linear_deltas = dict(zip(linear, deltas))
    return inputs, Q, linear_deltas


def is_sampled(slider):
    """True when the slider is not linear in ω and is played by in-betweens."""
    return slider.kind == 'SIZE' or slider.mode != 'LINEAR' or slider.refine


class _Context:
    """What several sliders of one build share, made when first asked for."""

    def __init__(self, ob, V, F, method, options, backend):
        self.ob, self.V, self.F = ob, V, F
        self.method, self.options, self.backend = method, options, backend
        self._setup = None

    def parts(self, who):
        if self._setup is None:
            from .parts import PartsError, read_parts

            try:
                self._setup = read_parts(self.ob, self.V, self.F)
            except PartsError as error:
                raise RigError(f"{who}: {error}") from None
        return self._setup

    def matrices(self, models):
        return matrices_to_models(self.V, models, self.F, self.method, **self.options)


def _part_ramp(ctx, slider, where):
    """(n,) weight of the slider's part: its ramp when it is a ``part.*``
    group, else the painted weights of the group as they are."""
    ob = ctx.ob
    if not slider.part:
        raise RigError(f"{where}: no part (vertex group) chosen")
    if ob.vertex_groups.get(slider.part) is None:
        raise RigError(f"{where}: '{ob.name}' has no vertex group '{slider.part}'")
    from .parts import part_group_names

    if slider.part in part_group_names(ob)[0]:
        setup = ctx.parts(where)
        return setup.vertex_weights[setup.index(slider.part)]
    return vertex_groups.read_weights(ob, slider.part)


def _merged_model(ctx, slider, where):
    """(n, 3) the merged creature of a merge slider (:func:`core.parts.merge`)."""
    ob, V, F = ctx.ob, ctx.V, ctx.F
    if len(slider.merge_parts) == 0:
        raise RigError(f"{where}: no parts chosen to merge: add a part and the model it "
                       "comes from")
    setup = ctx.parts(where)
    sources, weights = {}, {}
    seen = set()
    for row in slider.merge_parts:
        index = setup.index(row.part) if row.part else None
        if index is None:
            raise RigError(f"{where}: '{row.part}' is not a part of '{ob.name}' (part.* "
                           "vertex groups)")
        if index in seen:
            raise RigError(f"{where}: part '{row.part}' is listed twice")
        seen.add(index)
        if row.source == 'TEMPLATE':
            key, positions = ("template",), V
        else:
            name = row.model_key if row.source == 'SHAPE_KEY' else (
                row.model_object.name if row.model_object else "")
            key = (row.source, name)
            positions = sources[key] if key in sources else _source_positions(
                ob, f"{where}, part '{row.part}'", row.source, row.model_key,
                row.model_object, len(V))
        sources[key] = positions
        weights[key] = weights.get(key, 0.0) + setup.vertex_weights[index]
    rest = [i for i in range(len(setup.names)) if i not in seen]
    if rest:
        # Parts nobody chose stay the template's.
        sources.setdefault(("template",), V)
        weights[("template",)] = weights.get(("template",), 0.0) + \
            setup.vertex_weights[rest].sum(axis=0)
    keys = list(sources)
    models = np.stack([sources[k] for k in keys])
    W = np.stack([np.broadcast_to(weights[k], (len(V),)) for k in keys])
    return core_parts.merge(V, F, models, W, mode=slider.merge_mode.lower(),
                            Q_models=ctx.matrices(models),
                            part_stiffness=slider.merge_stiffness, backend=ctx.backend)


def _sampled_shapes(ctx, slider, where, omegas, model, Q, field):
    """(N, n, 3) shapes of a sampled slider at the values ``omegas``."""
    V, F = ctx.V, ctx.F
    if slider.kind == 'SIZE':
        w = np.clip(_part_ramp(ctx, slider, where), 0.0, 1.0)
        if not np.any(w > 0):
            raise RigError(f"{where}: part '{slider.part}' has no vertex with weight")
        wf = w[F].mean(axis=1)
        identity = np.broadcast_to(np.eye(3), (len(F), 3, 3))
        # The shapes core.parts.resize_part(V, F, w, s**ω) gives, in one
        # batched solve: the body (weight 0) held exactly, the ramp takes the change.
        Qs = np.stack([core_parts.scale_matrices(identity, wf, slider.size_factor ** om)
                       for om in omegas])
        morpher = core_parts.Morpher(V, F, backend=ctx.backend)
        rest = w <= 0
        return morpher.solve(Qs, V, fixed=rest) if rest.any() else morpher.solve(Qs, V)
    morpher = core_parts.Morpher(V, F, model, Q=Q, backend=ctx.backend)
    mode = {'LINEAR': "linear", 'POSE': "pose", 'TRIANGLE': "triangle"}[slider.mode]
    options = {}
    if mode == "pose":
        setup = ctx.parts(where)
        options = dict(rotation_weights=setup.vertex_weights, rotation_parts=setup.painted)
    return morpher.blend_function(mode, field=field, **options)(omegas)


def _refined(ctx, slider, where, shapes, warnings):
    """The samples with the moving part pushed out of the obstacle (eq. 4-7)."""
    ob = ctx.ob
    for label, group in (("moving part", slider.refine_moving),
                         ("obstacle", slider.refine_obstacle)):
        if not group:
            raise RigError(f"{where}: refinement needs a {label} (vertex group)")
        if ob.vertex_groups.get(group) is None:
            raise RigError(f"{where}: '{ob.name}' has no vertex group '{group}'")
    W = vertex_groups.read_group_weights(ob, [slider.refine_moving, slider.refine_obstacle])
    moving = W[0] > 0.5
    obstacle = (W[1] > 0.5) & ~moving
    if not moving.any() or not obstacle.any():
        raise RigError(f"{where}: the moving part and the obstacle need vertices of weight "
                       "above 0.5 each, apart from each other")
    epsilon = slider.refine_epsilon * bounding_box_diagonal(ctx.V)
    X, results = refine_shapes(shapes, ctx.F, moving, obstacle, epsilon, w_s=slider.refine_w_s,
                               w_d=slider.refine_w_d, max_iterations=slider.refine_iterations)
    stuck = [r for r in results if not r.converged]
    if stuck:
        warnings.append(f"{where}: {len(stuck)} of {len(results)} samples still have "
                        f"vertices inside '{slider.refine_obstacle}' after "
                        f"{slider.refine_iterations} iterations")
    return X


def _driven_by(block, ob, prop, points=None):
    """(Re)make the AVERAGE driver that sets ``block.value`` from ``ob[prop]``.

    Parameters
    ----------
    points : (b, 2) float array, optional
        Breakpoints ``(ω, value)`` of the driver F-curve (a hat function),
        played with LINEAR interpolation and CONSTANT extrapolation; without
        them the key's value is ω itself.
    """
    block.driver_remove("value")
    fcurve = block.driver_add("value")
    driver = fcurve.driver
    driver.type = 'AVERAGE'
    for var in list(driver.variables):
        driver.variables.remove(var)
    var = driver.variables.new()
    var.name = "omega"
    var.type = 'SINGLE_PROP'
    target = var.targets[0]
    target.id_type = 'OBJECT'
    target.id = ob
    target.data_path = f'["{prop}"]'
    if points is not None:
        compat.clear_driver_curve(fcurve)
        fcurve.keyframe_points.add(len(points))
        for point, (x, y) in zip(fcurve.keyframe_points, points):
            point.co = (float(x), float(y))
            point.interpolation = 'LINEAR'
            point.handle_left_type = point.handle_right_type = 'VECTOR'
        fcurve.extrapolation = 'CONSTANT'
        fcurve.update()
    return fcurve


def build_rig(ob, backend=None):
    """Compute and write the rig of a template object.

    Parameters
    ----------
    ob : bpy.types.Object
        The template: a mesh object whose ``ob.dmorph.sliders`` name the models.
        Must not be in Edit Mode (leaving Edit Mode would overwrite the keys).
    backend : str, optional
        Sparse solver back-end.

    Returns
    -------
    RigResult

    Raises
    ------
    RigError
        Naming the object and the problem; nothing has been written then.
    """
    start = time.perf_counter()
    if ob is not None and ob.mode == 'EDIT':
        raise RigError(f"'{ob.name}' is in Edit Mode: leave it before building the rig")
    V, F, warnings = read_template(ob)
    sliders = _check_sliders(ob)
    settings = ob.dmorph
    method = settings.method.lower()
    options = {"w_s": settings.w_s} if settings.method == 'SMOOTH' else {}
    ctx = _Context(ob, V, F, method, options, backend)
    diag = bounding_box_diagonal(V)

    # Every slider's keys as (name, absolute positions, driver breakpoints or None).
    planned = {slider.name: [] for slider in sliders}
    samples = {}
    try:
        inputs, Q, linear_deltas = slider_plan(ctx, ob, sliders, V, F)
        for i, delta in linear_deltas.items():
            slider = inputs[i][0]
            planned[slider.name].append((rig_key_name(slider.name), V + delta, None))
        for i, (slider, where, model, field_) in enumerate(inputs):
            if not is_sampled(slider):
                continue
            def shapes_at(omegas, slider=slider, where=where, model=model, i=i, field_=field_):
                shapes = _sampled_shapes(ctx, slider, where, omegas, model, Q.get(i), field_)
                return _refined(ctx, slider, where, shapes, warnings) if slider.refine else shapes

            sampled = core_parts.sample_slider(shapes_at, slider.samples, slider.minimum,
                                               slider.maximum)
            samples[slider.name] = sampled.omegas
            for k, (shape, points) in enumerate(zip(sampled.shapes, sampled.keyframes())):
                # A sample equal to the Basis (the one at ω = 0) adds nothing
                # to the mix: no key for it.
                if np.abs(shape - V).max() > 1e-9 * diag:
                    planned[slider.name].append((sample_key_name(slider.name, k), shape, points))
    except (MeshError, ValueError, np.linalg.LinAlgError) as error:
        if isinstance(error, RigError):
            raise
        raise RigError(f"'{ob.name}': the morph could not be solved: {error}") from None
    for name, keys in planned.items():
        for key, X, _ in keys:
            if not np.isfinite(X).all():
                raise RigError(f"slider '{name}' of '{ob.name}': the solve gave non-finite "
                               f"positions for '{key}'")

    # Nothing has been written so far; from here on only writes.
    wanted = [key for keys in planned.values() for key, _, _ in keys]
    removed = shape_keys.remove_keys(ob, lambda name: is_rig_key(name) and name not in wanted)
    basis = shape_keys.ensure_basis(ob)
    for slider in sliders:
        prop = ensure_slider_prop(ob, slider)
        for key, X, points in planned[slider.name]:
            block = shape_keys.write_key(ob, key, X, relative_key=basis)
            block.slider_min, block.slider_max = -10.0, 10.0
            if points is None:
                block.slider_min, block.slider_max = slider.minimum, slider.maximum
            else:
                block.slider_min, block.slider_max = 0.0, 1.0
            _driven_by(block, ob, prop, points)
    ob.data.update()
    seconds = time.perf_counter() - start
    return RigResult(keys=wanted, removed=removed, warnings=warnings, seconds=seconds,
                     samples=samples)


def clear_rig(ob):
    """Remove the rig's shape keys and their drivers; user keys stay.

    Returns
    -------
    list of str
        Names of the removed keys.
    """
    if ob is None or ob.type != 'MESH':
        return []
    removed = shape_keys.remove_keys(ob, is_rig_key)
    ob.data.update()
    return removed


class DMORPH_OT_rig_build(TemplateOperator, bpy.types.Operator):
    """Write one shape key per slider holding its least-squares morph, driven by the slider"""

    bl_idname = "dmorph.rig_build"
    bl_label = "Build Rig"

    def execute(self, context):
        ob = _template(context)
        was_editing = ob.mode == 'EDIT'
        if was_editing:
            # Keys written under Edit Mode would be overwritten on leaving it.
            bpy.ops.object.mode_set(mode='OBJECT')
        try:
            result = build_rig(ob)
        except RigError as error:
            return self._refused(ob, error)
        finally:
            if was_editing:
                bpy.ops.object.mode_set(mode='EDIT')
        for message in result.warnings:
            self.report({'WARNING'}, message)
        sampled = (f" ({len(result.samples)} sampled slider(s) with in-betweens)"
                   if result.samples else "")
        return self._finished(ob, f"Rig: {len(result.keys)} slider key(s) in "
                                  f"{result.seconds:.2f} s" + sampled
                                  + (f", {len(result.warnings)} warning(s)"
                                     if result.warnings else ""))


class DMORPH_OT_rig_clear(TemplateOperator, bpy.types.Operator):
    """Remove the rig's shape keys (dmorph:*) and their drivers; your own keys stay"""

    bl_idname = "dmorph.rig_clear"
    bl_label = "Clear Rig"

    def execute(self, context):
        ob = _template(context)
        refused = self._refuse_in_edit_mode(ob, "clear the rig")
        if refused:
            return refused
        removed = clear_rig(ob)
        return self._finished(ob, f"Rig cleared: {len(removed)} key(s) removed")


classes = (DMORPH_OT_rig_build, DMORPH_OT_rig_clear)
