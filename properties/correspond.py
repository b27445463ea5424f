# SPDX-License-Identifier: GPL-3.0-or-later
"""The correspondence settings of a template object: ``Object.dmorph_correspond``
(the target, the weight schedule, the cut-offs, where the result goes) and
the last status line."""

import bpy
from bpy.props import (BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty,
                       StringProperty)
from bpy.types import PropertyGroup


def _schedule_changed(settings, context):
    # The paper as written (and the CLI's "--schedule paper --max-angle 90
    # --reverse 0"): switching the schedule brings its cut-offs along.
    if settings.schedule == 'PAPER':
        settings.max_angle, settings.reverse = 90.0, 0.0
    else:
        settings.max_angle, settings.reverse = 60.0, 1.0


def _tag_for_live(settings, context):
    # Setting a property does not update the depsgraph; the live wrap's
    # handler (services.live_wrap) runs on the update this asks for.
    settings.id_data.update_tag()


def _is_mesh(settings, ob):
    return ob.type == 'MESH'


def min_matched_property(description):
    """The *Min Matched* setting of a workflow whose wrap is refused when it
    matched too little (the wrap here, Transfer Shape Keys): a share in
    [0, 1], 0.85 as the services' options have it."""
    return FloatProperty(name="Min Matched", default=0.85, min=0.0, max=1.0, precision=2,
                         subtype='FACTOR', description=description)


class DMORPH_PG_correspond(PropertyGroup):
    """Correspondence settings of a template object, and its last status."""

    target: PointerProperty(
        name="Target", type=bpy.types.Object, poll=_is_mesh,
        description="Mesh to wrap the template onto (empty: the other selected mesh)",
        update=_tag_for_live)
    schedule: EnumProperty(
        name="Schedule",
        items=[('DEFAULT', "Measured", "Markers first, then w_C 0.1 to 10 in three levels, "
                                       "markers held at w_M = 100, 60° cut-off, reverse pull: "
                                       "the weights measured best on the shared data"),
               ('PAPER', "Paper", "The paper's weights (editable below): w_S = 1, w_M = 10 "
                                  "first, then w_C 1 to 50 in four steps with w_M = 1; "
                                  "90° cut-off, no reverse pull")],
        default='DEFAULT', update=_schedule_changed,
        description="Weights of the wrap: the measured defaults or the paper's, editable")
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
    flip_target: BoolProperty(
        name="Flip Target", default=False,
        description="Wind the target's faces the other way round for the wrap, which refuses "
                    "a target whose normals face otherwise than the template's (the target's "
                    "mesh is not changed)")
    min_matched: min_matched_property(
        "Refuse a result in which less than this share of the template's vertices matched "
        "the target (every real wrap measured matched 0.97 or more, failed ones 0.75 or "
        "less); lower it for a target that covers only part of the template")
    frame: EnumProperty(
        name="Place",
        items=[('TEMPLATE', "At Template", "Map the result back by the inverse of the markers' "
                                           "similarity: the key sits where the template is"),
               ('TARGET', "At Target", "Keep the result where the target is in the scene")],
        default='TEMPLATE',
        description="Where the wrapped shape key is placed: at the template or at the target")
    live: BoolProperty(
        name="Live", default=False, update=_tag_for_live,
        description="Wrap again, from the last result, whenever the marker pairs change (a "
                    "marker added, moved or removed; Edit Mode left), and update the key: the "
                    "fit follows the markers while you place them. Needs the Target set")
    status: StringProperty(name="Status",
                           description="Outcome of the last Wrap onto Target")
