# SPDX-License-Identifier: GPL-3.0-or-later
"""Build Rig: shape keys that play each ω-slider of a template.

Linear sliders (eq. 2): eq. 2 and eq. 3 are linear in the weights, so the
least-squares morph at slider values ω is ``x(ω) = x_basis + sum_s ω_s Δ_s``.
Each slider's Δ_s (its model over its ω field at value 1) becomes the shape
key ``dmorph:<slider>`` relative to the Basis, and an AVERAGE driver (no
Python, so no script auto-run) sets the key's value from the template's
custom property ``["dm_<slider>"]``. Blender's own shape-key mix then *is*
the morph, live and without this extension.

Sampled sliders: pose-separated (eq. 8) and per-triangle blends, size
sliders (``s^ω``) and any slider with interpenetration refinement are not
linear in ω. They are solved at N values ω_0 < … < ω_{N-1}
(:func:`core.parts.sample_slider`: 0 always among them when it is in range)
and written as in-between keys ``dmorph:<slider>@<k>``. Each in-between's
driver is an AVERAGE driver on the same property whose F-curve holds the
breakpoints of the sample's hat function (LINEAR interpolation, CONSTANT
extrapolation, :func:`core.parts.hat_keyframes`): the mix is exact at every
sample and piecewise linear between, still with no Python. The sample at
ω = 0 is the Basis and gets no key.

Merge sliders take their model from :func:`core.parts.merge` (each painted
part from its chosen model, the models first brought to the body's size
unless the slider keeps their sizes); size sliders scale a part through its ramp
(:func:`core.parts.resize_part`). Parts come from ``part.*`` / ``blend.*``
vertex groups (:mod:`services.parts`).

:class:`SliderSolver` is what Build Rig and the point-cache bake
(:mod:`services.bake`) share: every slider's inputs read and checked, and
their shapes at any ω. :func:`build_rig` computes everything before it
writes anything, so a bad input raises :class:`RigError` and leaves the
object as it was.
"""

import contextlib
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from ..bridge import compat, shape_keys, vertex_groups
from ..bridge import mesh as mesh_io
from ..core import blend, morph
from ..core import parts as core_parts
from ..core.collide import refine_shapes
from ..core.deformation import matrices_to_models
from ..core.mesh import bounding_box_diagonal
from ..properties.template import ensure_slider_prop, rig_key_name, sample_key_name
from .mesh_pair import check_keys_writable
from .parts import PartsError, part_group_names, read_parts
from .progress import reporter
from .template import RigError, is_rig_key, read_template

__all__ = ["RigError", "RigResult", "SliderInput", "SliderSolver", "read_template",
           "is_sampled", "is_rig_key", "build_rig", "clear_rig", "SOLVE_SHARE"]

# The share of a build's progress its solves take (the key writes the rest).
SOLVE_SHARE = 0.8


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


def is_sampled(slider):
    """True when the slider is not linear in ω and is played by in-betweens."""
    return slider.kind == 'SIZE' or slider.mode != 'LINEAR' or slider.refine


@dataclass
class SliderInput:
    """One slider, read and checked.

    Attributes
    ----------
    slider : the template's slider item (``DMORPH_PG_slider``)
    where : str
        Names the slider in messages.
    model : (n, 3) float64 array or None
        Its model's positions in the template's frame (None for a Size slider).
    field : (m,) float64 array or None
        Its ω field over the faces at value 1 (None for a Size slider).
    Q : (m, 3, 3) float64 array or None
        The model's deformation matrices.
    delta : (n, 3) float64 array or None
        A linear slider's exact offset at ω = 1.
    """

    slider: object
    where: str
    model: np.ndarray = None
    field: np.ndarray = None
    Q: np.ndarray = None
    delta: np.ndarray = None


@contextlib.contextmanager
def solving(ob):
    """Numerical failures of a solve become a :class:`RigError` naming ``ob``."""
    try:
        yield
    except RigError:
        raise
    except (ValueError, np.linalg.LinAlgError) as error:
        raise RigError(f"'{ob.name}': the morph could not be solved: {error}") from None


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


class SliderSolver:
    """The sliders of one template: their inputs read and checked, their
    shapes at any ω. Nothing is written.

    Parameters
    ----------
    ob : bpy.types.Object
        The template (a mesh object with sliders).
    backend : str, optional
        Sparse solver back-end.

    Attributes
    ----------
    V : (n, 3) float64 array
        The Basis.
    F : (m, 3) int64 array
    sliders : the template's slider items
    warnings : list of str
        The template's warnings, then any the solves add (refinement that
        did not converge).
    """

    def __init__(self, ob, backend=None):
        self.ob = ob
        self.V, self.F, self.warnings = read_template(ob)
        self.sliders = _check_sliders(ob)
        settings = ob.dmorph
        self.method = settings.method.lower()
        self.options = {"w_s": settings.w_s} if settings.method == 'SMOOTH' else {}
        self.backend = backend
        self._setup = None

    def parts(self, who):
        """The painted parts and their ramps (:func:`services.parts.read_parts`), read once."""
        if self._setup is None:
            try:
                self._setup = read_parts(self.ob, self.V, self.F)
            except PartsError as error:
                raise RigError(f"{who}: {error}") from None
        return self._setup

    def matrices(self, models):
        return matrices_to_models(self.V, models, self.F, self.method, **self.options)

    def inputs(self, sliders):
        """Every slider's :class:`SliderInput`, with the matrices of the ones
        that have a model and the offsets of the linear ones (one batched
        solve for all of them)."""
        items = []
        for slider in sliders:
            item = SliderInput(slider, f"slider '{slider.name}' of '{self.ob.name}'")
            if slider.kind == 'MORPH':
                item.model = self._positions(item.where, slider.model_kind, slider.model_key,
                                             slider.model_object)
            elif slider.kind == 'MERGE':
                item.model = self._merged_model(slider, item.where)
            if slider.kind != 'SIZE':
                item.field = self._face_field(slider, item.where)
            items.append(item)
        with_model = [item for item in items if item.model is not None]
        if with_model:
            for item, Q in zip(with_model, self.matrices(np.stack([i.model for i in with_model]))):
                item.Q = Q
        linear = [item for item in with_model if not is_sampled(item.slider)]
        if linear:
            deltas = morph.slider_deltas(
                self.V, self.F, np.stack([i.model for i in linear]),
                np.stack([i.field for i in linear]), method=self.method, backend=self.backend,
                Q=np.stack([i.Q for i in linear]))
            for item, delta in zip(linear, deltas):
                item.delta = delta
        return items

    def shapes(self, item, omegas):
        """(N, n, 3) shapes of a sampled slider at the values ``omegas``, refined
        when it asks for it."""
        slider, where = item.slider, item.where
        if slider.kind == 'SIZE':
            shapes = self._sized(slider, where, omegas)
        else:
            morpher = core_parts.Morpher(self.V, self.F, item.model, Q=item.Q,
                                         backend=self.backend)
            mode = {'LINEAR': "linear", 'POSE': "pose", 'TRIANGLE': "triangle"}[slider.mode]
            options = {}
            if mode == "pose":
                setup = self.parts(where)
                options = dict(rotation_weights=setup.vertex_weights, rotation_parts=setup.painted)
            shapes = morpher.blend_function(mode, field=item.field, **options)(omegas)
        return self._refined(slider, where, shapes) if slider.refine else shapes

    def _positions(self, where, kind, key_name, model_object):
        """(n, 3) positions of a model (a shape key of the template or another
        object) in the template's frame; ``where`` starts the error messages."""
        ob, n = self.ob, len(self.V)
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
            unseen = mesh_io.unseen_changes(model)
            warning = (f"{where}: the viewport shows model '{model.name}' changed by its "
                       f"{', '.join(unseen[:6])}; the rig reads its mesh without them")
            if unseen and warning not in self.warnings:
                self.warnings.append(warning)
        if not np.isfinite(M).all():
            bad = np.flatnonzero(~np.isfinite(M).all(axis=1))
            raise RigError(f"{where}: {what} has {len(bad)} vertices with NaN or infinite "
                           f"coordinates (first: {bad[:5].tolist()})")
        return M

    def _part_group(self, slider, where):
        """The slider's part (a vertex group of the template), checked."""
        if not slider.part:
            raise RigError(f"{where}: no part (vertex group) chosen")
        if self.ob.vertex_groups.get(slider.part) is None:
            raise RigError(f"{where}: '{self.ob.name}' has no vertex group '{slider.part}'")
        return slider.part

    def _face_field(self, slider, where):
        """(m,) ω field of a slider at value 1."""
        if slider.field == 'WHOLE':
            return blend.omega_global(len(self.F), 1.0)
        if slider.field == 'PART':
            group = self._part_group(slider, where)
            return blend.omega_from_vertex_weights(self.F,
                                                   vertex_groups.read_weights(self.ob, group))
        return blend.omega_axis_ramp(self.V, self.F, slider.axis, slider.ramp_low,
                                     slider.ramp_high)

    def _part_ramp(self, slider, where):
        """(n,) weight of the slider's part: its ramp when it is a ``part.*``
        group, else the painted weights of the group as they are."""
        group = self._part_group(slider, where)
        if group in part_group_names(self.ob)[0]:
            setup = self.parts(where)
            return setup.vertex_weights[setup.index(group)]
        return vertex_groups.read_weights(self.ob, group)

    def _merged_model(self, slider, where):
        """(n, 3) the merged creature of a merge slider (:func:`core.parts.merge`)."""
        ob, V, F = self.ob, self.V, self.F
        if len(slider.merge_parts) == 0:
            raise RigError(f"{where}: no parts chosen to merge: add a part and the model it "
                           "comes from")
        setup = self.parts(where)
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
                positions = sources[key] if key in sources else self._positions(
                    f"{where}, part '{row.part}'", row.source, row.model_key, row.model_object)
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
                                Q_models=self.matrices(models),
                                part_stiffness=slider.merge_stiffness, backend=self.backend,
                                sizes="keep" if slider.merge_keep_sizes else "normalise")

    def _sized(self, slider, where, omegas):
        """(N, n, 3) a size slider's shapes: the part scaled by ``s**ω`` through its ramp."""
        V, F = self.V, self.F
        w = np.clip(self._part_ramp(slider, where), 0.0, 1.0)
        if not np.any(w > 0):
            raise RigError(f"{where}: part '{slider.part}' has no vertex with weight")
        wf = w[F].mean(axis=1)
        identity = np.broadcast_to(np.eye(3), (len(F), 3, 3))
        # The shapes core.parts.resize_part(V, F, w, s**ω) gives, in one
        # batched solve: the body (weight 0) held exactly, the ramp takes the change.
        Qs = np.stack([core_parts.scale_matrices(identity, wf, slider.size_factor ** om)
                       for om in omegas])
        morpher = core_parts.Morpher(V, F, backend=self.backend)
        rest = w <= 0
        return morpher.solve(Qs, V, fixed=rest) if rest.any() else morpher.solve(Qs, V)

    def _refined(self, slider, where, shapes):
        """The samples with the moving part pushed out of the obstacle (eq. 4-7)."""
        ob = self.ob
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
        epsilon = slider.refine_epsilon * bounding_box_diagonal(self.V)
        X, results = refine_shapes(shapes, self.F, moving, obstacle, epsilon,
                                   w_s=slider.refine_w_s, w_d=slider.refine_w_d,
                                   max_iterations=slider.refine_iterations)
        stuck = [r for r in results if not r.converged]
        if stuck:
            self.warnings.append(f"{where}: {len(stuck)} of {len(results)} samples still have "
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


def _planned_keys(solver, progress):
    """Every slider's keys as (name, absolute positions, driver breakpoints or None),
    and the sample values of the sampled sliders. ``progress(fraction, message)``
    runs 0 to :data:`SOLVE_SHARE`: after the one batched solve of the linear
    sliders, then after each sampled slider."""
    V = solver.V
    diag = bounding_box_diagonal(V)
    planned = {slider.name: [] for slider in solver.sliders}
    samples = {}
    progress(0.0, f"solving {len(solver.sliders)} slider(s)")
    items = solver.inputs(solver.sliders)
    sampled_count = sum(item.delta is None for item in items)
    done = 0
    progress(SOLVE_SHARE / (1 + sampled_count), f"{len(items) - sampled_count} linear slider(s) "
                                                "solved")
    for item in items:
        name = item.slider.name
        if item.delta is not None:
            planned[name].append((rig_key_name(name), V + item.delta, None))
            continue
        sampled = core_parts.sample_slider(lambda omegas, item=item: solver.shapes(item, omegas),
                                           item.slider.samples, item.slider.minimum,
                                           item.slider.maximum)
        samples[name] = sampled.omegas
        for k, (shape, points) in enumerate(zip(sampled.shapes, sampled.keyframes())):
            # A sample equal to the Basis (the one at ω = 0) adds nothing
            # to the mix: no key for it.
            if np.abs(shape - V).max() > 1e-9 * diag:
                planned[name].append((sample_key_name(name, k), shape, points))
        done += 1
        progress(SOLVE_SHARE * (1 + done) / (1 + sampled_count),
                 f"slider '{name}' sampled at {len(sampled.omegas)} values")
    return planned, samples


def build_rig(ob, backend=None, progress=None):
    """Compute and write the rig of a template object.

    Parameters
    ----------
    ob : bpy.types.Object
        The template: a mesh object whose ``ob.dmorph.sliders`` name the models.
        Must not be in Edit Mode (leaving Edit Mode would overwrite the keys).
    backend : str, optional
        Sparse solver back-end.
    progress : callable, optional
        ``progress(fraction, message)``, fraction 0 to 1: after the linear
        sliders' solve, after each sampled slider, after each slider's keys
        are written.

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
    progress = reporter(progress)
    solver = SliderSolver(ob, backend)
    check_keys_writable(ob, "template", RigError)
    with solving(ob):
        planned, samples = _planned_keys(solver, progress)
    for name, keys in planned.items():
        for key, X, _ in keys:
            if not np.isfinite(X).all():
                raise RigError(f"slider '{name}' of '{ob.name}': the solve gave non-finite "
                               f"positions for '{key}'")

    # Nothing has been written so far; from here on only writes.
    wanted = [key for keys in planned.values() for key, _, _ in keys]
    removed = shape_keys.remove_keys(ob, lambda name: is_rig_key(name) and name not in wanted)
    basis = shape_keys.ensure_basis(ob)
    for index, slider in enumerate(solver.sliders):
        prop = ensure_slider_prop(ob, slider)
        for key, X, points in planned[slider.name]:
            block = shape_keys.write_key(ob, key, X, relative_key=basis)
            block.slider_min, block.slider_max = -10.0, 10.0
            if points is None:
                block.slider_min, block.slider_max = slider.minimum, slider.maximum
            else:
                block.slider_min, block.slider_max = 0.0, 1.0
            _driven_by(block, ob, prop, points)
        progress(SOLVE_SHARE + (1 - SOLVE_SHARE) * (index + 1) / len(solver.sliders),
                 f"keys of slider '{slider.name}' written")
    ob.data.update()
    return RigResult(keys=wanted, removed=removed, warnings=solver.warnings,
                     seconds=time.perf_counter() - start, samples=samples)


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
