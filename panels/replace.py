# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Replace in Image" panel of the Morph tab: the photograph, the joint
marks (which are still missing), the per-bone depth signs and the buttons.
It only draws; what it shows comes from :mod:`services.replace`."""

import bpy

from ..bridge.context import active_armature as _armature
from .common import MorphTabPanel, draw_status, prop_column, settings_or_hint

# Rows of the joint list drawn before it folds the rest into a count.
MAX_ROWS = 40


class VIEW3D_PT_dmorph_replace(MorphTabPanel, bpy.types.Panel):
    """Pose a character like a person marked on a photograph and render it over the photo"""

    bl_idname = "VIEW3D_PT_dmorph_replace"
    bl_label = "Replace in Image"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        from ..services import replace

        layout = self.layout
        ob = _armature(context)
        settings = settings_or_hint(layout, ob, "dmorph_replace",
                                    "Select the character's armature")
        if settings is None:
            return
        col = prop_column(layout, settings, "image")
        row = col.row(align=True)
        row.prop(settings, "use_scale")
        sub = row.row(align=True)
        sub.active = settings.use_scale
        sub.prop(settings, "scale", text="")
        col.prop(settings, "tolerance")
        col.prop(settings, "engine")
        col.prop(settings, "output")

        box = layout.box()
        try:
            joints = replace.joints_panel(ob, context.scene.objects)
        except replace.ReplaceError as exc:
            box.label(text=str(exc), icon='ERROR')
            return
        tree, missing = joints.tree, joints.missing
        box.label(text=f"Joints: {tree.n_joints - len(missing)} of {tree.n_joints} marked "
                       f"(objects '{replace.JOINT_PREFIX}<joint>')",
                  icon='CHECKMARK' if not missing else 'ERROR')
        rows = box.column(align=True)
        for aliases in tree.joint_names[:MAX_ROWS]:
            done = aliases[0] not in missing
            rows.label(text=" / ".join(aliases), icon='CHECKMARK' if done else 'CANCEL')
        if tree.n_joints > MAX_ROWS:
            rows.label(text=f"... and {tree.n_joints - MAX_ROWS} more, "
                            f"{len(missing)} missing in all")
        box.operator("dmorph.replace_add_marks", icon='EMPTY_AXIS')

        box = layout.box()
        box.label(text="Depth signs (the image cannot tell)")
        flips = box.column(align=True)
        for name in tree.bone_names:
            pb = ob.pose.bones.get(name)
            if pb is None:
                continue
            row = flips.row(align=True)
            row.label(text=name, icon='BONE_DATA')
            row.prop(pb, "dmorph_flip_depth", text="Tail Back", toggle=True)
            if name in joints.offset_bones:
                row.prop(pb, "dmorph_flip_head_depth", text="Head Back", toggle=True)

        col = layout.column(align=True)
        col.operator("dmorph.replace_pose", icon='ARMATURE_DATA')
        col.operator("dmorph.replace_render", icon='RENDER_STILL')
        col.operator("dmorph.bind_mesh", icon='MOD_ARMATURE')
        layout.label(text="Driven by a depth-image sequence:")
        layout.operator("dmorph.drive_depth", icon='CAMERA_DATA')
        draw_status(layout, settings.status)


classes = (VIEW3D_PT_dmorph_replace,)
