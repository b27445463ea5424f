# SPDX-License-Identifier: GPL-3.0-or-later
"""Adding and removing ω-sliders of a template object and the rows of a merge
slider (:mod:`services.sliders`)."""

import bpy
from bpy.props import StringProperty

from ..bridge.context import active_template
from .base import DmorphOperator, SliderOperator, TemplateOperator

__all__ = ["DMORPH_OT_slider_add", "DMORPH_OT_slider_remove", "DMORPH_OT_merge_part_add",
           "DMORPH_OT_merge_part_remove"]


class DMORPH_OT_slider_add(TemplateOperator, bpy.types.Operator):
    """Add an ω-slider to the template; its value is a keyframable custom property"""

    bl_idname = "dmorph.slider_add"
    bl_label = "Add Slider"

    name: StringProperty(name="Name", default="",
                         description="Name of the new slider (empty: a default name)")
    model_key: StringProperty(name="Shape Key", default="",
                              description="Shape key the slider morphs towards (empty: the "
                                          "active shape key)")

    def run(self, context):
        from ..services import sliders

        ob = active_template(context)
        slider = sliders.add_slider(ob, self.name,
                                    model_key=self.model_key or sliders.default_model_key(ob))
        return self.done(context, f"Added slider '{slider.name}' to '{ob.name}'")


class DMORPH_OT_slider_remove(SliderOperator, bpy.types.Operator):
    """Remove the active slider, its value property, keyframes and rig key"""

    bl_idname = "dmorph.slider_remove"
    bl_label = "Remove Slider"

    def run(self, context):
        from ..services import sliders

        ob = active_template(context)
        name = sliders.remove_slider(ob, ob.dmorph.active_slider)
        return self.done(context, f"Removed slider '{name}' from '{ob.name}'")


class _MergePartOperator(DmorphOperator):
    """On the rows of the active merge slider, when ``_ready(slider)``."""

    @staticmethod
    def _slider(context):
        from ..services import sliders

        return sliders.active_slider(active_template(context))

    @classmethod
    def poll(cls, context):
        slider = cls._slider(context)
        return slider is not None and cls._ready(slider)


class DMORPH_OT_merge_part_add(_MergePartOperator, bpy.types.Operator):
    """Add a row to the active merge slider: the active part.* group, from a model"""

    bl_idname = "dmorph.merge_part_add"
    bl_label = "Add Merge Part"

    @staticmethod
    def _ready(slider):
        return slider.kind == 'MERGE'

    def run(self, context):
        from ..services import sliders

        sliders.add_merge_part(self._slider(context),
                               sliders.active_part_group(active_template(context)))
        return {'FINISHED'}


class DMORPH_OT_merge_part_remove(_MergePartOperator, bpy.types.Operator):
    """Remove the active row of the active merge slider"""

    bl_idname = "dmorph.merge_part_remove"
    bl_label = "Remove Merge Part"

    @staticmethod
    def _ready(slider):
        return len(slider.merge_parts) > 0

    def run(self, context):
        from ..services import sliders

        sliders.remove_merge_part(self._slider(context))
        return {'FINISHED'}


classes = (DMORPH_OT_slider_add, DMORPH_OT_slider_remove, DMORPH_OT_merge_part_add,
           DMORPH_OT_merge_part_remove)
