# SPDX-License-Identifier: GPL-3.0-or-later
"""Carry a source's poses onto a target of another topology (deformation
transfer, :mod:`core.transfer`): the options, the checks and the run that the
``transfer`` verb and Transfer Shape Keys share, on plain arrays.

:class:`TransferOptions` is the one options object of the capability: the
verb builds it from its arguments, the operator from the target's settings
(:func:`services.transfer_scene.options_from_settings`). :func:`prepare`
checks the two meshes, the marker pairs and every pose *before* the wrap
starts, so a bad pose is refused at once, naming it, and :func:`run`
computes every pose (the wrap, the factor, one batched solve) without
writing anything: the callers write only once all of it is done.
:func:`transfer_files` is the whole run on mesh files; no Blender is needed
for any of it (a ``file.blend:Object`` argument starts it, through
:mod:`services.meshfiles`).
"""

import fnmatch
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..core import transfer as core
from ..core.correspond import CorrespondenceCancelled, check_markers, read_markers
from ..core.errors import InputError
from ..core.mesh import bounding_box_diagonal
from ..core.mirror import side_weights
from . import meshfiles
from .correspond import Side, check_sides, marker_similarity, unmatched_error

__all__ = ["TransferOptions", "TransferJob", "TransferResult", "choose_keys", "prepare", "run",
           "mirror_weights", "plan_outputs", "transfer_files", "plain_report",
           "CorrespondenceCancelled"]

AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
# Share of the progress bar the wrap takes (it is nearly all the time).
WRAP_SHARE = 0.85


@dataclass(frozen=True)
class TransferOptions:
    """How a source's poses are carried onto a target.

    Attributes
    ----------
    keys : tuple of str
        Source shape keys to transfer: names or ``fnmatch`` patterns
        (``"brow*"``); empty: every key but the Basis.
    quality : {"accurate", "fast"}
        The wrap (:func:`core.transfer.transfer_wrap_options`).
    frame : {"world", "markers"}
        Gradients as they are (source and target stand in one frame) or
        turned by the markers' rotation (:class:`core.transfer.TransferSetup`).
    max_angle : float
        Triangle pairs whose normals differ more are not paired, degrees.
    reach : float
        ... nor those whose centroids are farther than this share of the
        target's diagonal.
    mirror : {"none", "plane", "group"}
        Split every key into ``<name><left>`` and ``<name><right>`` halves
        that sum to it: across the plane through the target's origin normal
        to ``mirror_axis`` (its positive side is the left one, Blender's
        convention), or by the target's vertex group ``mirror_group`` (its
        weight goes to the left half).
    mirror_axis : {"x", "y", "z"}
    seam : float
        Width of the smooth seam across the plane, a share of the target's
        diagonal (0: a step).
    mirror_group : str
    left, right : str
        Suffixes of the halves.
    min_matched : float
        The least share of the source's vertices the wrap must match on the
        target (the wrap report's ``matched``), as for the correspondence
        (``services.correspond.CorrespondOptions.min_matched``); else the
        transfer is refused before its solve. Every transfer measured
        matched 0.986-1.0 (the made cat onto the made dog, horse and cat,
        horse -> camel, cat -> lion, fast and accurate); markers shifted by
        one pair on the made dog 0.39, and went on, at exit 0, to carry the
        cat's poses onto the wrong parts of the dog.
    """

    keys: tuple = ()
    quality: str = "accurate"
    frame: str = "world"
    max_angle: float = 90.0
    reach: float = 0.02
    mirror: str = "none"
    mirror_axis: str = "x"
    seam: float = 0.05
    mirror_group: str = ""
    left: str = ".L"
    right: str = ".R"
    min_matched: float = 0.85

    def check(self, name=str):
        """The options themselves, or :class:`InputError` naming the bad one
        as ``name(field)`` gives it (a command-line flag, a panel label)."""
        if self.quality not in ("accurate", "fast"):
            raise InputError(f"{name('quality')} must be 'accurate' or 'fast', got "
                             f"{self.quality!r}")
        if self.frame not in ("world", "markers"):
            raise InputError(f"{name('frame')} must be 'world' or 'markers', got {self.frame!r}")
        if not 0 < self.max_angle <= 180:
            raise InputError(f"{name('max_angle')} must be in (0, 180], got {self.max_angle}")
        if not self.reach > 0:
            raise InputError(f"{name('reach')} must be positive, got {self.reach}")
        if self.mirror not in ("none", "plane", "group"):
            raise InputError(f"{name('mirror')} must be 'none', 'plane' or 'group', got "
                             f"{self.mirror!r}")
        if self.mirror_axis not in AXES:
            raise InputError(f"{name('mirror_axis')} must be x, y or z, got {self.mirror_axis!r}")
        if not 0 <= self.seam < 1:
            raise InputError(f"{name('seam')} must be in [0, 1), got {self.seam}")
        if not 0 <= self.min_matched <= 1:
            raise InputError(f"{name('min_matched')} must be in [0, 1], got {self.min_matched}")
        if self.mirror == "group" and not self.mirror_group:
            raise InputError(f"{name('mirror_group')}: name the vertex group that splits the keys")
        if self.mirror != "none" and (not self.left or not self.right or self.left == self.right):
            raise InputError(f"{name('left')} and {name('right')} must be two different "
                             "suffixes")
        return self

    def wrap_options(self):
        """Keyword arguments of the wrap (:func:`core.correspond.correspond`)."""
        return core.transfer_wrap_options(self.quality)

    def record(self):
        """The settings a run used, plain values, for its report."""
        return {"keys": list(self.keys), "quality": self.quality, "frame": self.frame,
                "max_angle": float(self.max_angle), "reach": float(self.reach),
                "mirror": self.mirror, "mirror_axis": self.mirror_axis,
                "seam": float(self.seam), "mirror_group": self.mirror_group,
                "min_matched": float(self.min_matched)}


@dataclass
class TransferJob:
    """Everything a transfer needs, checked: arrays only, so it may run in a thread.

    Attributes
    ----------
    source, target : services.correspond.Side
        The source at rest and the target at rest, in one frame.
    markers : (k, 2) int64 array
        ``(source vertex, target vertex)`` pairs.
    poses : (p, n_s, 3) float64 array
        Source poses, source vertex order, the frame of ``source.V``.
    pose_names : list of str
    options : TransferOptions
    warnings : list of str
    """

    source: Side
    target: Side
    markers: np.ndarray
    poses: np.ndarray
    pose_names: list
    options: TransferOptions
    warnings: list = field(default_factory=list)


@dataclass
class TransferResult:
    """The target in every pose, and how it went.

    Attributes
    ----------
    vertices : (p, n_t, 3) float64 array
        Target vertices in the target's own order, pose by pose.
    report : dict
        The set-up's report (:class:`core.transfer.TransferSetup`, wrap
        included; its ``seconds`` are the correspondence's) with ``poses``,
        ``solve_seconds`` (every pose) and ``run_seconds`` (all of it).
    """

    vertices: np.ndarray
    report: dict


def choose_keys(available, wanted, owner):
    """The names of ``available`` that the names or patterns ``wanted`` pick
    (all when empty), in ``available``'s order.

    Raises
    ------
    InputError
        A name or pattern that picks nothing (naming ``owner``), or nothing at all.
    """
    if not wanted:
        chosen = list(available)
    else:
        missing = [w for w in wanted if not fnmatch.filter(available, w)]
        if missing:
            raise InputError(f"{owner}: no shape key matches {', '.join(map(repr, missing))} "
                             f"(keys: {', '.join(available[:8]) or 'none'}"
                             f"{' ...' if len(available) > 8 else ''})")
        chosen = [a for a in available if any(fnmatch.fnmatchcase(a, w) for w in wanted)]
    if not chosen:
        raise InputError(f"{owner}: has no shape keys to transfer (only a Basis, or none)")
    return chosen


def prepare(source, target, markers, poses, pose_names, options, markers_label="markers",
            warnings=()):
    """Check a transfer's inputs and make its job.

    Parameters
    ----------
    source, target : services.correspond.Side
    markers : (k, 2) int array-like
    poses : (p, n_s, 3) float array-like
    pose_names : sequence of str
    options : TransferOptions
    markers_label : str
        What messages call the markers.
    warnings : sequence of str
        The caller's own, carried into the job.

    Returns
    -------
    TransferJob

    Raises
    ------
    InputError
        A bad option, an empty or non-finite mesh, marker pairs out of
        range or fewer than 3, no pose, a pose with another vertex count
        than the source or with NaNs; the message names the mesh or pose.
    """
    options.check()
    # The transfer has no flip of its target: its own triangles are solved for.
    warnings = list(warnings) + check_sides(source, target, flip_advice=None)
    pairs = check_markers(markers, len(source.V), len(target.V), markers_label)
    if len(pairs) < 3:
        raise InputError(f"{markers_label}: {len(pairs)} marker pairs; placing {source.label} "
                         f"on {target.label} needs at least 3")
    marker_similarity(source, target, pairs, markers_label)
    if len(pose_names) == 0:
        raise InputError(f"{source.label}: no poses to transfer")
    P = core.check_poses(poses, len(source.V), source.label, list(pose_names))
    return TransferJob(source, target, pairs, P, list(pose_names), options, warnings)


def run(job, progress=None, cancel=None):
    """Wrap, set up and solve every pose of the job (arrays only: safe in a thread).

    Parameters
    ----------
    job : TransferJob
    progress : callable, optional
        ``progress(fraction, message)``.
    cancel : callable, optional
        Asked between steps; when it returns True the run stops with
        :class:`CorrespondenceCancelled`, having made nothing.

    Returns
    -------
    TransferResult

    Raises
    ------
    services.correspond.UnmatchedError
        The wrap matched less of the source than ``options.min_matched``.
    """
    start = time.perf_counter()
    report = progress or (lambda fraction, message: None)
    options = job.options

    def wrap_progress(fraction, message):
        report(WRAP_SHARE * fraction, f"wrapping: {message}")

    names = dict(source_name=job.source.label, target_name=job.target.label)
    pairs = core.triangle_correspondence(
        job.source.V, job.source.F, job.target.V, job.target.F, job.markers,
        max_angle=options.max_angle, reach=options.reach, wrap_options=options.wrap_options(),
        progress=wrap_progress, cancel=cancel, **names)
    matched = pairs.report["wrap"]["matched"]
    if matched < options.min_matched:
        raise unmatched_error(job.source.label, job.target.label, matched, options.min_matched,
                              role="source", asked="--min-matched / Min Matched", flip=None)
    setup = core.TransferSetup(job.source.V, job.source.F, job.target.V, job.target.F, pairs,
                               frame=options.frame, **names)
    solve_start = time.perf_counter()
    out = np.empty((len(job.poses), len(job.target.V), 3))
    for where, block in setup.iter_transfer(job.poses, job.pose_names):
        if cancel is not None and cancel():
            raise CorrespondenceCancelled("the transfer was cancelled")
        out[where] = block
        report(WRAP_SHARE + (1 - WRAP_SHARE) * where.stop / len(job.poses),
               f"pose {where.stop} of {len(job.poses)}")
    if not np.isfinite(out).all():
        raise InputError(f"the transfer of {job.source.label} onto {job.target.label} is not "
                         "finite (degenerate meshes?): nothing written")
    rec = dict(setup.report, poses=len(job.poses),
               solve_seconds=time.perf_counter() - solve_start,
               run_seconds=time.perf_counter() - start)
    return TransferResult(out, rec)


def mirror_weights(V_target, options, group_weights=None):
    """Each target vertex's share of a key that goes to the left half.

    Parameters
    ----------
    V_target : (n, 3) float array
        The target at rest.
    options : TransferOptions
    group_weights : (n,) float array, optional
        The vertex group's weights (``mirror == "group"``).

    Returns
    -------
    (n,) float64 array in [0, 1]
    """
    if options.mirror == "group":
        return np.clip(np.asarray(group_weights, dtype=np.float64), 0.0, 1.0)
    seam = options.seam * bounding_box_diagonal(V_target)
    return side_weights(V_target, normal=AXES[options.mirror_axis], seam=seam)


def _pose_stem(spec):
    path, name = meshfiles.split_blend_spec(spec)
    return name if name is not None else os.path.splitext(os.path.basename(path))[0]


def plan_outputs(pose_specs, out_dir, suffix=".obj"):
    """``DIR/<pose stem><suffix>`` for each pose, refusing two poses of one stem.

    Returns
    -------
    list of str
    """
    stems = [_pose_stem(p) for p in pose_specs]
    clash = sorted({s for s in stems if stems.count(s) > 1})
    if clash:
        raise InputError(f"several poses have the stem {clash}: their outputs would collide")
    return [os.path.join(out_dir, stem + suffix) for stem in stems]


def transfer_files(source_spec, target_spec, markers_path, pose_specs, outs, options,
                   progress=None, axes=None):
    """Carry pose files of a source mesh onto a target mesh and write each.

    Every pose is read and checked before the wrap, and the outputs are
    written only once every pose is solved (each beside its destination,
    then renamed into place); a failure while writing removes those already
    written, so a failed run leaves nothing.

    Parameters
    ----------
    source_spec, target_spec : str
        Mesh files (or ``file.blend:Object``): the source at rest, the target.
    markers_path : str
        Marker pairs, source vertex first (:func:`core.correspond.read_markers`).
    pose_specs : sequence of str
        Mesh files of the source in other poses (its vertex count and order).
    outs : sequence of str
        Where each pose's target goes (OBJ, PLY or OFF: the target's vertex order).
    options : TransferOptions
    progress : callable, optional
    axes : core.axes.FileAxes, optional
        The mesh files' frame (``--up``/``--forward``): read into Blender's,
        the results written back into it.

    Returns
    -------
    dict
        The run's report (:func:`run`'s) with ``source``, ``target``,
        ``outputs`` (pose -> file), ``options``, ``warnings`` and
        ``seconds_total``.
    """
    start = time.perf_counter()
    source, F_source = meshfiles.load_triangles(source_spec, axes)
    target, F_target = meshfiles.load_triangles(target_spec, axes)
    poses = []
    for spec in pose_specs:
        pose = meshfiles.load_mesh(spec, axes)
        if len(pose.V) != len(source.V):
            raise InputError(f"{spec}: has {len(pose.V)} vertices, the source {source_spec} has "
                             f"{len(source.V)}; a pose must have the source's vertices, in its "
                             "order")
        poses.append(pose.V)
    job = prepare(Side(source_spec, source_spec, source.V, F_source),
                  Side(target_spec, target_spec, target.V, F_target),
                  read_markers(markers_path), np.stack(poses), list(pose_specs), options,
                  markers_label=markers_path)
    result = run(job, progress=progress)
    written = []
    try:
        for out, V in zip(outs, result.vertices):
            meshfiles.save_atomic(out, V, target, axes)
            written.append(out)
    except BaseException:
        for out in written:
            os.remove(out)
        raise
    return dict(plain_report(result.report), source=source_spec, target=target_spec,
                outputs=dict(zip(pose_specs, outs)), options=options.record(),
                warnings=job.warnings + list(result.report.get("warnings", [])),
                seconds_total=round(time.perf_counter() - start, 4))


def plain_report(value):
    """A report with numpy scalars and arrays made plain (JSON, ID properties)."""
    if isinstance(value, dict):
        return {str(k): plain_report(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_report(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
