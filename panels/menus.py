# SPDX-License-Identifier: GPL-3.0-or-later
"""Where a user finds every operator besides the Morph tab: an Object ›
Deformation Morph submenu (also under Mesh in Edit Mode), grouped as the
workflow goes (Wrap, Morph & Rig, Parts, Transfer, Analysis, Depth, Render),
and the operators that act on vertex groups or shape keys in those lists'
specials menus. Blender's menu search (F3) finds an operator only through a
menu, so every ``dmorph.*`` operator is in one (tests/blender/test_menus.py).

A menu is a tuple of entries (:func:`_op`, :data:`_SEPARATOR`, a label
string), drawn by :func:`_draw_entries`; the specials menus reuse the
groups' entries. :func:`register` appends the draw functions of
:data:`APPENDS` to Blender's menus and :func:`unregister` takes them out.
"""

import bpy

__all__ = ["classes", "APPENDS", "register", "unregister"]

_SEPARATOR = None


def _op(idname, text="", icon='NONE', **properties):
    """An operator entry: its button text (empty: the operator's label), icon,
    and the operator properties the entry sets."""
    return idname, text, icon, properties


_MARKER_PAIRS = (
    _op("dmorph.marker_add", icon='ADD'),
    _op("dmorph.marker_rename", "Rename Marker Pair..."),
    _op("dmorph.marker_remove", icon='REMOVE'),
    _op("dmorph.marker_select", icon='RESTRICT_SELECT_OFF'),
)
_WRAP = (
    _op("dmorph.correspond", icon='MOD_SHRINKWRAP'),
    _SEPARATOR, *_MARKER_PAIRS, _SEPARATOR,
    _op("dmorph.markers_import", "Import Marker Pairs...", 'IMPORT'),
    _op("dmorph.markers_export", "Export Marker Pairs...", 'EXPORT'),
)
_RIG = (
    _op("dmorph.slider_add", icon='ADD'),
    _op("dmorph.slider_remove", icon='REMOVE'),
    _op("dmorph.merge_part_add"),
    _op("dmorph.merge_part_remove"),
    _SEPARATOR,
    _op("dmorph.rig_build", icon='SHAPEKEY_DATA'),
    _op("dmorph.rig_clear"),
    _SEPARATOR,
    _op("dmorph.bake_point_cache", icon='FILE_CACHE'),
    _op("dmorph.bake_clear"),
)
_PARTS = (
    *(_op("dmorph.group_from_selection", f"{verb} {text}", kind=kind, action=action)
      for kind, text in (('PART', "Part"), ('BLEND', "Conjunction"))
      for action, verb in (('ASSIGN', "Assign Selection to"), ('REMOVE', "Remove Selection from"))),
    _op("dmorph.ramps_compute", icon='MOD_VERTEX_WEIGHT'),
)
_TRANSFER = (
    _op("dmorph.transfer_shape_keys", icon='SHAPEKEY_DATA'),
    _op("dmorph.transfer_animation", icon='FILE_CACHE'),
)
_ANALYSIS = (
    _op("dmorph.analysis_run", icon='GRAPH'),
    _op("dmorph.analysis_export", "Export Analysis...", 'EXPORT'),
    _op("dmorph.analysis_clear"),
)
_DEPTH = (
    _op("dmorph.bind_mesh", icon='ARMATURE_DATA'),
    _op("dmorph.drive_depth", "Drive by Depth...", 'CAMERA_DATA'),
)
_RENDER = (
    _op("dmorph.render_animation", icon='RENDER_ANIMATION'),
    _SEPARATOR, "Replace in Image",
    _op("dmorph.replace_add_marks"),
    _op("dmorph.replace_pose"),
    _op("dmorph.replace_render", icon='IMAGE_DATA'),
)


def _draw_entries(layout, entries):
    for entry in entries:
        if entry is _SEPARATOR:
            layout.separator()
        elif isinstance(entry, str):
            layout.label(text=entry)
        else:
            idname, text, icon, properties = entry
            button = layout.operator(idname, icon=icon, **({"text": text} if text else {}))
            for name, value in properties.items():
                setattr(button, name, value)


def _menu(idname, label, description, entries):
    """A ``bpy.types.Menu`` class drawing ``entries``."""
    def draw(self, context):
        _draw_entries(self.layout, entries)

    return type(idname, (bpy.types.Menu,), {
        "__doc__": description, "bl_idname": idname, "bl_label": label, "draw": draw})


_GROUPS = (
    _menu("DMORPH_MT_wrap", "Wrap", "Wrap the template onto a target by marker pairs", _WRAP),
    _menu("DMORPH_MT_rig", "Morph & Rig",
          "The template's sliders, its rig of shape keys and the baked point cache", _RIG),
    _menu("DMORPH_MT_parts", "Parts", "Parts and conjunctions of the template, and their ramps",
          _PARTS),
    _menu("DMORPH_MT_transfer", "Transfer",
          "Shape keys and animation carried onto a mesh of another topology", _TRANSFER),
    _menu("DMORPH_MT_analysis", "Analysis", "Comparing the template's unified models",
          _ANALYSIS),
    _menu("DMORPH_MT_depth", "Depth", "An armature posed from depth images", _DEPTH),
    _menu("DMORPH_MT_render", "Render",
          "Rendering the animation, and the character rendered over a photograph", _RENDER),
)


class DMORPH_MT_object(bpy.types.Menu):
    """Every Deformation Morph operator, grouped as the workflow goes"""

    bl_idname = "DMORPH_MT_object"
    bl_label = "Deformation Morph"

    def draw(self, context):
        for menu in _GROUPS:
            self.layout.menu(menu.bl_idname)


classes = (*_GROUPS, DMORPH_MT_object)


def _draw_object_menu(self, context):
    self.layout.separator()
    self.layout.menu(DMORPH_MT_object.bl_idname)


def _draw_vertex_group_specials(self, context):
    _draw_entries(self.layout, (_SEPARATOR, "Deformation Morph", *_MARKER_PAIRS, *_PARTS))


def _draw_shape_key_specials(self, context):
    _draw_entries(self.layout, (_SEPARATOR, "Deformation Morph", *_TRANSFER,
                                _op("dmorph.correspond", icon='MOD_SHRINKWRAP'),
                                _op("dmorph.rig_build")))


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
