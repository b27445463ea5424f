# SPDX-License-Identifier: GPL-3.0-or-later
"""Wrap a template onto a target (marker-guided non-rigid ICP, eq. 9): the
options, the checks and the run that the ``correspond`` verb and the Wrap
operator share, on plain arrays.

:class:`CorrespondOptions` is the one options object of the capability: the
verb builds it from its arguments, the operator from the template's
settings (:func:`services.correspond_scene.options_from_settings`), and both
hand it to :func:`prepare`, which checks the two meshes, that their
normals face the same way (:func:`core.mesh.piece_orientations`: the wrap
pairs points whose normals agree, so a target wound inside out matches
almost nothing), the marker pairs and that every piece of the template is
held by a marker or overlaps the target, and to :func:`run`, which refuses a
result that matched too little of the template to be a fit
(:class:`UnmatchedError`, ``min_matched``). :func:`wrap_files` is the whole run on mesh
files, as a worker of a batch runs it; no Blender is needed for any of it
(a ``file.blend:Object`` argument starts it, through :mod:`services.meshfiles`).
"""

import dataclasses
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ..core import correspond as core
from ..core.checks import Number, check_numbers
from ..core.correspond import CorrespondenceCancelled
from ..core.errors import InputError
from ..core.mesh import (bounding_box_diagonal, inspect_mesh, piece_orientations,
                         refuse_errors, used_vertices, vertex_components)
from . import meshfiles

__all__ = ["PaperWeights", "CorrespondOptions", "Side", "WrapJob", "UnmatchedError",
           "check_sides", "marker_similarity", "flipped", "prepare", "run", "accept",
           "unmatched_error", "unified_vertices", "BackgroundRun", "wrap_files",
           "CorrespondenceCancelled"]

# Mesh warnings a wrap reports; boundaries and non-manifold edges are normal in scans.
# Which way a mesh faces is the wrap's own check (prepare): only the two
# meshes' agreement matters to it.
WARN_KINDS = ("loose", "components", "degenerate", "winding")

# What the Wrap panel calls the flip, for messages of both front doors.
FLIP = "Flip Target in the Correspondence panel, --flip-target"


class UnmatchedError(InputError):
    """A wrap that ran to the end but matched too little of the template to
    be a fit: the result is refused, nothing is written."""


@dataclass(frozen=True)
class PaperWeights:
    """The weights of the paper's schedule (:func:`core.correspond.paper_schedule`):
    ``w_S``, ``w_I``, ``w_C`` from ``closest_first`` to ``closest_last`` in
    ``steps`` levels of ``iterations``, ``w_M`` first and after."""

    w_smooth: float = 1.0
    w_identity: float = 0.001
    closest_first: float = 1.0
    closest_last: float = 50.0
    steps: int = 4
    iterations: int = 3
    marker_first: float = 10.0
    marker_after: float = 1.0


_NUMBERS = {
    "iterations": Number(low=1, integer=True),
    "max_angle": Number(low=0, high=180, low_open=True),
    "max_distance": Number(low=0, low_open=True, optional=True),
    "reverse": Number(low=0),
    "rigidity": Number(low=0),
    "min_matched": Number(low=0, high=1),
}


@dataclass(frozen=True)
class CorrespondOptions:
    """How a template is wrapped onto a target.

    Attributes
    ----------
    schedule : {"default", "paper"}
        The measured weights (:func:`core.correspond.default_schedule`) or
        the paper's (``paper``).
    iterations : int
        ICP iterations per level of the default schedule.
    paper : PaperWeights
    max_angle : float
        Closest pairs whose normals differ more are ignored, degrees.
    max_distance : float or None
        Closest pairs farther than this share of the target's diagonal are
        ignored (None: no limit).
    reverse : float
        Weight of the target-to-template pull.
    rigidity : float
        The core's ``w_rotation``: each triangle's map held near a rotation.
    frame : {"target", "template"}
        Where the result is put: at the target, or mapped back by the
        inverse of the markers' similarity to where the template is.
    align : bool
        Move the template onto the target by the markers first.
    flip_target : bool
        Wind the target's triangles the other way round for the wrap (its
        normals then point the other way); the target's own data is not
        touched. For a target whose normals face otherwise than the template's.
    min_matched : float
        The least share of the template's vertices that must end within the
        match tolerance of a compatible target point (the report's
        ``matched``) for the result to be accepted (:func:`accept`).
        Measured (``benchmarks/bench_correspond.py``'s cases through
        ``core.correspond``: the made cat onto the made dog at two
        resolutions, horse -> camel, cat -> lion, the low-poly cat -> dog,
        SCAPE 0 -> 3 also decimated, FAUST 0 -> 24, TOSCA cat and dog
        0 -> 1 decimated, each with the default, fast, rigid and paper
        schedules): every legitimate wrap matched 0.970-1.0, the test
        suite's wraps through this service 0.985-1.0. Failed wraps of six
        of those cases (default and fast schedules) matched 0.06-0.75: a
        target wound inside out 0.06-0.68, marker partners shuffled
        0.28-0.69 or shifted by one pair 0.29-0.75 (SCAPE). 0.85 lies well
        between. (Without alignment, a target turned 90° or a diagonal away
        still wraps, on the markers: 0.97-1.0.) A target that covers only
        part of the template (a partial scan) matches less and wants it lower.
    """

    schedule: str = "default"
    iterations: int = 4
    paper: PaperWeights = PaperWeights()
    max_angle: float = 60.0
    max_distance: float = None
    reverse: float = 1.0
    rigidity: float = 0.0
    frame: str = "target"
    align: bool = True
    flip_target: bool = False
    min_matched: float = 0.85

    def check(self, name=str):
        """The options, their numbers as plain ``int``/``float``, or
        :class:`InputError` naming the bad one as ``name(field)`` gives it (a
        command-line flag, a panel label)."""
        if self.schedule not in ("default", "paper"):
            raise InputError(f"{name('schedule')} must be 'default' or 'paper', got "
                             f"{self.schedule!r}")
        if self.frame not in ("target", "template"):
            raise InputError(f"{name('frame')} must be 'target' or 'template', got {self.frame!r}")
        return check_numbers(self, _NUMBERS, name)

    def phases(self):
        """The weight schedule, a tuple of :class:`core.correspond.Phase`."""
        if self.schedule != "paper":
            return core.default_schedule(self.iterations)
        p = self.paper
        phases = core.paper_schedule(
            w_identity=p.w_identity, closest=(p.closest_first, p.closest_last), steps=p.steps,
            iterations=p.iterations, marker_first=p.marker_first, marker_after=p.marker_after)
        return tuple(dataclasses.replace(phase, w_smooth=p.w_smooth) for phase in phases)

    def core_options(self):
        """Keyword arguments for :func:`core.correspond.correspond`."""
        return dict(schedule=self.phases(), align="similarity" if self.align else "none",
                    max_angle=float(self.max_angle), max_distance=self.max_distance,
                    reverse=float(self.reverse), w_rotation=float(self.rigidity))

    def record(self):
        """The settings a run used, plain values, for its report."""
        used = {"schedule": self.schedule, "max_angle": float(self.max_angle),
                "max_distance": float(self.max_distance or 0.0), "reverse": float(self.reverse),
                "rigidity": float(self.rigidity), "frame": self.frame,
                "flip_target": int(self.flip_target), "min_matched": float(self.min_matched)}
        if self.schedule == "paper":
            used.update(dataclasses.asdict(self.paper))
        else:
            used["iterations"] = self.iterations
        return used


@dataclass
class Side:
    """One of the two meshes of a wrap.

    Attributes
    ----------
    name : str
        What reports call it (an object's name, a file).
    label : str
        What messages call it (``"'Cat'"``, ``"cat.obj"``).
    V : (n, 3) float64 array
    F : (m, 3) int64 array
    """

    name: str
    label: str
    V: np.ndarray
    F: np.ndarray


@dataclass
class WrapJob:
    """Everything a wrap needs, checked: arrays only, so it may run in a thread
    or another process.

    Attributes
    ----------
    template, target : Side
    markers : (k, 2) int64 array
    options : CorrespondOptions
    warnings : list of str
        About the meshes and the markers; the run goes ahead.
    mesh_warnings : list of str
        Those about the meshes alone (:func:`check_sides`), which a later
        job of the same meshes can take over.
    template_pieces : (n,) int array or None
        The connected piece of every template vertex
        (:func:`core.mesh.vertex_components`; found for the piece check of
        an aligned wrap), which a later job of the same meshes can take over
        too (the live wrap: 13 ms of a SCAPE refresh).
    marker_names : list of str
        The markers' names, where they have them (marker groups).
    key_name : str or None
        The shape key the result becomes, in a scene.
    template_uid : int or None
        In a scene, the template object's ``session_uid``: the result goes
        to that object whatever it is called by then (a rename during a
        modal run, another mesh taking its name).
    """

    template: Side
    target: Side
    markers: np.ndarray
    options: CorrespondOptions
    warnings: list = field(default_factory=list)
    marker_names: list = field(default_factory=list)
    key_name: str = None
    template_uid: int = None
    mesh_warnings: list = None
    template_pieces: np.ndarray = None


def marker_similarity(template, target, pairs, markers_label="markers"):
    """The similarity the markers place the template on the target by, or an
    :class:`InputError` naming the marker file and the mesh whose marker
    vertices are too few, all at one point or on one line (checked before
    the wrap: the core's own refusal came after it, or as a failed wrap).

    Returns
    -------
    (float, (3, 3) array, (3,) array)
        ``(s, R, t)``, :func:`core.correspond.similarity_from_markers`.
    """
    return core.similarity_from_markers(template.V[pairs[:, 0]], target.V[pairs[:, 1]],
                                        name=markers_label, sides=(template.label, target.label))


def _check_pieces(template, target, pairs, similarity, labels):
    """Every connected piece of the template needs a marker or, placed by the
    markers' similarity, to overlap the target (else nothing holds it).
    ``labels`` (n,): the piece of every template vertex."""
    V, F, V_target = template.V, template.F, target.V
    used = used_vertices(F, len(V))
    pieces = np.unique(labels[used])
    if len(pieces) <= 1:
        return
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
            raise InputError(
                f"{template.label}: a piece of {len(members)} vertices (vertex "
                f"{int(members[0])} is on it) has no marker and, placed by the markers, does "
                f"not overlap {target.label}: add a marker pair on it")


def _check_facing(template, target, orientations, was_flipped, flip_advice=FLIP):
    """Refuse a template and a target whose normals face opposite ways;
    ``orientations`` is the two sides' :class:`core.mesh.Orientations`;
    ``flip_advice`` names the caller's flip of the target (None: it has none).

    Closest pairs count only where the two meshes' normals agree (the core's
    ``max_angle``), so a target wound inside out against the template
    matches almost nothing, and the wrap ends in a shape the markers alone
    made. Only the agreement matters: both inward wrap as well as both
    outward. A mesh whose way is unknown (a sheet, a piece wound half each
    way) is not judged.

    Returns
    -------
    list of str
        Warnings: a mesh whose pieces face different ways.
    """
    ways, warnings = [], []
    for side, other, facing in ((template, target, orientations[0]),
                                (target, template, orientations[1])):
        ways.append(facing.facing())
        if ways[-1] == "mixed":
            inward = facing.first_vertex[facing.sign < 0]
            warnings.append(
                f"{side.label}: its pieces face different ways ({len(inward)} of "
                f"{len(facing.sign)} inward, the first the piece of vertex "
                f"{int(inward[0])}): the wrap matches little on pieces that face otherwise "
                f"than {other.label}")
    if set(ways) != {"outward", "inward"}:
        return warnings
    if was_flipped:
        raise InputError(
            f"{template.label} faces {ways[0]} and {target.label}, wound the other way round "
            f"for the wrap ({FLIP}), faces {ways[1]}: the wrap pairs points whose normals "
            "agree, so it would match almost nothing; turn the flip off")
    wrong = template if ways[0] == "inward" else target
    flip = (f", or wind the target the other way round for the wrap only ({flip_advice})"
            if flip_advice else "")
    raise InputError(
        f"{template.label} faces {ways[0]} and {target.label} faces {ways[1]} (the sign of "
        "their signed volumes: one is wound the other way round): the wrap pairs points whose "
        "normals agree, so it would match almost nothing; recalculate the normals of "
        f"{wrong.label} (Blender: Edit Mode, Mesh > Normals > Recalculate Outside){flip}")


def flipped(side):
    """``side`` with its triangles wound the other way round (a copy)."""
    return dataclasses.replace(side, F=np.ascontiguousarray(side.F[:, ::-1]))


def check_sides(template, target, flip_target=False, flip_advice=FLIP):
    """Refuse an empty or non-finite mesh, or a template and a target whose
    normals face opposite ways (after ``flip_target``), naming them; the
    warnings a wrap reports about its meshes. ``flip_advice`` is how the
    message names the flip of the target, None for a workflow without one
    (the transfer).

    Returns
    -------
    list of str
    """
    warnings, orientations = [], []
    for side in (template, target):
        problems, facing = inspect_mesh(side.V, side.F, side.label)
        warnings += [w.message for w in refuse_errors(problems) if w.kind in WARN_KINDS]
        orientations.append(facing)
    if flip_target:
        target = flipped(target)
        orientations[1] = piece_orientations(target.V, target.F)
    return warnings + _check_facing(template, target, orientations, flip_target, flip_advice)


def prepare(template, target, markers, options, markers_label="markers", advice="",
            warnings=None, marker_names=(), key_name=None, template_pieces=None):
    """Check a wrap's inputs and make its job.

    Parameters
    ----------
    template, target : Side
    markers : (k, 2) int array-like
        ``(template vertex, target vertex)`` pairs.
    options : CorrespondOptions
    markers_label : str
        What messages call the markers (their file, the two objects).
    advice : str
        Added to the message when there are too few markers to align.
    warnings : list of str, optional
        When the caller has checked the meshes with :func:`check_sides`
        (with ``options.flip_target``): its warnings and any of its own,
        carried into the job. Otherwise the meshes are checked here.
    marker_names, key_name
        Carried into the job.
    template_pieces : (n,) int array, optional
        The template's pieces, from an earlier job of the same template
        (:attr:`WrapJob.template_pieces`); found here otherwise.

    Returns
    -------
    WrapJob

    Raises
    ------
    InputError
        A bad option, an empty or non-finite mesh, a template and a target
        whose normals face opposite ways (after ``flip_target``), marker
        pairs out of range, fewer than 3 pairs to align by, a piece of the
        template that nothing holds; the message names the mesh or file.
    """
    options = options.check()
    mesh_warnings = check_sides(template, target, options.flip_target) if warnings is None \
        else None
    warnings = list(mesh_warnings if warnings is None else warnings)
    if options.flip_target:  # an array of the job's own: the caller's mesh is not touched
        target = flipped(target)
    pairs = core.check_markers(markers, len(template.V), len(target.V), markers_label)
    if options.align:
        if len(pairs) < 3:
            raise InputError(f"{markers_label}: {len(pairs)} marker pairs; aligning the template "
                             "needs at least 3" + (f" ({advice})" if advice else ""))
        if template_pieces is None:
            template_pieces = vertex_components(template.F, len(template.V))[1]
        _check_pieces(template, target, pairs,
                      marker_similarity(template, target, pairs, markers_label),
                      template_pieces)
    return WrapJob(template, target, pairs, options, warnings, list(marker_names), key_name,
                   mesh_warnings=mesh_warnings, template_pieces=template_pieces)


def run(job, progress=None, cancel=None, start=None, track=False):
    """Wrap the job's template onto its target (arrays only: safe in a thread).

    Parameters
    ----------
    start : core.correspond.Correspondence, optional
        An earlier wrap of the same meshes to start from (a warm start: the
        live wrap after a marker change).
    track : bool
        A cold wrap that warm starts will follow (the live wrap's first):
        it prepares their closest-point tracking (the core's ``track``).

    Returns
    -------
    core.correspond.Correspondence
        Accepted (:func:`accept`).

    Raises
    ------
    UnmatchedError
        Too little of the template matched the target.
    """
    options = job.options.core_options()
    result = core.correspond(job.template.V, job.template.F, job.target.V, job.target.F,
                             job.markers, progress=progress, cancel=cancel, start=start,
                             track=track, name=job.template.name, target_name=job.target.name,
                             **options)
    return accept(job, result)


def accept(job, result):
    """The wrap's result, unless it matched too little of the template to be a fit.

    A wrap whose closest points found nothing compatible still ends, in the
    shape the markers and smoothness alone give, with small marker
    residuals; only its ``matched`` share says it failed.

    Returns
    -------
    core.correspond.Correspondence
        ``result``; its report's ``warnings`` are added to ``job.warnings``.

    Raises
    ------
    UnmatchedError
        ``result.report["matched"]`` is below ``job.options.min_matched``;
        the message names template and target, the share and the likely
        causes (those measured: ``CorrespondOptions.min_matched``).
    """
    matched = result.report["matched"]
    if matched >= job.options.min_matched:
        # The fit's own warnings (target pieces it left out) join the job's,
        # once: a live wrap accepts many results of one job.
        job.warnings.extend(w for w in result.report.get("warnings", ())
                            if w not in job.warnings)
        return result
    raise unmatched_error(job.template.label, job.target.label, matched, job.options.min_matched)


def unmatched_error(template_label, target_label, matched, least, role="template",
                    asked="--min-matched / Min Matched", flip=FLIP):
    """The :class:`UnmatchedError` of a wrap that matched ``matched`` of the
    ``role`` mesh's vertices when ``least`` was asked (``asked`` names that
    setting, ``flip`` the flip of the target, None for a workflow without one)."""
    facing = f"'dmorph check' says which way each faces; {flip}" if flip else \
        "'dmorph check' says which way each faces"
    shown = f"{100 * matched:.1f}"
    if float(shown) >= 100 * least:  # 84.96% is not "85.0%" when 85% is asked
        shown = f"{np.floor(10000 * matched) / 100:.2f}"
    return UnmatchedError(
        f"{template_label} -> {target_label}: only {shown}% of the "
        f"{role}'s vertices matched the target (at least {100 * least:.3g}% "
        f"is asked, {asked}): the wrap failed and nothing was written. "
        "Likely causes: markers on the wrong places (pairs joining different parts), normals "
        f"facing opposite ways ({facing}), or a target that covers only part of the "
        f"{role} (then ask for less)")


def unified_vertices(result, frame):
    """The unified model where ``frame`` puts it: at the target, or at the template."""
    return result.in_template_frame() if frame == "template" else result.vertices


class BackgroundRun:
    """A wrap in a thread: progress and cancel are plain attributes a modal
    timer reads and sets (numpy and scipy release the GIL in the heavy parts).
    ``work`` is what it runs (:func:`run`; a subclass runs another capability's)."""

    work = staticmethod(run)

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
            self.result = self.work(self.job, self._progress, self._cancel)
        except BaseException as exc:  # handed to the main thread, which reports it
            self.error = exc


def wrap_files(template_spec, target_spec, markers_path, out, options, progress=None, advice="",
               axes=None):
    """Wrap a template mesh file onto a target mesh file and write the unified model.

    The output is written beside its destination and renamed into place,
    so a reader never sees half a file and a failed run leaves nothing.

    Parameters
    ----------
    template_spec, target_spec : str
        Mesh files (or ``file.blend:Object``).
    markers_path : str
        Marker pairs, template vertex first (:func:`core.correspond.read_markers`).
    out : str
        OBJ, PLY or OFF: formats that keep the template's vertex order.
    options : CorrespondOptions
    progress : callable, optional
        ``progress(fraction, message)``.
    advice : str
        What the message of too few markers to align by suggests.
    axes : core.axes.FileAxes, optional
        The mesh files' frame (``--up``/``--forward``), read into Blender's
        and the result written back into it.

    Returns
    -------
    dict
        The fit report (:func:`core.correspond.correspond`'s, with ``out``,
        ``frame``, ``schedule``, ``similarity``, ``warnings`` and
        ``seconds_total``).
    """
    start = time.perf_counter()
    template, F = meshfiles.load_triangles(template_spec, axes)
    target, F_target = meshfiles.load_triangles(target_spec, axes)
    job = prepare(Side(template_spec, template_spec, template.V, F),
                  Side(target_spec, target_spec, target.V, F_target),
                  core.read_markers(markers_path), options, markers_label=markers_path,
                  advice=advice)
    result = run(job, progress=progress)
    meshfiles.save_mesh(out, unified_vertices(result, options.frame), template, axes)
    report = dict(result.report)
    scale, rotation, translation = result.similarity
    report.update({"out": out, "frame": options.frame, "schedule": options.schedule,
                   "similarity": {"scale": scale, "rotation": rotation.tolist(),
                                  "translation": translation.tolist()},
                   "warnings": job.warnings,
                   "seconds_total": round(time.perf_counter() - start, 4)})
    return report
