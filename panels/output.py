# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Output" sub-panel of the Morph tab: render the animation, bake the rig
to a point cache for animations shape keys cannot hold exactly."""

import bpy

from .common import TemplateSubPanel


class VIEW3D_PT_dmorph_output(TemplateSubPanel, bpy.types.Panel):
    """Render frames and video; bake several non-linear sliders to a PC2 cache"""

    bl_idname = "VIEW3D_PT_dmorph_output"
    bl_label = "Output"
    def draw(self, context):
        layout = self.layout
        col = layout.column(align=True)
        op = col.operator("dmorph.render_animation", icon='RENDER_ANIMATION')
        op.engine = 'WORKBENCH'
        op = col.operator("dmorph.render_animation", text="Render Animation (Cycles CPU)",
                          icon='RENDER_ANIMATION')
        op.engine = 'CYCLES'
        # The framed views with their defaults; F9 (Adjust Last Operation) sets
        # fill, focus, ground and transparency.
        row = layout.row(align=True)
        for view, label in (('front', "Front"), ('side', "Side"), ('top', "Top"),
                            ('three-quarter', "3/4")):
            op = row.operator("dmorph.render_animation", text=label)
            op.engine, op.view = 'WORKBENCH', view
        layout.label(text="Several non-linear sliders at once:")
        row = layout.row(align=True)
        row.operator("dmorph.bake_point_cache", icon='FILE_CACHE')
        row.operator("dmorph.bake_clear", text="", icon='X')


classes = (VIEW3D_PT_dmorph_output,)
