# SPDX-License-Identifier: GPL-3.0-or-later
"""Replace in Image: marks, pose, render over the photograph, and binding
meshes to the armature (:mod:`services.replace`)."""

import bpy
from bpy.props import EnumProperty

from ..bridge.context import active_armature
from .base import DmorphOperator

__all__ = ["DMORPH_OT_replace_add_marks", "DMORPH_OT_replace_pose", "DMORPH_OT_replace_render",
           "DMORPH_OT_bind_mesh"]


class _MarkedImageOperator(DmorphOperator):
    """What the operators working from the marked photograph share: they need
    an armature with an image, and keep their outcome as its status."""

    status_owner = "dmorph_replace"

    @classmethod
    def poll(cls, context):
        ob = active_armature(context)
        return ob is not None and ob.dmorph_replace.image is not None

    @staticmethod
    def _scale(settings):
        return settings.scale if settings.use_scale else None


class DMORPH_OT_replace_add_marks(_MarkedImageOperator, bpy.types.Operator):
    """Add an empty on the image for every joint of the armature not marked yet"""

    bl_idname = "dmorph.replace_add_marks"
    bl_label = "Add Missing Marks"

    def run(self, context):
        from ..services import replace

        ob = active_armature(context)
        made = replace.add_missing_marks(ob, ob.dmorph_replace.image)
        return self.done(context, f"{len(made)} mark(s) added")


class DMORPH_OT_replace_pose(_MarkedImageOperator, bpy.types.Operator):
    """Pose the armature like the joints marked on the image (bone rotations)"""

    bl_idname = "dmorph.replace_pose"
    bl_label = "Pose From Marks"

    def run(self, context):
        from ..services import replace

        ob = active_armature(context)
        settings = ob.dmorph_replace
        result = replace.pose_from_marks(ob, settings.image, scale=self._scale(settings),
                                         objects=context.scene.objects,
                                         tolerance_px=settings.tolerance)
        replace.place_camera(context.scene, result)
        return self.done(context, f"posed, scale {result.scale:.4g} image units per model unit")


class DMORPH_OT_replace_render(_MarkedImageOperator, bpy.types.Operator):
    """Pose from the marks, place an orthographic camera on the image and render the
    character over the photograph to the output PNG"""

    bl_idname = "dmorph.replace_render"
    bl_label = "Replace in Image"

    def run(self, context):
        from ..services import replace

        ob = active_armature(context)
        settings = ob.dmorph_replace
        path = bpy.path.abspath(settings.output)
        if not path.lower().endswith(".png"):
            path += ".png"
        with self.reporting(context, f"Replacing in '{settings.image.name}'") as progress:
            result = replace.replace_in_image(context.scene, ob, settings.image, path,
                                              scale=self._scale(settings), engine=settings.engine,
                                              tolerance_px=settings.tolerance, progress=progress)
        return self.done(context, f"written {path} (scale {result.scale:.4g})")


class DMORPH_OT_bind_mesh(DmorphOperator, bpy.types.Operator):
    """Bind the selected meshes to the active armature with automatic weights
    (distance-to-bone weights where Blender's heat weighting fails)"""

    bl_idname = "dmorph.bind_mesh"
    bl_label = "Bind Meshes to Armature"

    method: EnumProperty(name="Weights", default='AUTO',
                         items=[('AUTO', "Automatic", "Blender's bone heat, with a fallback"),
                                ('DISTANCE', "Distance", "Nearest bone segments, blended")],
                                description="How the bone weights are computed")

    @classmethod
    def poll(cls, context):
        return active_armature(context) is not None and any(
            o.type == 'MESH' for o in (getattr(context, "selected_objects", None) or []))

    def run(self, context):
        from ..services import replace

        meshes = [o for o in context.selected_objects if o.type == 'MESH']
        return self.done(context, replace.bind_meshes(active_armature(context), meshes,
                                                      self.method))


classes = (DMORPH_OT_replace_add_marks, DMORPH_OT_replace_pose, DMORPH_OT_replace_render,
           DMORPH_OT_bind_mesh)
