# SPDX-License-Identifier: GPL-3.0-or-later
"""Parts and conjunctions from the Edit-Mode selection, and their ramps
(:mod:`services.parts`)."""

import bpy
from bpy.props import EnumProperty, StringProperty

from ..bridge.context import active_template
from .base import TemplateOperator

__all__ = ["DMORPH_OT_group_from_selection", "DMORPH_OT_ramps_compute"]


class DMORPH_OT_group_from_selection(TemplateOperator, bpy.types.Operator):
    """Give the selected vertices weight 1 in a part (part.<name>) or conjunction (blend.<name>)"""

    bl_idname = "dmorph.group_from_selection"
    bl_label = "From Selection"

    kind: EnumProperty(
        name="Kind",
        items=[('PART', "Part", "A rigid part: part.<name>"),
               ('BLEND', "Conjunction", "Where two parts fade into each other: blend.<name>")],
        default='PART',
        description="Make a rigid part (part.<name>) or a conjunction (blend.<name>)")
    name: StringProperty(name="Name", default="",
                         description="Part or conjunction name (the panel's Name when empty)")
    action: EnumProperty(
        name="Action",
        items=[('ASSIGN', "Assign", "Selected vertices get weight 1"),
               ('REMOVE', "Remove", "Selected vertices leave the group")],
        default='ASSIGN',
        description="Add the selected vertices to the group or take them out")

    def run(self, context):
        from ..services import parts

        ob = active_template(context)
        group, count = parts.group_from_selection(ob, self.kind, self.name or ob.dmorph.group_name,
                                                  remove=self.action == 'REMOVE')
        verb = "removed from" if self.action == 'REMOVE' else "in"
        return self.done(context, f"{count} selected vertices {verb} '{group}'")


class DMORPH_OT_ramps_compute(TemplateOperator, bpy.types.Operator):
    """Write each part's ramp across the conjunctions to ramp.<part>, to see in Weight Paint"""

    bl_idname = "dmorph.ramps_compute"
    bl_label = "Compute Ramps"

    def run(self, context):
        from ..services import parts

        ob = active_template(context)
        with self.reporting(context, f"Computing the ramps of '{ob.name}'") as progress:
            written = parts.write_ramps(ob, progress=progress)
        ob.vertex_groups.active_index = ob.vertex_groups[written[0]].index
        return self.done(context, f"Ramps: {', '.join(written)}")


classes = (DMORPH_OT_group_from_selection, DMORPH_OT_ramps_compute)
