# SPDX-License-Identifier: GPL-3.0-or-later
"""The analysis settings and last result of a template object:
``Object.dmorph_analysis``.

The full distance matrix is kept as an ID-property array on each result
row, so choosing another reference model in the panel needs no recompute.
"""

from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    StringProperty,
)
from bpy.types import PropertyGroup

from ..bridge import compat

DISTANCES = "distances"   # ID-property array on each row: its row of the distance table
BETA = "beta"             # ID-property array on each row: its β


def _reference_changed(settings, context):
    apply_reference(settings)


def apply_reference(settings):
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

    name: StringProperty(name="Model",
                         description="Name of the model (shape key or object)")
    source: StringProperty(name="Source", description="Shape key or object the model came from")
    group: IntProperty(name="Group", min=0,
                       description="Group the hierarchical clustering put the model in")
    nearest: StringProperty(name="Nearest", description="The most similar other model")
    nearest_distance: FloatProperty(name="Nearest Distance", precision=4,
                                    description="Distance in β space to the most similar other "
                                                "model")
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
        default='SHAPE_KEYS',
        description="Which models are compared")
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
        default='STRETCH',
        description="What is compared of each triangle's deformation matrix")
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
        default='AREA',
        description="Whether the models' sizes count as a difference")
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

    rows: CollectionProperty(type=DMORPH_PG_analysis_row,
                             description="The analysed models, one row each")
    active_row: IntProperty(name="Active Model", default=0, min=0, update=_active_row_changed,
                            description="Model selected in the analysis table")
    reference: IntProperty(name="Reference", default=0, min=0, update=_reference_changed,
                           description="Model the distance column measures from")
    follow_active: BoolProperty(
        name="Reference Follows Selection", default=True,
        description="Clicking a model in the table makes it the reference")
    used_components: IntProperty(name="Components Used", default=0,
                                 description="β dimensions the last analysis used")
    used_descriptor: StringProperty(name="Descriptor Used",
                                    description="Descriptor the last analysis used")
    explained: FloatProperty(name="Explained Variance", subtype='FACTOR', min=0.0, max=1.0,
                             description="Share of the models' variance the used components "
                                         "explain")
    last_directory: StringProperty(name="Last Output", subtype='DIR_PATH',
                                   description="Folder the last analysis files were written to")
    status: StringProperty(name="Status",
                           description="Outcome of the last analysis")
