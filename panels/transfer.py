# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Transfer Shape Keys" sub-panel of the Morph tab, on the target (the
active mesh): the source, which keys, the marker pairs (shared ``marker.*``
groups or a pair file), the wrap, the mirror split, the button, the
animation's point cache and its button, the keys a transfer made and the
status line. It only draws."""

import bpy

from ..bridge.context import active_template as _target
from ..bridge.markers import MARKER_PREFIX
from .common import TemplateSubPanel, draw_status, prop_column


class VIEW3D_PT_dmorph_transfer(TemplateSubPanel, bpy.types.Panel):
    """Carry another mesh's shape keys onto the active one (deformation transfer)"""

    bl_idname = "VIEW3D_PT_dmorph_transfer"
    bl_label = "Transfer Shape Keys"

    def draw(self, context):
        from ..services.transfer_scene import made_keys

        layout = self.layout
        ob = _target(context)
        settings = ob.dmorph_transfer
        layout.prop(settings, "source")
        source = settings.source
        if source is None:
            others = [o for o in context.selected_objects if o != ob and o.type == 'MESH']
            source = others[0] if len(others) == 1 else None
            layout.label(text=f"Source: {source.name} (selected)" if source is not None
                         else "Source: select one other mesh, or set it", icon='INFO')
        if source is not None:
            keys = source.data.shape_keys
            count = len(keys.key_blocks) - 1 if keys is not None else 0
            shared = [g.name for g in source.vertex_groups if g.name.startswith(MARKER_PREFIX)
                      and ob.vertex_groups.get(g.name) is not None]
            layout.label(text=f"{count} keys on '{source.name}', {len(shared)} shared markers",
                         icon='SHAPEKEY_DATA')
        layout.prop(settings, "keys")
        layout.prop(settings, "markers_file")
        prop_column(layout, settings, "quality", "frame", "min_matched")
        col = layout.column(align=True)
        col.prop(settings, "mirror")
        if settings.mirror == 'PLANE':
            row = col.row(align=True)
            row.prop(settings, "mirror_axis", expand=True)
            col.prop(settings, "seam")
        elif settings.mirror == 'GROUP':
            col.prop_search(settings, "mirror_group", ob, "vertex_groups")
        layout.operator("dmorph.transfer_shape_keys", icon='SHAPEKEY_DATA')
        box = layout.box()
        box.label(text=f"Animation, frames {context.scene.frame_start}-"
                       f"{context.scene.frame_end}", icon='RENDER_ANIMATION')
        box.prop(settings, "cache_path")
        box.operator("dmorph.transfer_animation", icon='MOD_MESHDEFORM')
        made = made_keys(ob)
        if made:
            sources = sorted({v["source"] for v in made.values()})
            layout.label(text=f"{len(made)} keys made from {', '.join(sources)} "
                         "(a re-run updates them)", icon='CHECKMARK')
        draw_status(layout, settings.status)


classes = (VIEW3D_PT_dmorph_transfer,)
