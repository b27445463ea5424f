# SPDX-License-Identifier: GPL-3.0-or-later
"""Bake Point Cache and Clear Bake (:mod:`services.bake`)."""

import bpy
from bpy.props import BoolProperty, IntProperty, StringProperty

from ..bridge.context import active_template
from .base import SliderOperator, TemplateOperator

__all__ = ["DMORPH_OT_bake_point_cache", "DMORPH_OT_bake_clear"]


class DMORPH_OT_bake_point_cache(SliderOperator, bpy.types.Operator):
    """Bake the sliders' exact morph per frame to a PC2 cache; renders without the extension"""

    bl_idname = "dmorph.bake_point_cache"
    bl_label = "Bake Point Cache"

    filepath: StringProperty(name="File", subtype='FILE_PATH', default="",
                             description="The .pc2 to write (default: //<object>.pc2)")
    use_scene_range: BoolProperty(name="Scene Range", default=True,
                                  description="Bake the scene's frame range")
    frame_start: IntProperty(name="Start", default=1,
                             description="First frame baked when Scene Range is off")
    frame_end: IntProperty(name="End", default=250,
                           description="Last frame baked when Scene Range is off")

    def run(self, context):
        from ..services import bake

        ob = active_template(context)
        scene = context.scene
        path = self.filepath or f"//{bpy.path.clean_name(ob.name)}.pc2"
        first, last = ((scene.frame_start, scene.frame_end) if self.use_scene_range
                       else (self.frame_start, self.frame_end))
        with self.reporting(context, f"Baking '{ob.name}' to {path}") as progress:
            result = bake.bake_point_cache(ob, path, first, last, progress=progress)
        return self.done(context, f"Baked {len(result.frames)} frame(s) to {result.path} in "
                                  f"{result.seconds:.2f} s; {len(result.muted)} rig key(s) muted",
                         result.warnings)


class DMORPH_OT_bake_clear(TemplateOperator, bpy.types.Operator):
    """Remove the baked point cache's modifier and play the rig's shape keys again"""

    bl_idname = "dmorph.bake_clear"
    bl_label = "Clear Bake"

    def run(self, context):
        from ..services import bake

        cleared = bake.clear_bake(active_template(context))
        return self.done(context, "Bake cleared" if cleared else "No bake to clear")


classes = (DMORPH_OT_bake_point_cache, DMORPH_OT_bake_clear)
