# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Correspondence" sub-panel of the Morph tab: the target, the marker
pairs (a list of the template's ``marker.*`` groups flagging those with no
partner), the fit settings with the paper's weights, the Wrap button and the
stored fit report. It only draws."""

import textwrap

import bpy

from ..bridge.context import active_template as _template
from ..bridge.markers import MARKER_PREFIX
from .common import TemplateSubPanel, draw_status, list_with_buttons, prop_column, prop_rows


class DMORPH_UL_markers(bpy.types.UIList):
    """The template's marker groups; a marker with no partner on the target is flagged."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname,
                  index=0, flt_flag=0):
        from ..services.markers import target_or_none

        target = target_or_none(context, data)
        paired = target is not None and target.vertex_groups.get(item.name) is not None
        row = layout.row(align=True)
        row.label(text=item.name[len(MARKER_PREFIX):], icon='EMPTY_SINGLE_ARROW')
        if target is None:
            row.label(text="no target", icon='QUESTION')
        elif paired:
            row.label(text="paired", icon='CHECKMARK')
        else:
            row.label(text=f"not on {target.name}", icon='ERROR')

    def filter_items(self, context, data, propname):
        groups = getattr(data, propname)
        flags = [self.bitflag_filter_item if g.name.startswith(MARKER_PREFIX) else 0
                 for g in groups]
        if self.filter_name:
            needle = self.filter_name.lower()
            flags = [f if needle in g.name.lower() else 0 for f, g in zip(flags, groups)]
        return flags, []


class VIEW3D_PT_dmorph_correspond(TemplateSubPanel, bpy.types.Panel):
    """Wrap the template onto a target by marker pairs (a unified model as a shape key)"""

    bl_idname = "VIEW3D_PT_dmorph_correspond"
    bl_label = "Correspondence"

    def draw(self, context):
        from ..services.correspond_scene import stored_report, summary
        from ..services.markers import target_or_none

        layout = self.layout
        ob = _template(context)
        settings = ob.dmorph_correspond
        layout.prop(settings, "target")
        target = target_or_none(context, ob)
        if settings.target is None:
            layout.label(text=f"Target: {target.name} (selected)" if target is not None
                         else "Target: select one other mesh, or set it", icon='INFO')

        layout.label(text="Marker Pairs")
        list_with_buttons(layout, "DMORPH_UL_markers", ob, "vertex_groups", ob.vertex_groups,
                          "active_index", (("dmorph.marker_add", 'ADD'),
                                           ("dmorph.marker_remove", 'REMOVE'), None,
                                           ("dmorph.marker_rename", 'GREASEPENCIL'),
                                           ("dmorph.marker_select", 'RESTRICT_SELECT_OFF')))
        if target is not None:
            only = [g.name for g in target.vertex_groups if g.name.startswith(MARKER_PREFIX)
                    and ob.vertex_groups.get(g.name) is None]
            if only:
                layout.label(text=f"Only on {target.name}: {', '.join(only[:4])}"
                             + (" ..." if len(only) > 4 else ""), icon='ERROR')
        row = layout.row(align=True)
        row.operator("dmorph.markers_import", icon='IMPORT', text="Import")
        row.operator("dmorph.markers_export", icon='EXPORT', text="Export")

        col = layout.column(align=True)
        col.prop(settings, "schedule")
        if settings.schedule == 'PAPER':
            prop_rows(col, settings, ("w_smooth", "w_identity"), ("closest_first", "closest_last"),
                      ("marker_first", "marker_after"), ("steps", "paper_iterations"))
        else:
            col.prop(settings, "iterations")
        prop_column(layout, settings, "max_angle", "max_distance", "reverse", "rigidity", "frame",
                    "flip_target", "min_matched")
        row = layout.row(align=True)
        row.operator("dmorph.correspond", icon='MOD_SHRINKWRAP')
        row.prop(settings, "live", toggle=True, icon='REC')

        keys = ob.data.shape_keys
        shown = []
        if keys is not None and keys.key_blocks:
            active = ob.active_shape_key
            for name in ([active.name] if active is not None else []) + \
                    ([target.name] if target is not None else []):
                if name not in shown and stored_report(ob, name) is not None:
                    shown.append(name)
        for name in shown:
            report = stored_report(ob, name)
            box = layout.box()
            box.label(text=f"Fit '{name}'", icon='SHAPEKEY_DATA')
            for line in textwrap.wrap(summary(report), 48):
                box.label(text=line)
        if not shown or settings.status.startswith("Error"):
            draw_status(layout, settings.status)


classes = (DMORPH_UL_markers, VIEW3D_PT_dmorph_correspond)
