# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Analysis" panel of the Morph tab: settings, the distance table
(sortable by distance, name or group; distances to the reference model,
the paper's Fig. 3a) and the buttons. It only draws."""

import bpy
from bpy.props import EnumProperty

from ..bridge.context import active_template as _template
from .common import MorphTabPanel, draw_status, prop_column, prop_rows, settings_or_hint


class DMORPH_UL_analysis(bpy.types.UIList):
    """Models of the analysis: name, group, distance to the reference."""

    sort_key: EnumProperty(
        name="Sort By",
        items=[('DISTANCE', "Distance", "Nearest to the reference first"),
               ('NAME', "Name", "Alphabetical"),
               ('GROUP', "Group", "By group, then distance"),
               ('ORDER', "Input Order", "As the models were read")],
        default='DISTANCE')

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname,
                  index=0, flt_flag=0):
        is_reference = index == data.reference
        row = layout.row(align=True)
        split = row.split(factor=0.5)
        split.label(text=item.name, icon='PINNED' if is_reference else 'MESH_DATA')
        sub = split.split(factor=0.3)
        sub.label(text=f"G{item.group}")
        sub.label(text="reference" if is_reference else f"{item.distance:.4g}")

    def draw_filter(self, context, layout):
        row = layout.row()
        row.prop(self, "filter_name", text="")
        row.prop(self, "sort_key", text="")
        row.prop(self, "use_filter_sort_reverse", text="", icon='SORT_DESC')

    def filter_items(self, context, data, propname):
        rows = getattr(data, propname)
        helpers = bpy.types.UI_UL_list
        flags = helpers.filter_items_by_name(self.filter_name, self.bitflag_filter_item,
                                             rows, "name") if self.filter_name else []
        if self.sort_key == 'ORDER':
            return flags, []
        if self.sort_key == 'NAME':
            keys = [(r.name.lower(),) for r in rows]
        elif self.sort_key == 'GROUP':
            keys = [(r.group, r.distance) for r in rows]
        else:
            keys = [(r.distance,) for r in rows]
        order = sorted(range(len(rows)), key=lambda i: keys[i])
        # Blender wants, for every item, its position in the drawn list.
        new_order = [0] * len(rows)
        for position, i in enumerate(order):
            new_order[i] = position
        return flags, new_order


class VIEW3D_PT_dmorph_analysis(MorphTabPanel, bpy.types.Panel):
    """PCA over the deformation matrices of the template's unified models"""

    bl_idname = "VIEW3D_PT_dmorph_analysis"
    bl_label = "Analysis"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        settings = settings_or_hint(layout, _template(context), "dmorph_analysis",
                                    "Select the template mesh")
        if settings is None:
            return
        col = prop_column(layout, settings, "source", "include_template", "descriptor", "scale")
        prop_rows(col, settings, ("components", "groups"))
        col = layout.column(align=True)
        prop_rows(col, settings, ("make_scatter", "write_files"))
        if settings.write_files:
            col.prop(settings, "directory", text="")
        row = layout.row(align=True)
        row.operator("dmorph.analysis_run", icon='SORTSIZE')
        row.operator("dmorph.analysis_clear", icon='X', text="")

        if len(settings.rows):
            ref = settings.reference
            name = settings.rows[ref].name if 0 <= ref < len(settings.rows) else "?"
            box = layout.box()
            box.label(text=f"{settings.used_descriptor.title()}: {settings.used_components} "
                           f"components, {100 * settings.explained:.1f}% of the variance")
            box.label(text=f"Distances to: {name}", icon='PINNED')
            box.template_list("DMORPH_UL_analysis", "", settings, "rows", settings,
                              "active_row", rows=6)
            box.prop(settings, "follow_active")
            if not settings.follow_active:
                box.prop(settings, "reference")
            active = settings.active_row
            if 0 <= active < len(settings.rows):
                item = settings.rows[active]
                box.label(text=f"{item.name}: group {item.group}, nearest {item.nearest} "
                               f"({item.nearest_distance:.4g})")
                box.label(text=f"from {item.source}")
            box.operator("dmorph.analysis_export", icon='EXPORT')
        draw_status(layout, settings.status, 60)


classes = (DMORPH_UL_analysis, VIEW3D_PT_dmorph_analysis)
