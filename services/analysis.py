# SPDX-License-Identifier: GPL-3.0-or-later
"""Quantify how different models are (the paper's eq. 10-11, Fig. 3): the
options, the run and the files that the ``analyze`` verb and the Analyze
operator share, on plain arrays and mesh files.

Every model is compared with every other through PCA over its deformation
matrices from the template (:mod:`core.analysis`); the result is written as
CSV tables (distances, β, groups) and two PNG charts. The verb reads its
models from mesh files (wrapping the template onto a MESH:PAIRS model first,
through :mod:`services.correspond`); the operator reads them from the
template's shape keys and objects (:mod:`services.analysis_scene`).
"""

import os
import tempfile
from dataclasses import dataclass

import numpy as np

from ..core import analysis as core_analysis
from ..core import chart
from ..core import correspond as core_correspond
from ..core.checks import Number, check_numbers
from ..core.errors import InputError
from . import batch, correspond, meshfiles

__all__ = ["AnalysisOptions", "analyze", "write_files", "unique_names", "split_model_spec",
           "model_name", "wrap_model"]


_NUMBERS = {
    "components": Number(low=1, integer=True),
    "groups": Number(low=1, integer=True, optional=True),
    "group_distance": Number(low=0, low_open=True, optional=True),
    "smoothness": Number(low=0, low_open=True),
}


@dataclass(frozen=True)
class AnalysisOptions:
    """How models are compared.

    Attributes
    ----------
    components : int
        β dimension (the paper's 5); at most models - 1 are used.
    descriptor : {"stretch", "logstretch", "matrix"}
        S of Q = R S, log S, or the matrices Q themselves.
    scale : {"area", "none"}
        Scale each model to the template's surface area first, or not.
    groups : int or None
        Cut the hierarchy into this many groups (default: at its widest gap).
    group_distance : float or None
        Cut the hierarchy at this β distance instead.
    linkage : str
        Hierarchical clustering linkage.
    method : {"normal", "smooth"}
        The deformation matrices: Sumner's closed form or eq. 1.
    smoothness : float
        ``w_s`` of eq. 1.
    area_weighted : bool
        Weight triangles by template area instead of the paper's uniform stacking.
    """

    components: int = core_analysis.DEFAULT_COMPONENTS
    descriptor: str = "stretch"
    scale: str = "area"
    groups: int = None
    group_distance: float = None
    linkage: str = "average"
    method: str = "normal"
    smoothness: float = 1.0
    area_weighted: bool = False

    def check(self, name=str):
        """The options, or :class:`InputError` naming the bad one as ``name(field)`` gives it."""
        if self.groups is not None and self.group_distance is not None:
            raise InputError(f"give {name('groups')} or {name('group_distance')}, not both")
        return check_numbers(self, _NUMBERS, name)


def analyze(V, F, models, names, options):
    """:func:`core.analysis.analyze` of ``models`` (s, n, 3) against the template (V, F).

    Returns
    -------
    core.analysis.Analysis
    """
    options = options.check()
    method_options = {"w_s": options.smoothness} if options.method == "smooth" else {}
    return core_analysis.analyze(
        V, F, models, names, n_components=options.components, descriptor=options.descriptor,
        method=options.method, scale=options.scale, area_weighted=options.area_weighted,
        groups=options.groups, group_distance=options.group_distance,
        linkage_method=options.linkage, **method_options)


def write_files(analysis, directory, reference=0):
    """The CSV tables and PNG charts of an analysis in ``directory`` (made if missing).

    Returns
    -------
    dict
        File name to path.
    """
    os.makedirs(directory, exist_ok=True)
    paths = core_analysis.write_tables(directory, analysis, reference)
    paths.update(chart.analysis_charts(directory, analysis, reference))
    return paths


def unique_names(names):
    """Names made unique by a -2, -3… suffix on repeats, order kept."""
    seen, out = {}, []
    for name in names:
        if name in seen:
            seen[name] += 1
            candidate = f"{name}-{seen[name]}"
            while candidate in seen:
                seen[name] += 1
                candidate = f"{name}-{seen[name]}"
            name = candidate
        seen.setdefault(name, 1)
        out.append(name)
    return out


def split_model_spec(spec):
    """'cat.off:cat.pairs' -> ('cat.off', 'cat.pairs'); 'cat.off' -> ('cat.off', None).

    A ``file.blend:Object`` spec (optionally followed by ``:PAIRS``) and a
    Windows drive letter are not taken for a pairs file.
    """
    head, sep, tail = spec.rpartition(":")
    if not sep or not head or not tail:
        return spec, None
    if head.lower().endswith(".blend"):
        return spec, None          # file.blend:Object
    if len(head) == 1 and head.isalpha() and tail[:1] in ("\\", "/"):
        return spec, None          # C:\models\cat.obj
    return head, tail


def wrap_models(template_spec, template, F, wraps, axes=None, runner=None, log=None):
    """The template wrapped onto each model of ``wraps``, as :func:`wrap_model`
    gives it: one after another here, or as the tasks of a batch
    (:mod:`services.batch`: ``--jobs`` processes or a Dask cluster), whose
    results come back to this process. The same wraps either way (the
    unified models travel as binary PLY, bit for bit).

    Parameters
    ----------
    template_spec : str
        The template argument (the batch's workers read it themselves).
    template : core.meshfile.Polygons
        The template, read in the frame ``axes`` gives.
    F : (m, 3) int array
    wraps : list of (str, str)
        ``(mesh_spec, pairs_path)`` of each model to wrap.
    axes : core.axes.FileAxes, optional
    runner : services.batch.LocalRunner or DaskRunner, optional
        None: in this process.
    log : callable, optional

    Returns
    -------
    list of (V, report)
        :func:`wrap_model`'s, in the order of ``wraps``.

    Raises
    ------
    InputError
        The first model (in order) whose wrap failed, naming it.
    """
    for mesh_spec, pairs_path in wraps:
        if not os.path.isfile(pairs_path):
            raise InputError(f"{pairs_path}: no such marker-pair file (for model {mesh_spec})")
    if runner is None:
        return [wrap_model(template, F, mesh_spec, pairs_path, log, axes)
                for mesh_spec, pairs_path in wraps]
    if log:
        log(f"wrapping the template onto {len(wraps)} model(s) on {runner.scheduler}…")
    with tempfile.TemporaryDirectory(prefix="dmorph-analyze-") as folder:
        targets = [batch.Target(mesh_spec, os.path.join(folder, f"{k}.ply"), pairs_path)
                   for k, (mesh_spec, pairs_path) in enumerate(wraps)]
        spec = batch.WrapSpec(template_spec, correspond.CorrespondOptions(), axes, gather=True)
        results = batch.run_batch(spec, targets, runner)
        wrapped = []
        for (mesh_spec, _), result in zip(wraps, results):
            if result.status != batch.DONE:
                error = result.error.removeprefix("error: ")
                raise InputError(error if mesh_spec in error else f"{mesh_spec}: {error}")
            V = meshfiles.load_mesh(result.out, axes).V
            similarity = result.fit["similarity"]
            R, t = np.array(similarity["rotation"]), np.array(similarity["translation"])
            report = {k: v for k, v in result.fit.items() if k != "out"}  # a temporary file
            wrapped.append(((V - t) @ R, report))
    return wrapped


def model_name(mesh_spec):
    """The name a model goes by in tables: its file stem, or the Blender object's name."""
    path, object_name = meshfiles.split_blend_spec(mesh_spec)
    if object_name is not None:
        return object_name
    return os.path.splitext(os.path.basename(path))[0] or path


def wrap_model(template, F, mesh_spec, pairs_path, log=None, axes=None):
    """The template wrapped onto ``mesh_spec`` through the marker pairs (the
    default :class:`services.correspond.CorrespondOptions`); a mesh file is
    read in the frame ``axes`` (:class:`core.axes.FileAxes`) gives.

    Returns
    -------
    V : (n, 3) float64 array
        The unified model at the target's size, placed like the template:
        the rotation and translation of the markers' similarity are undone
        (so where the target stands does not enter the matrix descriptor),
        its scale is kept (so ``--scale none`` compares real sizes).
    report : dict
    """
    if not os.path.isfile(pairs_path):
        raise InputError(f"{pairs_path}: no such marker-pair file (for model {mesh_spec})")
    target, F_target = meshfiles.load_triangles(mesh_spec, axes)
    job = correspond.prepare(correspond.Side("template", "template", template.V, F),
                             correspond.Side(mesh_spec, mesh_spec, target.V, F_target),
                             core_correspond.read_markers(pairs_path),
                             correspond.CorrespondOptions(), markers_label=pairs_path)
    if log:
        log(f"wrapping the template onto {mesh_spec} with {len(job.markers)} marker pairs…")
    result = correspond.run(job)
    _, R, t = result.similarity
    return (result.vertices - t) @ R, dict(result.report)
