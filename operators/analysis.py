# SPDX-License-Identifier: GPL-3.0-or-later
"""Analyze: how different are the template's unified models (eq. 10-11, Fig. 3)?

The models are the template's shape keys (all but the Basis and the rig's
``dmorph:*`` keys) or other mesh objects with the template's vertex count
(their mesh data, local coordinates), plus the template itself if asked.
:func:`run_analysis` computes the β, the distance table and the grouping
(:mod:`core.analysis`), stores them on the template
(``Object.dmorph_analysis``), builds the 3D scatter in the collection
"DM Analysis" (:mod:`bridge.analysis_scene`) and writes the CSV tables and
PNG charts to a folder. The operators only call it, so everything runs
headless from ``execute()``.

The full distance matrix is kept as an ID-property array on each result
row, so choosing another reference model in the panel needs no recompute.
"""

import os
import tempfile

import bpy
import numpy as np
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

from ..core.errors import InputError
from ..bridge import compat
from ..bridge import mesh as mesh_io
from ..bridge.context import active_template as _template
from .template_operator import TemplateOperator
from ..bridge import shape_keys
from ..core import analysis as core_analysis

__all__ = ["AnalysisInputError", "gather_models", "run_analysis", "stored_analysis",
           "write_files", "DMORPH_PG_analysis_row", "DMORPH_PG_analysis",
           "DMORPH_OT_analysis_run", "DMORPH_OT_analysis_export", "DMORPH_OT_analysis_clear"]

RIG_PREFIX = "dmorph:"
DISTANCES = "distances"   # ID-property array on each row: its row of the distance table
BETA = "beta"             # ID-property array on each row: its β


class AnalysisInputError(InputError):
    """Models the analysis cannot use; the message names the object or key."""


def _reference_changed(settings, context):
    _apply_reference(settings)


def _apply_reference(settings):
    ref = settings.reference
    for row in settings.rows:
        d = row.get(DISTANCES)
        row.distance = float(d[ref]) if d is not None and 0 <= ref < len(d) else 0.0


def _active_row_changed(settings, context):
    # Clicking a model in the table makes it the reference (Fig. 3a is "distance to it").
    if settings.follow_active and settings.active_row != settings.reference:
        settings.reference = settings.active_row


class DMORPH_PG_analysis_row(PropertyGroup):
    """One model in the analysis table."""

    name: StringProperty(name="Model")
    source: StringProperty(name="Source", description="Shape key or object the model came from")
    group: IntProperty(name="Group", min=0)
    nearest: StringProperty(name="Nearest", description="The most similar other model")
    nearest_distance: FloatProperty(name="Nearest Distance", precision=4)
    distance: FloatProperty(name="Distance", precision=4,
                            description="Distance ||β_i - β_ref|| to the reference model")


class DMORPH_PG_analysis(PropertyGroup):
    """Settings and the last result of the analysis of a template's models."""

    source: EnumProperty(
        name="Models",
        items=[('SHAPE_KEYS', "Shape Keys", "The template's shape keys (not the Basis, not "
                                            "the rig's dmorph:* keys)"),
               ('OBJECTS', "Selected Objects", "Selected mesh objects with the template's "
                                               "vertex count and order"),
               ('BOTH', "Both", "Shape keys and selected objects")],
        default='SHAPE_KEYS')
    include_template: BoolProperty(
        name="Include Template", default=True,
        description="Count the template (its Basis) as one of the models")
    descriptor: EnumProperty(
        name="Descriptor",
        items=[('STRETCH', "Stretch", "S of Q = R S: rotation-free, a pose does not pass "
                                      "for a shape"),
               ('LOGSTRETCH', "Log Stretch", "log S: rotation-free, and robust to the few "
                                             "badly wrapped triangles of a correspondence"),
               ('MATRIX', "Matrix", "The deformation matrices Q themselves, as in the paper")],
        default='STRETCH')
    components: IntProperty(
        name="Components", default=5, min=1, soft_max=10,
        description="β dimension (the paper's 5); at most models - 1 are used")
    groups: IntProperty(
        name="Groups", default=0, min=0, soft_max=10,
        description="Number of groups to cut the hierarchy into; 0 cuts at its widest gap")
    scale: EnumProperty(
        name="Size",
        items=[('AREA', "Equal Area", "Scale each model to the template's surface area first"),
               ('NONE', "As Is", "Keep each model's size, so size counts as difference")],
        default='AREA')
    make_scatter: BoolProperty(
        name="3D Scatter", default=True,
        description="Show the first three β as labelled spheres in the collection 'DM Analysis'")
    write_files: BoolProperty(
        name="Write Files", default=True,
        description="Write the CSV tables and PNG charts to the output folder")
    directory: StringProperty(
        name="Folder", subtype='DIR_PATH', default="//dm_analysis",
        options=set(compat.BLEND_RELATIVE_PATH),
        description="Where the CSV tables and PNG charts go ('//' is the .blend's folder; "
                    "a temporary folder for an unsaved file)")

    rows: CollectionProperty(type=DMORPH_PG_analysis_row)
    active_row: IntProperty(name="Active Model", default=0, min=0, update=_active_row_changed)
    reference: IntProperty(name="Reference", default=0, min=0, update=_reference_changed,
                           description="Model the distance column measures from")
    follow_active: BoolProperty(
        name="Reference Follows Selection", default=True,
        description="Clicking a model in the table makes it the reference")
    used_components: IntProperty(name="Components Used", default=0)
    used_descriptor: StringProperty(name="Descriptor Used")
    explained: FloatProperty(name="Explained Variance", subtype='FACTOR', min=0.0, max=1.0)
    last_directory: StringProperty(name="Last Output", subtype='DIR_PATH')
    status: StringProperty(name="Status")

    @classmethod
    def register(cls):
        # Blender calls this when the class is registered: the settings live on
        # the template object, like its rig settings.
        bpy.types.Object.dmorph_analysis = PointerProperty(type=cls)

    @classmethod
    def unregister(cls):
        del bpy.types.Object.dmorph_analysis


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
            if block == basis or block.name.startswith(RIG_PREFIX):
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
    names = _unique(names)
    if len(models) < 2:
        raise AnalysisInputError(
            f"the analysis compares models and found {len(models)}: add shape keys to "
            f"'{ob.name}' or select objects of its topology")
    return V, F, names, sources, np.stack(models)


def _unique(names):
    seen, out = set(), []
    for name in names:
        candidate, k = name, 2
        while candidate in seen:
            candidate, k = f"{name}-{k}", k + 1
        seen.add(candidate)
        out.append(candidate)
    return out


def _output_directory(settings):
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
    _apply_reference(settings)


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


def write_files(analysis, directory, reference=0, load_images=True):
    """CSV tables and PNG charts of an analysis; returns {file name: path}."""
    from ..core import chart

    os.makedirs(directory, exist_ok=True)
    paths = core_analysis.write_tables(directory, analysis, reference)
    paths.update(chart.analysis_charts(directory, analysis, reference))
    if load_images:
        # Visible in the Image Editor at once; reloaded when a rerun rewrites them.
        for name in ("distance_bars.png", "beta_scatter.png"):
            image = bpy.data.images.load(paths[name], check_existing=True)
            image.reload()
    return paths


def run_analysis(ob, scene, selected=()):
    """Analyze the template's models with its settings; store, draw and write.

    Returns
    -------
    analysis : core.analysis.Analysis
    paths : dict
        Files written (empty when ``write_files`` is off).
    """
    from ..bridge import analysis_scene

    settings = ob.dmorph_analysis
    V, F, names, sources, models = gather_models(ob, settings, selected)
    try:
        analysis = core_analysis.analyze(
            V, F, models, names, n_components=settings.components,
            descriptor=settings.descriptor.lower(), scale=settings.scale.lower(),
            groups=settings.groups or None)
    except core_analysis.AnalysisError as exc:
        raise AnalysisInputError(f"'{ob.name}': {exc}") from None
    _store(settings, analysis, sources)
    settings["explained_ratio"] = [float(r) for r in analysis.pca.explained_ratio]
    if settings.make_scatter:
        analysis_scene.build_scatter(scene, analysis.names, analysis.beta, analysis.groups,
                                     analysis.pca.explained_ratio)
    paths = {}
    if settings.write_files:
        directory = _output_directory(settings)
        paths = write_files(analysis, directory, settings.reference)
        settings.last_directory = directory
    notes = "; ".join(analysis.pca.notes)
    groups = " | ".join(", ".join(g) for g in analysis.group_lists())
    settings.status = (f"{len(names)} models, {analysis.pca.n_components} components "
                       f"({100 * settings.explained:.1f}% of the variance); groups: {groups}"
                       + (f" ({notes})" if notes else ""))
    return analysis, paths


class DMORPH_OT_analysis_run(TemplateOperator, bpy.types.Operator):
    """Compare the template's unified models by PCA over their deformation matrices"""

    bl_idname = "dmorph.analysis_run"
    bl_label = "Analyze Models"
    status_owner = "dmorph_analysis"

    def execute(self, context):
        ob = _template(context)
        refused = self._refuse_in_edit_mode(ob, "analyze")
        if refused:
            return refused
        selected = list(getattr(context, "selected_objects", None) or [])
        try:
            analysis, paths = run_analysis(ob, context.scene, selected)
        except AnalysisInputError as exc:
            return self._refused(ob, exc)
        for note in analysis.pca.notes:
            self.report({'WARNING'}, note)
        message = ob.dmorph_analysis.status
        if paths:
            message += f"; files in {os.path.dirname(paths['distances.csv'])}"
        self.report({'INFO'}, message)
        return {'FINISHED'}


class DMORPH_OT_analysis_export(bpy.types.Operator):
    """Write the last analysis as CSV tables and PNG charts into a folder"""

    bl_idname = "dmorph.analysis_export"
    bl_label = "Export Analysis"

    directory: StringProperty(name="Folder", subtype='DIR_PATH')

    @classmethod
    def poll(cls, context):
        ob = _template(context)
        return ob is not None and len(ob.dmorph_analysis.rows) >= 2

    def invoke(self, context, event):
        if not self.directory:
            self.directory = _output_directory(context.object.dmorph_analysis)
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def execute(self, context):
        settings = _template(context).dmorph_analysis
        directory = bpy.path.abspath(self.directory) if self.directory \
            else _output_directory(settings)
        try:
            paths = write_files(stored_analysis(settings), directory, settings.reference)
        except (AnalysisInputError, OSError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        settings.last_directory = directory
        self.report({'INFO'}, f"wrote {len(paths)} files to {directory}")
        return {'FINISHED'}


class DMORPH_OT_analysis_clear(TemplateOperator, bpy.types.Operator):
    """Remove the analysis result and its scatter objects (collection 'DM Analysis')"""

    bl_idname = "dmorph.analysis_clear"
    bl_label = "Clear Analysis"

    def execute(self, context):
        from ..bridge import analysis_scene

        settings = _template(context).dmorph_analysis
        settings.rows.clear()
        settings.status = ""
        analysis_scene.clear_scatter()
        return {'FINISHED'}


classes = (DMORPH_PG_analysis_row, DMORPH_PG_analysis, DMORPH_OT_analysis_run,
           DMORPH_OT_analysis_export, DMORPH_OT_analysis_clear)
