# SPDX-License-Identifier: GPL-3.0-or-later
"""Analyze the template's unified models: the scene's side of
:mod:`services.analysis`.

The models are the template's shape keys (all but the Basis and the rig's
``dmorph:*`` keys) or other mesh objects with the template's vertex count
(their mesh data, local coordinates), plus the template itself if asked.
:func:`run_analysis` computes the β, the distance table and the grouping,
stores them on the template (``Object.dmorph_analysis``), builds the 3D
scatter in the collection "DM Analysis" (:mod:`bridge.analysis_scene`) and
writes the CSV tables and PNG charts to a folder.
"""

import os
import tempfile

import bpy
import numpy as np

from ..bridge import analysis_scene
from ..bridge import mesh as mesh_io
from ..bridge import shape_keys
from ..core import analysis as core_analysis
from ..core.errors import InputError
from ..properties.analysis import BETA, DISTANCES, apply_reference
from . import analysis as files
from .analysis import AnalysisOptions, unique_names
from .progress import reporter
from .template import is_rig_key

__all__ = ["AnalysisInputError", "options_from_settings", "gather_models", "run_analysis",
           "stored_analysis", "write_files", "output_directory", "export", "clear"]


class AnalysisInputError(InputError):
    """Models the analysis cannot use; the message names the object or key."""


def gather_models(ob, settings, selected=()):
    """The models to compare, read from the template and the chosen sources.

    Parameters
    ----------
    ob : bpy.types.Object
        The template (mesh).
    settings : DMORPH_PG_analysis
    selected : sequence of bpy.types.Object
        Candidate objects for the OBJECTS source (the template itself is skipped).

    Returns
    -------
    V : (n, 3) float64 array
        The template: its Basis key, or its mesh without keys.
    F : (m, 3) int64 array
    names : list of str
    sources : list of str
    models : (s, n, 3) float64 array
    """
    if ob is None or ob.type != 'MESH':
        raise AnalysisInputError("select the template mesh object first")
    arrays = mesh_io.read_mesh(ob)
    V, F = arrays.V, arrays.F
    basis = shape_keys.reference_key(ob)
    if basis is not None:
        V = shape_keys.read_key(ob, basis.name)
    if len(F) == 0:
        raise AnalysisInputError(f"'{ob.name}' has no faces")
    names, sources, models = [], [], []
    if settings.include_template:
        names.append(ob.name)
        sources.append(f"{ob.name} (template)")
        models.append(V)
    if settings.source in ('SHAPE_KEYS', 'BOTH'):
        for block in shape_keys.key_blocks(ob):
            if block == basis or is_rig_key(block.name):
                continue
            names.append(block.name)
            sources.append(f"shape key '{block.name}'")
            models.append(shape_keys.read_key(ob, block.name))
    if settings.source in ('OBJECTS', 'BOTH'):
        for other in selected:
            if other == ob or other.type != 'MESH':
                continue
            if len(other.data.vertices) != len(V):
                raise AnalysisInputError(
                    f"'{other.name}' has {len(other.data.vertices)} vertices, the template "
                    f"'{ob.name}' has {len(V)}: models must be unified models of the template "
                    "(same vertex count and order)")
            names.append(other.name)
            sources.append(f"object '{other.name}'")
            models.append(mesh_io.read_vertices(other))
    names = unique_names(names)
    if len(models) < 2:
        raise AnalysisInputError(
            f"the analysis compares models and found {len(models)}: add shape keys to "
            f"'{ob.name}' or select objects of its topology")
    return V, F, names, sources, np.stack(models)


def output_directory(settings):
    path = settings.directory or "//dm_analysis"
    if path.startswith("//") and not bpy.data.filepath:
        return os.path.join(tempfile.gettempdir(), "dm_analysis")
    return bpy.path.abspath(path)


def _store(settings, analysis, sources):
    settings.rows.clear()
    for i, name in enumerate(analysis.names):
        row = settings.rows.add()
        row.name = name
        row.source = sources[i]
        row.group = int(analysis.groups[i])
        j = int(analysis.neighbours[i])
        row.nearest = analysis.names[j]
        row.nearest_distance = float(analysis.distances[i, j])
        row[DISTANCES] = [float(v) for v in analysis.distances[i]]
        row[BETA] = [float(v) for v in analysis.beta[i]]
    settings.used_components = analysis.pca.n_components
    settings.used_descriptor = analysis.descriptor
    settings.explained = float(np.sum(analysis.pca.explained_ratio))
    if settings.reference >= len(settings.rows):
        settings.reference = 0
    apply_reference(settings)


def stored_analysis(settings):
    """The last result as plain arrays, for export: an object with ``names``,
    ``beta``, ``distances``, ``groups``, ``neighbours``, ``descriptor``,
    ``pca.explained_ratio`` and ``index()``, like :class:`core.analysis.Analysis`."""
    rows = list(settings.rows)
    if len(rows) < 2:
        raise AnalysisInputError("no analysis result stored yet: run Analyze first")
    names = [r.name for r in rows]
    D = np.array([list(r[DISTANCES]) for r in rows], dtype=np.float64)
    beta = np.array([list(r[BETA]) for r in rows], dtype=np.float64)
    groups = np.array([r.group for r in rows], dtype=np.int64)
    neighbours = np.array([names.index(r.nearest) for r in rows], dtype=np.int64)
    # The explained ratios are not stored per component; only their sum is.
    pca = core_analysis.PCAResult(
        mean=np.zeros(0), components=np.zeros((beta.shape[1], 0)), beta=beta,
        singular_values=np.zeros(beta.shape[1]), explained_variance=np.zeros(beta.shape[1]),
        explained_ratio=np.array(settings.get("explained_ratio", [])), total_variance=0.0,
        requested=beta.shape[1])
    return core_analysis.Analysis(names=names, descriptor=settings.used_descriptor.lower(),
                                  pca=pca, distances=D, neighbours=neighbours, groups=groups,
                                  linkage=np.zeros((0, 4)))


def write_files(analysis, directory, reference=0):
    """:func:`services.analysis.write_files`, and the charts loaded into
    Blender, to be seen in the Image Editor at once (reloaded when a rerun
    rewrites them).

    Returns
    -------
    dict
        File name to path.
    """
    paths = files.write_files(analysis, directory, reference)
    for name in ("distance_bars.png", "beta_scatter.png"):
        image = bpy.data.images.load(paths[name], check_existing=True)
        image.reload()
    return paths


def options_from_settings(settings):
    """The :class:`services.analysis.AnalysisOptions` of a template's analysis settings."""
    return AnalysisOptions(components=settings.components, descriptor=settings.descriptor.lower(),
                           scale=settings.scale.lower(), groups=settings.groups or None)


def run_analysis(ob, scene, selected=(), progress=None):
    """Analyze the template's models with its settings; store, draw and write.

    ``progress(fraction, message)``, when given, is called after each stage:
    the models read, the analysis (descriptors, PCA, groups), the scatter,
    the files.

    Returns
    -------
    analysis : core.analysis.Analysis
    paths : dict
        Files written (empty when ``write_files`` is off).
    """
    if ob is not None and ob.mode == 'EDIT':
        raise AnalysisInputError(f"'{ob.name}' is in Edit Mode: leave it to analyze")
    progress = reporter(progress)
    settings = ob.dmorph_analysis
    progress(0.0, "reading the models")
    V, F, names, sources, models = gather_models(ob, settings, selected)
    progress(0.1, f"analysing {len(names)} models")
    try:
        analysis = files.analyze(V, F, models, names, options_from_settings(settings))
    except core_analysis.AnalysisError as exc:
        raise AnalysisInputError(f"'{ob.name}': {exc}") from None
    _store(settings, analysis, sources)
    settings["explained_ratio"] = [float(r) for r in analysis.pca.explained_ratio]
    progress(0.7, f"{analysis.pca.n_components} components, "
                  f"{len(analysis.group_lists())} group(s)")
    if settings.make_scatter:
        analysis_scene.build_scatter(scene, analysis.names, analysis.beta, analysis.groups,
                                     analysis.pca.explained_ratio)
        progress(0.8, "3D scatter made")
    paths = {}
    if settings.write_files:
        directory = output_directory(settings)
        paths = write_files(analysis, directory, settings.reference)
        settings.last_directory = directory
        progress(1.0, f"{len(paths)} files written")
    notes = "; ".join(analysis.pca.notes)
    groups = " | ".join(", ".join(g) for g in analysis.group_lists())
    settings.status = (f"{len(names)} models, {analysis.pca.n_components} components "
                       f"({100 * settings.explained:.1f}% of the variance); groups: {groups}"
                       + (f" ({notes})" if notes else ""))
    return analysis, paths


def export(settings, directory=""):
    """Write the stored analysis of ``settings`` to ``directory`` (default its
    output folder); returns the files written."""
    directory = bpy.path.abspath(directory) if directory else output_directory(settings)
    paths = write_files(stored_analysis(settings), directory, settings.reference)
    settings.last_directory = directory
    return paths


def clear(settings):
    """Forget the stored result and remove the scatter (collection 'DM Analysis')."""
    settings.rows.clear()
    settings.status = ""
    analysis_scene.clear_scatter()
