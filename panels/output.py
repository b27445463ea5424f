# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Output" sub-panel of the Morph tab: render the animation, bake the rig
to a point cache for animations shape keys cannot hold exactly."""

import bpy

from ..bridge.context import active_template as _template
from .common import MorphTabPanel


class VIEW3D_PT_dmorph_output(MorphTabPanel, bpy.types.Panel):
    """Render frames and video; bake several non-linear sliders to a PC2 cache"""

    bl_idname = "VIEW3D_PT_dmorph_output"
    bl_label = "Output"
    bl_parent_id = "VIEW3D_PT_dmorph"
    bl_options = {'DEFAULT_CLOSED'}

    @classmethod
    def poll(cls, context):
        return _template(context) is not None

    def draw(self, context):
        layout = self.layout
        col = layout.column(align=True)
        op = col.operator("dmorph.render_animation", icon='RENDER_ANIMATION')
        op.engine = 'WORKBENCH'
        op = col.operator("dmorph.render_animation", text="Render Animation (Cycles CPU)",
                          icon='RENDER_ANIMATION')
        op.engine = 'CYCLES'
        layout.label(text="Several non-linear sliders at once:")
        row = layout.row(align=True)
        row.operator("dmorph.bake_point_cache", icon='FILE_CACHE')
        row.operator("dmorph.bake_clear", text="", icon='X')


classes = (VIEW3D_PT_dmorph_output,)
