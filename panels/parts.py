# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Parts" sub-panel of the Morph tab: parts and conjunctions from the
selection, their ramps, and the geodesics the ramps use."""

import bpy

from ..bridge.context import active_template as _template
from ..properties.template import BLEND_PREFIX, PART_PREFIX, RAMP_PREFIX
from .common import TemplateSubPanel


class VIEW3D_PT_dmorph_parts(TemplateSubPanel, bpy.types.Panel):
    """Rigid parts (part.*), conjunctions (blend.*) and their ramps (ramp.*)"""

    bl_idname = "VIEW3D_PT_dmorph_parts"
    bl_label = "Parts"

    def draw(self, context):
        layout = self.layout
        ob = _template(context)
        settings = ob.dmorph
        layout.prop(settings, "group_name")
        row = layout.row(align=True)
        op = row.operator("dmorph.group_from_selection", text="Part", icon='ADD')
        op.kind, op.action = 'PART', 'ASSIGN'
        op = row.operator("dmorph.group_from_selection", text="Conjunction", icon='ADD')
        op.kind, op.action = 'BLEND', 'ASSIGN'
        row = layout.row(align=True)
        op = row.operator("dmorph.group_from_selection", text="Part", icon='REMOVE')
        op.kind, op.action = 'PART', 'REMOVE'
        op = row.operator("dmorph.group_from_selection", text="Conjunction", icon='REMOVE')
        op.kind, op.action = 'BLEND', 'REMOVE'
        col = layout.column(align=True)
        for group in ob.vertex_groups:
            for prefix, icon in ((PART_PREFIX, 'MESH_CUBE'), (BLEND_PREFIX, 'MOD_SMOOTH'),
                                 (RAMP_PREFIX, 'MOD_VERTEX_WEIGHT')):
                if group.name.startswith(prefix):
                    col.label(text=group.name, icon=icon)
        layout.prop(settings, "geodesic")
        layout.operator("dmorph.ramps_compute", icon='MOD_VERTEX_WEIGHT')


classes = (VIEW3D_PT_dmorph_parts,)
