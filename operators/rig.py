# SPDX-License-Identifier: GPL-3.0-or-later
"""Build Rig and Clear Rig (:mod:`services.rig`)."""

import bpy

from ..bridge.context import active_template
from .base import TemplateOperator

__all__ = ["DMORPH_OT_rig_build", "DMORPH_OT_rig_clear"]


class DMORPH_OT_rig_build(TemplateOperator, bpy.types.Operator):
    """Write one shape key per slider holding its least-squares morph, driven by the slider"""

    bl_idname = "dmorph.rig_build"
    bl_label = "Build Rig"

    def run(self, context):
        from ..services import rig

        ob = active_template(context)
        was_editing = ob.mode == 'EDIT'
        if was_editing:
            # Keys written under Edit Mode would be overwritten on leaving it.
            bpy.ops.object.mode_set(mode='OBJECT')
        try:
            with self.reporting(context, f"Building the rig of '{ob.name}'") as progress:
                result = rig.build_rig(ob, progress=progress)
        finally:
            if was_editing:
                bpy.ops.object.mode_set(mode='EDIT')
        sampled = (f" ({len(result.samples)} sampled slider(s) with in-betweens)"
                   if result.samples else "")
        warned = f", {len(result.warnings)} warning(s)" if result.warnings else ""
        return self.done(context, f"Rig: {len(result.keys)} slider key(s) in "
                                  f"{result.seconds:.2f} s{sampled}{warned}", result.warnings)


class DMORPH_OT_rig_clear(TemplateOperator, bpy.types.Operator):
    """Remove the rig's shape keys (dmorph:*) and their drivers; your own keys stay"""

    bl_idname = "dmorph.rig_clear"
    bl_label = "Clear Rig"

    def run(self, context):
        from ..services import rig

        ob = active_template(context)
        self.refuse_in_edit_mode(ob, "clear the rig")
        return self.done(context, f"Rig cleared: {len(rig.clear_rig(ob))} key(s) removed")


classes = (DMORPH_OT_rig_build, DMORPH_OT_rig_clear)
