# SPDX-License-Identifier: GPL-3.0-or-later
"""Wrap the template onto a target (issue 3, DESIGN §3.8): ``dmorph.correspond``.

The template is the active object, the target the panel's choice or the
other selected mesh. Both meshes and their marker pairs (vertex groups
``marker.*``, see :mod:`operators.markers`) are read once, everything is
checked, and :func:`core.correspond.correspond` runs on plain arrays. The
result, the unified model, becomes a shape key on the template named after
the target, and the fit report is stored on the template's Key ID as
``key["dmorph_fit"][<key name>]`` (a dict custom property).

Frames: the target is read in the template's local frame (so object
transforms, including a non-uniform scale, count as the user sees them).
The key is, by default, mapped back by the inverse of the markers'
similarity, so the unified model sits where the template is and has its
size (``frame = 'TEMPLATE'``); ``'TARGET'`` keeps it where the target is.

In the UI the run is modal: a worker thread runs the core (numpy/scipy
release the GIL in the heavy parts) while a timer moves the progress bar
and the status-bar text; Esc asks the core to stop at its next step. A
cancelled or failed run writes nothing. ``execute()`` runs the same to the
end synchronously (headless Blender has no event loop).
"""

import dataclasses
import threading
import time

import bpy
import numpy as np
from bpy.props import (
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)
from bpy.types import PropertyGroup

from ..core.errors import InputError
from ..bridge import markers as bm_markers
from ..bridge import shape_keys
from ..bridge.markers import MarkerError
from ..bridge.mesh import read_mesh, vertices_in_space_of
from .modal import ModalProgress

__all__ = ["CorrespondError", "Job", "prepare", "run_job", "write_result", "fit_report",
           "FIT_PROPERTY", "DMORPH_PG_correspond", "DMORPH_OT_correspond"]

FIT_PROPERTY = "dmorph_fit"

# Figures of the core's report kept on the Key ID (all plain numbers / names).
_REPORT_FIELDS = ("mean_distance_rel", "max_distance_rel", "mean_distance", "max_distance",
                  "matched", "flipped", "seconds", "markers", "marker_mean", "marker_max",
                  "coverage_mean_rel", "coverage_max_rel", "vertices", "triangles",
                  "target_vertices", "target_diagonal", "solves")


class CorrespondError(InputError):
    """Inputs the correspondence cannot run on; the message names the object."""


def _schedule_changed(settings, context):
    # The paper as written (and the CLI's "--schedule paper --max-angle 90
    # --reverse 0"): switching the schedule brings its cut-offs along.
    if settings.schedule == 'PAPER':
        settings.max_angle, settings.reverse = 90.0, 0.0
    else:
        settings.max_angle, settings.reverse = 60.0, 1.0


def _is_mesh(settings, ob):
    return ob.type == 'MESH'


class DMORPH_PG_correspond(PropertyGroup):
    """Correspondence settings of a template object, and its last status."""

    target: PointerProperty(
        name="Target", type=bpy.types.Object, poll=_is_mesh,
        description="Mesh to wrap the template onto (empty: the other selected mesh)")
    schedule: EnumProperty(
        name="Schedule",
        items=[('DEFAULT', "Measured", "Markers first, then w_C 0.1 to 10 in three levels, "
                                       "markers held at w_M = 100, 60° cut-off, reverse pull: "
                                       "the weights measured best on the shared data"),
               ('PAPER', "Paper", "The paper's weights (editable below): w_S = 1, w_M = 10 "
                                  "first, then w_C 1 to 50 in four steps with w_M = 1; "
                                  "90° cut-off, no reverse pull")],
        default='DEFAULT', update=_schedule_changed)
    iterations: IntProperty(
        name="Iterations", default=4, min=1, soft_max=10,
        description="ICP iterations per weight level (closest points found afresh each): "
                    "more is slower and a little more accurate")
    w_smooth: FloatProperty(name="w_S", default=1.0, min=0.0, precision=3,
                            description="Smoothness: neighbouring triangles deform alike")
    w_identity: FloatProperty(name="w_I", default=0.001, min=0.0, precision=4,
                              description="Identity: triangles stay near their shape "
                                          "(Sumner & Popović's 0.001)")
    closest_first: FloatProperty(name="w_C From", default=1.0, min=0.0, precision=3,
                                 description="Closest-point weight of the first ICP level")
    closest_last: FloatProperty(name="w_C To", default=50.0, min=0.0, precision=2,
                                description="Closest-point weight of the last ICP level")
    steps: IntProperty(name="Levels", default=4, min=1, max=20,
                       description="ICP levels from w_C From to w_C To (geometric steps)")
    marker_first: FloatProperty(name="w_M First", default=10.0, min=0.0, precision=2,
                                description="Marker weight of the markers-only first solve")
    marker_after: FloatProperty(name="w_M After", default=1.0, min=0.0, precision=2,
                                description="Marker weight of the ICP levels")
    paper_iterations: IntProperty(name="Iterations", default=3, min=1, soft_max=10,
                                  description="ICP iterations per level of the paper's schedule")
    max_angle: FloatProperty(
        name="Max Angle", default=60.0, min=1.0, max=180.0, precision=1,
        description="Closest points whose normals differ more are ignored, degrees (the "
                    "paper's 90 lets thin parts snap to their far side; 60 measured better)")
    max_distance: FloatProperty(
        name="Max Distance", default=0.0, min=0.0, max=1.0, precision=4,
        description="Ignore closest points farther than this share of the target's "
                    "bounding-box diagonal (0: no limit)")
    reverse: FloatProperty(
        name="Reverse Pull", default=1.0, min=0.0, soft_max=5.0, precision=2,
        description="Weight of target vertices pulling the template vertex nearest them: "
                    "brings ears, toes and humps in (0: the paper's one-way closest points)")
    rigidity: FloatProperty(
        name="Rigidity", default=0.0, min=0.0, soft_max=3.0, precision=2,
        description="Hold every triangle's map near a rotation (as rigid as possible), for "
                    "targets that are poses of the template's own body: 1 with 8 iterations "
                    "brings SCAPE's true error from 0.69% to 0.45% of the diagonal. A shape "
                    "that is not a pose of the template fits worse (0: off, the paper)")
    frame: EnumProperty(
        name="Place",
        items=[('TEMPLATE', "At Template", "Map the result back by the inverse of the markers' "
                                           "similarity: the key sits where the template is"),
               ('TARGET', "At Target", "Keep the result where the target is in the scene")],
        default='TEMPLATE')
    status: StringProperty(name="Status")

    @classmethod
    def register(cls):
        # Blender calls this when the class is registered: the settings live
        # on the template object, like its rig and analysis settings.
        bpy.types.Object.dmorph_correspond = PointerProperty(type=cls)

    @classmethod
    def unregister(cls):
        del bpy.types.Object.dmorph_correspond


@dataclasses.dataclass
class Job:
    """Everything a correspondence run needs, read from the scene beforehand.

    Attributes
    ----------
    template_name, target_name, key_name : str
    V_template : (n, 3) float64 array
        Template vertices, its local frame.
    F_template : (m, 3) int64 array
    V_target : (p, 3) float64 array
        Target vertices in the template's local frame.
    F_target : (q, 3) int64 array
    markers : (k, 2) int64 array
    marker_names : list of str
    options : dict
        Keyword arguments for :func:`core.correspond.correspond`.
    frame : {'TEMPLATE', 'TARGET'}
    warnings : list of str
    settings : dict
        The settings used, for the report.
    """

    template_name: str
    target_name: str
    key_name: str
    V_template: np.ndarray
    F_template: np.ndarray
    V_target: np.ndarray
    F_target: np.ndarray
    markers: np.ndarray
    marker_names: list
    options: dict
    frame: str
    warnings: list
    settings: dict


def _schedule(settings):
    from ..core import correspond as core

    if settings.schedule == 'PAPER':
        phases = core.paper_schedule(
            w_identity=settings.w_identity,
            closest=(settings.closest_first, settings.closest_last), steps=settings.steps,
            iterations=settings.paper_iterations, marker_first=settings.marker_first,
            marker_after=settings.marker_after)
        return tuple(dataclasses.replace(p, w_smooth=settings.w_smooth) for p in phases)
    return core.default_schedule(settings.iterations)


def _check_components(template, target, V, F, V_target, pairs):
    """Every connected piece of the template needs a marker or, placed by the
    markers' similarity, to overlap the target (else nothing holds it)."""
    from ..core import correspond as core
    from ..core.mesh import MeshError, bounding_box_diagonal, used_vertices, vertex_components

    count, labels = vertex_components(F, len(V))
    used = used_vertices(F, len(V))
    pieces = np.unique(labels[used])
    if len(pieces) <= 1:
        return
    try:
        similarity = core.similarity_from_markers(V[pairs[:, 0]], V_target[pairs[:, 1]])
    except MeshError as exc:
        raise CorrespondError(f"'{template.name}' -> '{target.name}': {exc}") from exc
    aligned = core.apply_similarity(V, similarity)
    margin = 0.02 * bounding_box_diagonal(V_target)
    lo, hi = V_target.min(axis=0) - margin, V_target.max(axis=0) + margin
    marked = set(labels[pairs[:, 0]].tolist())
    for piece in pieces.tolist():
        if piece in marked:
            continue
        members = np.flatnonzero((labels == piece) & used)
        P = aligned[members]
        if np.any(P.max(axis=0) < lo) or np.any(P.min(axis=0) > hi):
            raise CorrespondError(
                f"'{template.name}': a piece of {len(members)} vertices (vertex "
                f"{int(members[0])} is on it) has no marker and, placed by the markers, does "
                f"not overlap '{target.name}': add a marker pair on it")


def prepare(template, target, settings):
    """Read and check the template, the target and their markers.

    Parameters
    ----------
    template, target : bpy.types.Object
        Mesh objects (checked).
    settings : DMORPH_PG_correspond
        Usually ``template.dmorph_correspond``.

    Returns
    -------
    Job

    Raises
    ------
    CorrespondError
        With the object named: not a mesh, the template in Edit Mode, an empty
        or NaN mesh, an empty marker group, fewer than 3 pairs, a piece
        of the template with no marker and no overlap, a key name that is the
        template's Basis.
    """
    from ..core import correspond as core
    from ..core.mesh import MeshError, require_valid

    for ob, role in ((template, "template"), (target, "target")):
        if ob is None:
            raise CorrespondError(f"no {role} object")
        if ob.type != 'MESH':
            raise CorrespondError(f"the {role} '{ob.name}' is a {ob.type.lower()} object, "
                                  "not a mesh")
    if target == template or target.data == template.data:
        raise CorrespondError(f"the target '{target.name}' is the template itself")
    if template.mode == 'EDIT':
        raise CorrespondError(f"'{template.name}' is in Edit Mode: leave it, the result is "
                              "written as a shape key")
    warnings = []
    tmesh = read_mesh(template)
    V, F = tmesh.V, tmesh.F
    F_target = read_mesh(target).F
    V_target = vertices_in_space_of(target, template)
    try:
        for label, VV, FF in ((f"'{template.name}'", V, F), (f"'{target.name}'", V_target,
                                                              F_target)):
            for w in require_valid(VV, FF, label):
                if w.kind in ("loose", "components", "degenerate"):
                    warnings.append(w.message)
    except MeshError as exc:
        raise CorrespondError(str(exc)) from exc

    try:
        found = bm_markers.pair_markers(template, target, V, V_target)
    except MarkerError as exc:
        raise CorrespondError(str(exc)) from exc
    if found.template_only:
        warnings.append(f"'{template.name}': markers with no partner on '{target.name}' are "
                        f"left out: {', '.join(found.template_only[:6])}"
                        + (" ..." if len(found.template_only) > 6 else ""))
    if found.target_only:
        warnings.append(f"'{target.name}': markers with no partner on '{template.name}' are "
                        f"left out: {', '.join(found.target_only[:6])}"
                        + (" ..." if len(found.target_only) > 6 else ""))
    if found.several:
        warnings.append(f"markers of several vertices use the vertex nearest their centroid: "
                        f"{', '.join(found.several[:6])}")
    if len(found.names) < 3:
        raise CorrespondError(
            f"'{template.name}' and '{target.name}' share {len(found.names)} marker pairs; "
            "aligning the template with the target needs at least 3 (vertex groups "
            "'marker.<name>' of one vertex, with the same name on both)")
    try:
        pairs = core.check_markers(found.pairs, len(V), len(V_target),
                                   f"markers '{template.name}' -> '{target.name}'")
    except MeshError as exc:
        raise CorrespondError(str(exc)) from exc
    _check_components(template, target, V, F, V_target, pairs)

    key_name = target.name
    basis = shape_keys.reference_key(template)
    if basis is not None and basis.name == key_name:
        raise CorrespondError(f"the target '{target.name}' has the name of the Basis key of "
                              f"'{template.name}': rename one of them")
    options = dict(schedule=_schedule(settings), max_angle=float(settings.max_angle),
                   max_distance=float(settings.max_distance) or None,
                   reverse=float(settings.reverse), w_rotation=float(settings.rigidity),
                   name=template.name, target_name=target.name)
    used = {"schedule": settings.schedule, "max_angle": float(settings.max_angle),
            "max_distance": float(settings.max_distance), "reverse": float(settings.reverse),
            "rigidity": float(settings.rigidity), "frame": settings.frame}
    if settings.schedule == 'PAPER':
        used.update(w_smooth=settings.w_smooth, w_identity=settings.w_identity,
                    closest_first=settings.closest_first, closest_last=settings.closest_last,
                    steps=settings.steps, marker_first=settings.marker_first,
                    marker_after=settings.marker_after, iterations=settings.paper_iterations)
    else:
        used["iterations"] = settings.iterations
    return Job(template.name, target.name, key_name, V, F, V_target, F_target, pairs,
               list(found.names), options, settings.frame, warnings, used)


def run_job(job, progress=None, cancel=None):
    """Run the core on the job's arrays (no Blender data touched: safe in a thread).

    Returns
    -------
    core.correspond.Correspondence
    """
    from ..core import correspond as core

    return core.correspond(job.V_template, job.F_template, job.V_target, job.F_target,
                           job.markers, progress=progress, cancel=cancel, **job.options)


def write_result(job, result):
    """Write the unified model as the key ``job.key_name`` on the template
    and its fit report on the Key ID.

    Raises
    ------
    CorrespondError
        The template went away or changed its vertex count during the run,
        or the result is not finite. Nothing is written then.

    Returns
    -------
    dict
        The stored report.
    """
    template = bpy.data.objects.get(job.template_name)
    if template is None or template.type != 'MESH':
        raise CorrespondError(f"the template '{job.template_name}' is gone")
    if len(template.data.vertices) != len(job.V_template):
        raise CorrespondError(f"'{template.name}' changed its vertex count during the run "
                              f"({len(job.V_template)} -> {len(template.data.vertices)})")
    if template.mode == 'EDIT':
        raise CorrespondError(f"'{template.name}' is in Edit Mode: the key was not written")
    V = result.in_template_frame() if job.frame == 'TEMPLATE' else result.vertices
    if not np.isfinite(V).all():
        raise CorrespondError(f"the fit of '{template.name}' onto '{job.target_name}' is not "
                              "finite")
    shape_keys.write_key(template, job.key_name, V)
    report = {}
    for name in _REPORT_FIELDS:
        value = result.report.get(name)
        if value is not None:  # plain numbers: ID properties take no numpy scalars
            report[name] = int(value) if isinstance(value, (int, np.integer)) else float(value)
    scale, rotation, translation = result.similarity
    report.update({"target": job.target_name, "frame": job.frame,
                   "similarity_scale": float(scale),
                   "similarity_rotation": np.asarray(rotation, dtype=float).ravel().tolist(),
                   "similarity_translation": np.asarray(translation, dtype=float).tolist(),
                   "marker_names": len(job.marker_names), "warnings": len(job.warnings),
                   "written": time.strftime("%Y-%m-%d %H:%M:%S")})
    report.update({f"setting_{k}": v for k, v in job.settings.items()})
    key_id = template.data.shape_keys
    if FIT_PROPERTY not in key_id.keys():
        key_id[FIT_PROPERTY] = {}
    key_id[FIT_PROPERTY][job.key_name] = report
    return report


def fit_report(ob, key_name):
    """The stored fit report of the key ``key_name`` of ``ob``, or None."""
    keys = ob.data.shape_keys if ob is not None and ob.type == 'MESH' else None
    if keys is None or FIT_PROPERTY not in keys.keys():
        return None
    fits = keys[FIT_PROPERTY]
    if key_name not in fits.keys():
        return None
    return fits[key_name].to_dict()


def summary(report):
    """One line for a user."""
    return (f"mean distance {100 * report['mean_distance_rel']:.3f}% of the target's diagonal, "
            f"max {100 * report['max_distance_rel']:.2f}%; {100 * report['matched']:.1f}% "
            f"matched; {100 * report['flipped']:.2f}% flipped; {report['seconds']:.1f} s")


class _Worker:
    """A correspondence run in a thread: progress and cancel are plain
    attributes the modal timer reads and sets."""

    def __init__(self, job):
        self.job = job
        self.fraction, self.message = 0.0, "aligning by the markers"
        self.cancel_requested = False
        self.result = self.error = None
        self.thread = threading.Thread(target=self._run, name="dmorph-correspond", daemon=True)

    def _progress(self, fraction, message):
        self.fraction, self.message = fraction, message

    def _cancel(self):
        return self.cancel_requested

    def _run(self):
        try:
            self.result = run_job(self.job, self._progress, self._cancel)
        except BaseException as exc:  # handed to the main thread, which reports it
            self.error = exc


class DMORPH_OT_correspond(ModalProgress, bpy.types.Operator):
    """Wrap the template (active object) onto the target by its marker pairs: the result is a
    shape key on the template named after the target. Esc cancels"""

    bl_idname = "dmorph.correspond"
    bl_label = "Wrap onto Target"
    bl_options = {'REGISTER', 'UNDO'}

    target: StringProperty(
        name="Target", options={'SKIP_SAVE'},
        description="Target object (empty: the panel's target, else the other selected mesh)")
    cancel_after: IntProperty(
        name="Cancel After", default=0, min=0, options={'HIDDEN', 'SKIP_SAVE'},
        description="For tests: cancel once the run has reported progress this many times "
                    "(0: never)")

    _worker = None

    @classmethod
    def poll(cls, context):
        ob = context.object
        return ob is not None and ob.type == 'MESH'

    def _prepare(self, context):
        from .markers import pair_objects

        template, target = pair_objects(context, self.target)
        return prepare(template, target, template.dmorph_correspond)

    def _finish(self, job, result):
        report = write_result(job, result)
        template = bpy.data.objects[job.template_name]
        for warning in job.warnings:
            self.report({'WARNING'}, warning)
        text = f"'{job.template_name}' -> key '{job.key_name}': {summary(report)}"
        template.dmorph_correspond.status = text
        self.report({'INFO'}, text)
        return {'FINISHED'}

    def _fail(self, context, exc):
        ob = context.object
        if ob is not None and hasattr(ob, "dmorph_correspond"):
            ob.dmorph_correspond.status = f"Error: {exc}"
        self.report({'ERROR'}, str(exc))
        return {'CANCELLED'}

    def execute(self, context):
        from ..core.correspond import CorrespondenceCancelled
        from ..core.mesh import MeshError

        try:
            job = self._prepare(context)
        except (CorrespondError, MarkerError) as exc:
            return self._fail(context, exc)
        wm = context.window_manager
        calls = [0]

        def progress(fraction, message):
            calls[0] += 1
            wm.progress_update(int(100 * fraction))

        def cancel():
            return self.cancel_after > 0 and calls[0] >= self.cancel_after

        wm.progress_begin(0, 100)
        try:
            result = run_job(job, progress, cancel)
        except CorrespondenceCancelled:
            self.report({'WARNING'}, f"cancelled: nothing written on '{job.template_name}'")
            return {'CANCELLED'}
        except (MeshError, ValueError) as exc:
            return self._fail(context, exc)
        finally:
            wm.progress_end()
        try:
            return self._finish(job, result)
        except CorrespondError as exc:
            return self._fail(context, exc)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        try:
            job = self._prepare(context)
        except (CorrespondError, MarkerError) as exc:
            return self._fail(context, exc)
        self._worker = _Worker(job)
        result = self._begin_modal(context, 100, 0.1)
        self._worker.thread.start()
        self._status(context)
        return result

    def _status(self, context):
        worker = self._worker
        job = worker.job
        state = "cancelling" if worker.cancel_requested else worker.message
        context.workspace.status_text_set(
            f"Wrapping '{job.template_name}' onto '{job.target_name}': "
            f"{100 * worker.fraction:.0f}%, {state} (Esc to cancel)")
        context.window_manager.progress_update(int(100 * worker.fraction))

    def modal(self, context, event):
        from ..core.correspond import CorrespondenceCancelled

        worker = self._worker
        if event.type == 'ESC' and event.value == 'PRESS':
            worker.cancel_requested = True
            self._status(context)
            return {'RUNNING_MODAL'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        if worker.thread.is_alive():
            self._status(context)
            return {'RUNNING_MODAL'}
        worker.thread.join()
        self._cleanup(context)
        if isinstance(worker.error, CorrespondenceCancelled):
            self.report({'WARNING'}, f"cancelled: nothing written on '{worker.job.template_name}'")
            return {'CANCELLED'}
        if worker.error is not None:
            return self._fail(context, worker.error)
        try:
            return self._finish(worker.job, worker.result)
        except CorrespondError as exc:
            return self._fail(context, exc)

    def cancel(self, context):
        # Blender ends the operator (file load, window closed): stop the worker.
        if self._worker is not None:
            self._worker.cancel_requested = True
            self._worker.thread.join()
        self._cleanup(context)


classes = (DMORPH_PG_correspond, DMORPH_OT_correspond)
