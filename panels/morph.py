# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Morph" tab of the 3D view sidebar: template, sliders, build, status.

Slider values are drawn from the template's custom properties
(``["dm_<name>"]``) so what the user drags and keyframes is exactly what the
rig's drivers read.
"""

import bpy

from ..bridge.context import active_template as _template
from ..properties.template import slider_prop_name
from .common import MorphTabPanel, draw_status, list_with_buttons, prop_rows, settings_or_hint


def _draw_value(layout, ob, slider, text=""):
    prop = slider.prop_name or slider_prop_name(slider.name)
    if prop in ob.keys():
        layout.prop(ob, f'["{prop}"]', text=text, slider=True)
    else:
        layout.label(text="(no value: build the rig)", icon='ERROR')


class DMORPH_UL_sliders(bpy.types.UIList):
    """Sliders of the template: name and value."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname,
                  index=0, flt_flag=0):
        ob = data.id_data
        row = layout.row(align=True)
        row.prop(item, "name", text="", emboss=False,
                 icon='SHAPEKEY_DATA' if item.model_kind == 'SHAPE_KEY' else 'OBJECT_DATA')
        _draw_value(row, ob, item)


class DMORPH_UL_merge_parts(bpy.types.UIList):
    """Rows of a merge slider: part and the model it comes from."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname,
                  index=0, flt_flag=0):
        ob = data.id_data
        row = layout.row(align=True)
        row.prop_search(item, "part", ob, "vertex_groups", text="")
        row.prop(item, "source", text="")
        if item.source == 'SHAPE_KEY' and ob.data.shape_keys is not None:
            row.prop_search(item, "model_key", ob.data.shape_keys, "key_blocks", text="")
        elif item.source == 'OBJECT':
            row.prop(item, "model_object", text="")


class VIEW3D_PT_dmorph(MorphTabPanel, bpy.types.Panel):
    """Deformation-matrix morph of the active mesh object"""

    bl_idname = "VIEW3D_PT_dmorph"
    bl_label = "Deformation Morph"

    def draw(self, context):
        layout = self.layout
        ob = _template(context)
        settings = settings_or_hint(layout, ob, "dmorph", "Select a mesh object (the template)")
        if settings is None:
            return
        layout.label(text=f"Template: {ob.name}", icon='MESH_DATA')
        col = layout.column(align=True)
        col.prop(settings, "method")
        if settings.method == 'SMOOTH':
            col.prop(settings, "w_s")

        list_with_buttons(layout, "DMORPH_UL_sliders", settings, "sliders", settings,
                          "active_slider", (("dmorph.slider_add", 'ADD'),
                                            ("dmorph.slider_remove", 'REMOVE')))

        if 0 <= settings.active_slider < len(settings.sliders):
            self._draw_slider(layout, ob, settings.sliders[settings.active_slider])

        row = layout.row(align=True)
        row.operator("dmorph.rig_build", icon='SHAPEKEY_DATA')
        row.operator("dmorph.rig_clear", icon='X')
        draw_status(layout, settings.status)

    @staticmethod
    def _draw_slider(layout, ob, slider):
        box = layout.box()
        box.prop(slider, "name")
        _draw_value(box, ob, slider, text="Value")
        box.row().prop(slider, "kind", expand=True)
        if slider.kind == 'MORPH':
            box.prop(slider, "model_kind", expand=True)
            if slider.model_kind == 'SHAPE_KEY':
                if ob.data.shape_keys is not None:
                    box.prop_search(slider, "model_key", ob.data.shape_keys, "key_blocks")
                else:
                    box.label(text="The template has no shape keys", icon='ERROR')
            else:
                box.prop(slider, "model_object")
        elif slider.kind == 'MERGE':
            list_with_buttons(box, "DMORPH_UL_merge_parts", slider, "merge_parts", slider,
                              "active_merge_part", (("dmorph.merge_part_add", 'ADD'),
                                                    ("dmorph.merge_part_remove", 'REMOVE')),
                              rows=3)
            row = box.row(align=True)
            row.prop(slider, "merge_mode", text="")
            row.prop(slider, "merge_stiffness")
            box.prop(slider, "merge_keep_sizes")
        if slider.kind == 'SIZE':
            box.prop_search(slider, "part", ob, "vertex_groups")
            box.prop(slider, "size_factor")
        else:
            box.prop(slider, "mode")
            box.prop(slider, "field")
            if slider.field == 'PART':
                box.prop_search(slider, "part", ob, "vertex_groups")
            elif slider.field == 'AXIS':
                box.row().prop(slider, "axis", expand=True)
                prop_rows(box, slider, ("ramp_low", "ramp_high"))
        if slider.kind == 'SIZE' or slider.mode != 'LINEAR' or slider.refine:
            box.prop(slider, "samples")
        box.prop(slider, "refine")
        if slider.refine:
            col = box.column(align=True)
            col.prop_search(slider, "refine_moving", ob, "vertex_groups")
            col.prop_search(slider, "refine_obstacle", ob, "vertex_groups")
            prop_rows(box, slider, ("refine_epsilon", "refine_iterations"),
                      ("refine_w_s", "refine_w_d"))
        prop_rows(box, slider, ("minimum", "maximum"))


classes = (DMORPH_UL_sliders, DMORPH_UL_merge_parts, VIEW3D_PT_dmorph)
