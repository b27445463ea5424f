# SPDX-License-Identifier: GPL-3.0-or-later
"""Build Rig: one exact shape key per ω-slider (DESIGN §3.4).

Eq. 2 and eq. 3 are linear in the weights, so the least-squares morph at
slider values ω is ``x(ω) = x_basis + sum_s ω_s Δ_s``. Each slider's Δ_s
(its model over its ω field at value 1) becomes the shape key
``dmorph:<slider>`` relative to the Basis, and an AVERAGE driver (no Python,
so no script auto-run) sets the key's value from the template's custom
property ``["dm_<slider>"]``. Blender's own shape-key mix then *is* the
morph, live and without this extension.

:func:`build_rig` computes everything before it writes anything, so a bad
input raises :class:`RigError` and leaves the object as it was.
"""

import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from ..bridge import mesh as mesh_io
from ..bridge import shape_keys, vertex_groups
from ..core import blend, morph
from ..core.deformation import matrices_to_models
from ..core.mesh import MeshError, require_valid
from ..properties import RIG_KEY_PREFIX, ensure_slider_prop, rig_key_name

__all__ = ["RigError", "RigResult", "read_template", "slider_inputs", "build_rig",
           "clear_rig", "is_rig_key", "DMORPH_OT_rig_build", "DMORPH_OT_rig_clear"]

# Warnings worth a user's attention; boundaries and several pieces are normal.
WARN_KINDS = ("degenerate", "non-manifold")


class RigError(ValueError):
    """An input the rig cannot be built from; the message names the object."""


@dataclass
class RigResult:
    """What :func:`build_rig` wrote.

    Attributes
    ----------
    keys : list of str
        Names of the rig's shape keys, one per slider.
    removed : list of str
        Old rig keys that no slider names any more.
    warnings : list of str
    seconds : float
        Wall time of the whole build.
    """

    keys: list
    removed: list
    warnings: list = field(default_factory=list)
    seconds: float = 0.0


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


def _model_positions(ob, slider, n):
    """(n, 3) positions of a slider's unified model in the template's frame."""
    where = f"slider '{slider.name}' of '{ob.name}'"
    if slider.model_kind == 'SHAPE_KEY':
        name = slider.model_key
        if not name:
            raise RigError(f"{where}: no model shape key chosen")
        if is_rig_key(name):
            raise RigError(f"{where}: '{name}' is one of the rig's own keys, not a model")
        if name not in shape_keys.key_names(ob):
            raise RigError(f"{where}: '{ob.name}' has no shape key '{name}'")
        M = shape_keys.read_key(ob, name)
        what = f"shape key '{name}'"
    else:
        model = slider.model_object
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


def slider_inputs(ob, V, F):
    """Models and ω fields of all sliders of ``ob``, checked.

    Returns
    -------
    models : (s, n, 3) float64 array
    fields : (s, m) float64 array
    """
    sliders = ob.dmorph.sliders
    if len(sliders) == 0:
        raise RigError(f"'{ob.name}' has no sliders: add one and choose its model")
    names = [s.name for s in sliders]
    duplicate = {name for name in names if names.count(name) > 1}
    if duplicate:
        raise RigError(f"'{ob.name}': several sliders are called {sorted(duplicate)}")
    if any(s.model_kind == 'OBJECT' for s in sliders):
        # matrix_world is refreshed by depsgraph evaluation; a script may just
        # have moved an object.
        bpy.context.view_layer.update()
    models, fields = [], []
    for slider in sliders:
        if not slider.minimum < slider.maximum:
            raise RigError(f"slider '{slider.name}' of '{ob.name}': minimum "
                           f"{slider.minimum:g} is not below maximum {slider.maximum:g}")
        models.append(_model_positions(ob, slider, len(V)))
        fields.append(_face_field(ob, slider, V, F))
    return np.stack(models), np.stack(fields)


def _driven_by(block, ob, prop):
    """(Re)make the AVERAGE driver that sets ``block.value`` from ``ob[prop]``."""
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
    return fcurve


def build_rig(ob, backend=None):
    """Compute and write the rig of a template object.

    Parameters
    ----------
    ob : bpy.types.Object
        The template: a mesh object whose ``ob.dmorph.sliders`` name the models.
        Must not be in Edit Mode (leaving Edit Mode would overwrite the keys).
    backend : str, optional
        Sparse solver back-end for :func:`core.morph.slider_deltas`.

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
    models, fields = slider_inputs(ob, V, F)
    settings = ob.dmorph
    method = settings.method.lower()
    options = {"w_s": settings.w_s} if settings.method == 'SMOOTH' else {}
    try:
        Q = matrices_to_models(V, models, F, method, **options)
        deltas = morph.slider_deltas(V, F, models, fields, method=method, backend=backend, Q=Q)
    except (MeshError, ValueError, np.linalg.LinAlgError) as error:
        raise RigError(f"'{ob.name}': the morph could not be solved: {error}") from None
    if not np.isfinite(deltas).all():
        raise RigError(f"'{ob.name}': the morph solve gave non-finite offsets")

    # Nothing has been written so far; from here on only writes.
    wanted = [rig_key_name(s.name) for s in settings.sliders]
    removed = shape_keys.remove_keys(ob, lambda name: is_rig_key(name) and name not in wanted)
    basis = shape_keys.ensure_basis(ob)
    for slider, key_name, delta in zip(settings.sliders, wanted, deltas):
        prop = ensure_slider_prop(ob, slider)
        block = shape_keys.write_key(ob, key_name, V + delta, relative_key=basis)
        block.slider_min, block.slider_max = -10.0, 10.0
        block.slider_min, block.slider_max = slider.minimum, slider.maximum
        _driven_by(block, ob, prop)
    ob.data.update()
    seconds = time.perf_counter() - start
    return RigResult(keys=wanted, removed=removed, warnings=warnings, seconds=seconds)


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


def _template(context):
    ob = context.object
    return ob if ob is not None and ob.type == 'MESH' else None


class DMORPH_OT_rig_build(bpy.types.Operator):
    """Write one shape key per slider holding its least-squares morph, driven by the slider"""

    bl_idname = "dmorph.rig_build"
    bl_label = "Build Rig"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return _template(context) is not None

    def execute(self, context):
        ob = _template(context)
        was_editing = ob.mode == 'EDIT'
        if was_editing:
            # Keys written under Edit Mode would be overwritten on leaving it.
            bpy.ops.object.mode_set(mode='OBJECT')
        try:
            result = build_rig(ob)
        except RigError as error:
            ob.dmorph.status = f"Error: {error}"
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        finally:
            if was_editing:
                bpy.ops.object.mode_set(mode='EDIT')
        for message in result.warnings:
            self.report({'WARNING'}, message)
        ob.dmorph.status = (f"Rig: {len(result.keys)} slider key(s) in {result.seconds:.2f} s"
                            + (f", {len(result.warnings)} warning(s)" if result.warnings else ""))
        self.report({'INFO'}, ob.dmorph.status)
        return {'FINISHED'}


class DMORPH_OT_rig_clear(bpy.types.Operator):
    """Remove the rig's shape keys (dmorph:*) and their drivers; your own keys stay"""

    bl_idname = "dmorph.rig_clear"
    bl_label = "Clear Rig"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return _template(context) is not None

    def execute(self, context):
        ob = _template(context)
        if ob.mode == 'EDIT':
            self.report({'ERROR'}, f"'{ob.name}' is in Edit Mode: leave it to clear the rig")
            return {'CANCELLED'}
        removed = clear_rig(ob)
        ob.dmorph.status = f"Rig cleared: {len(removed)} key(s) removed"
        self.report({'INFO'}, ob.dmorph.status)
        return {'FINISHED'}


classes = (DMORPH_OT_rig_build, DMORPH_OT_rig_clear)
