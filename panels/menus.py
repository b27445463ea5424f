# SPDX-License-Identifier: GPL-3.0-or-later
"""Where a user finds every operator besides the Morph tab: an Object ›
Deformation Morph submenu (also under Mesh in Edit Mode), grouped as the
workflow goes (Wrap, Morph & Rig, Parts, Transfer, Analysis, Depth, Render),
and the operators that act on vertex groups or shape keys in those lists'
specials menus. Blender's menu search (F3) finds an operator only through a
menu, so every ``dmorph.*`` operator is in one (tests/blender/test_menus.py).

:func:`register` appends the draw functions of :data:`APPENDS` to Blender's
menus and :func:`unregister` takes them out again.
"""

import bpy

__all__ = ["classes", "APPENDS", "register", "unregister"]


class DMORPH_MT_wrap(bpy.types.Menu):
    """Wrap the template onto a target by marker pairs"""

    bl_idname = "DMORPH_MT_wrap"
    bl_label = "Wrap"

    def draw(self, context):
        layout = self.layout
        layout.operator("dmorph.correspond", icon='MOD_SHRINKWRAP')
        layout.separator()
        _draw_marker_pairs(layout)
        layout.separator()
        layout.operator("dmorph.markers_import", text="Import Marker Pairs...", icon='IMPORT')
        layout.operator("dmorph.markers_export", text="Export Marker Pairs...", icon='EXPORT')


class DMORPH_MT_rig(bpy.types.Menu):
    """The template's sliders, its rig of shape keys and the baked point cache"""

    bl_idname = "DMORPH_MT_rig"
    bl_label = "Morph & Rig"

    def draw(self, context):
        layout = self.layout
        layout.operator("dmorph.slider_add", icon='ADD')
        layout.operator("dmorph.slider_remove", icon='REMOVE')
        layout.operator("dmorph.merge_part_add")
        layout.operator("dmorph.merge_part_remove")
        layout.separator()
        layout.operator("dmorph.rig_build", icon='SHAPEKEY_DATA')
        layout.operator("dmorph.rig_clear")
        layout.separator()
        layout.operator("dmorph.bake_point_cache", icon='FILE_CACHE')
        layout.operator("dmorph.bake_clear")


class DMORPH_MT_parts(bpy.types.Menu):
    """Parts and conjunctions of the template, and their ramps"""

    bl_idname = "DMORPH_MT_parts"
    bl_label = "Parts"

    def draw(self, context):
        _draw_parts(self.layout)


class DMORPH_MT_transfer(bpy.types.Menu):
    """Shape keys and animation carried onto a mesh of another topology"""

    bl_idname = "DMORPH_MT_transfer"
    bl_label = "Transfer"

    def draw(self, context):
        _draw_transfer(self.layout)


class DMORPH_MT_analysis(bpy.types.Menu):
    """Comparing the template's unified models"""

    bl_idname = "DMORPH_MT_analysis"
    bl_label = "Analysis"

    def draw(self, context):
        layout = self.layout
        layout.operator("dmorph.analysis_run", icon='GRAPH')
        layout.operator("dmorph.analysis_export", text="Export Analysis...", icon='EXPORT')
        layout.operator("dmorph.analysis_clear")


class DMORPH_MT_depth(bpy.types.Menu):
    """An armature posed from depth images"""

    bl_idname = "DMORPH_MT_depth"
    bl_label = "Depth"

    def draw(self, context):
        layout = self.layout
        layout.operator("dmorph.bind_mesh", icon='ARMATURE_DATA')
        layout.operator("dmorph.drive_depth", text="Drive by Depth...", icon='CAMERA_DATA')


class DMORPH_MT_render(bpy.types.Menu):
    """Rendering the animation, and the character rendered over a photograph"""

    bl_idname = "DMORPH_MT_render"
    bl_label = "Render"

    def draw(self, context):
        layout = self.layout
        layout.operator("dmorph.render_animation", icon='RENDER_ANIMATION')
        layout.separator()
        layout.label(text="Replace in Image")
        layout.operator("dmorph.replace_add_marks")
        layout.operator("dmorph.replace_pose")
        layout.operator("dmorph.replace_render", icon='IMAGE_DATA')


class DMORPH_MT_object(bpy.types.Menu):
    """Every Deformation Morph operator, grouped as the workflow goes"""

    bl_idname = "DMORPH_MT_object"
    bl_label = "Deformation Morph"

    def draw(self, context):
        layout = self.layout
        for menu in _SUBMENUS:
            layout.menu(menu.bl_idname)


_SUBMENUS = (DMORPH_MT_wrap, DMORPH_MT_rig, DMORPH_MT_parts, DMORPH_MT_transfer,
             DMORPH_MT_analysis, DMORPH_MT_depth, DMORPH_MT_render)
classes = (*_SUBMENUS, DMORPH_MT_object)


def _draw_marker_pairs(layout):
    layout.operator("dmorph.marker_add", icon='ADD')
    layout.operator("dmorph.marker_rename", text="Rename Marker Pair...")
    layout.operator("dmorph.marker_remove", icon='REMOVE')
    layout.operator("dmorph.marker_select", icon='RESTRICT_SELECT_OFF')


def _draw_parts(layout):
    for kind, text in (('PART', "Part"), ('BLEND', "Conjunction")):
        for action, verb in (('ASSIGN', "Assign Selection to"), ('REMOVE', "Remove Selection from")):
            op = layout.operator("dmorph.group_from_selection", text=f"{verb} {text}")
            op.kind = kind
            op.action = action
    layout.operator("dmorph.ramps_compute", icon='MOD_VERTEX_WEIGHT')


def _draw_transfer(layout):
    layout.operator("dmorph.transfer_shape_keys", icon='SHAPEKEY_DATA')
    layout.operator("dmorph.transfer_animation", icon='FILE_CACHE')


def _draw_object_menu(self, context):
    self.layout.separator()
    self.layout.menu(DMORPH_MT_object.bl_idname)


def _draw_vertex_group_specials(self, context):
    layout = self.layout
    layout.separator()
    layout.label(text="Deformation Morph")
    _draw_marker_pairs(layout)
    _draw_parts(layout)


def _draw_shape_key_specials(self, context):
    layout = self.layout
    layout.separator()
    layout.label(text="Deformation Morph")
    _draw_transfer(layout)
    layout.operator("dmorph.correspond", icon='MOD_SHRINKWRAP')
    layout.operator("dmorph.rig_build")


# Blender's menu -> the draw function appended to it. The submenu sits in
# Object (Object Mode) and Mesh (Edit Mode), so the Edit-Mode operators
# (marker pairs, parts from the selection) are in F3's reach there too.
APPENDS = (("VIEW3D_MT_object", _draw_object_menu),
           ("VIEW3D_MT_edit_mesh", _draw_object_menu),
           ("MESH_MT_vertex_group_context_menu", _draw_vertex_group_specials),
           ("MESH_MT_shape_key_context_menu", _draw_shape_key_specials))


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    for menu, draw in APPENDS:
        getattr(bpy.types, menu).append(draw)


def unregister():
    for menu, draw in reversed(APPENDS):
        getattr(bpy.types, menu).remove(draw)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
