# SPDX-License-Identifier: GPL-3.0-or-later
"""Every ``dmorph.*`` operator Blender has registered is reachable from a
menu of Blender's own (so menu search, F3, finds it), unless it is marked
INTERNAL; and unregistering takes the menus away again.

The menus are drawn for real: each draw function appended to Blender's
menus (found in the menu's ``_dyn_ui_initialize()``, the list Blender
itself draws) is called with a layout that records its ``operator`` and
``menu`` calls, and every submenu it names is drawn the same way."""

import types

import bpy
import pytest

# Blender's menus the extension appends to, and where each is.
BLENDER_MENUS = ("VIEW3D_MT_object", "VIEW3D_MT_edit_mesh", "MESH_MT_vertex_group_context_menu",
                 "MESH_MT_shape_key_context_menu")


class RecordingLayout:
    """A stand-in ``UILayout``: records ``operator(idname)`` and
    ``menu(idname)``, lets every other call through (rows and columns are
    recorded into the same lists)."""

    def __init__(self, operators=None, menus=None):
        self.operators = [] if operators is None else operators
        self.menus = [] if menus is None else menus

    def operator(self, idname, **kwargs):
        self.operators.append(idname)
        return types.SimpleNamespace()  # the operator's properties, set by the draw

    def menu(self, idname, **kwargs):
        self.menus.append(idname)

    def _sub(self, *args, **kwargs):
        return RecordingLayout(self.operators, self.menus)

    row = column = box = split = column_flow = grid_flow = _sub

    def __getattr__(self, name):  # separator, label, prop, ...
        return lambda *args, **kwargs: None


def ours(ext, menu):
    """The draw functions of the extension in Blender's ``menu``."""
    return [f for f in getattr(bpy.types, menu)._dyn_ui_initialize()
            if getattr(f, "__module__", "").startswith(ext.__name__ + ".")]


def reachable(draws):
    """The operators reachable by drawing ``draws``, following submenus."""
    layout = RecordingLayout()
    for draw in draws:
        draw(types.SimpleNamespace(layout=layout), bpy.context)
    seen = set()
    while set(layout.menus) - seen:
        idname = sorted(set(layout.menus) - seen)[0]
        seen.add(idname)
        menu = getattr(bpy.types, idname)
        menu.draw(types.SimpleNamespace(layout=layout), bpy.context)
    return set(layout.operators), seen


def registered_operators():
    """``dmorph.<name>`` of every operator Blender has registered, INTERNAL ones apart."""
    public, internal = set(), set()
    for name in dir(bpy.ops.dmorph):
        idname = f"dmorph.{name}"
        cls = getattr(bpy.types, f"DMORPH_OT_{name}")
        (internal if 'INTERNAL' in getattr(cls, "bl_options", set()) else public).add(idname)
    return public, internal


def test_every_operator_is_in_the_object_menu(ext):
    public, internal = registered_operators()
    assert len(public) >= 25, public  # the extension's operators are all registered
    draws = ours(ext, "VIEW3D_MT_object")
    assert draws, "nothing appended to Object"
    found, submenus = reachable(draws)
    assert found <= public | internal, found - public - internal  # no stale idnames
    assert public - found == set(), f"not in any menu: {sorted(public - found)}"
    # Grouped: the Object submenu holds submenus, each with some operators.
    assert {"DMORPH_MT_object", "DMORPH_MT_wrap", "DMORPH_MT_rig", "DMORPH_MT_parts",
            "DMORPH_MT_transfer", "DMORPH_MT_analysis", "DMORPH_MT_depth",
            "DMORPH_MT_render"} <= submenus
    for idname in submenus - {"DMORPH_MT_object"}:
        assert reachable([getattr(bpy.types, idname).draw])[0], f"{idname} is empty"


def test_edit_mode_and_specials_menus(ext):
    found, _ = reachable(ours(ext, "VIEW3D_MT_edit_mesh"))
    assert {"dmorph.marker_add", "dmorph.group_from_selection"} <= found
    found, _ = reachable(ours(ext, "MESH_MT_vertex_group_context_menu"))
    assert {"dmorph.marker_add", "dmorph.marker_select", "dmorph.marker_remove",
            "dmorph.group_from_selection", "dmorph.ramps_compute"} <= found
    found, _ = reachable(ours(ext, "MESH_MT_shape_key_context_menu"))
    assert {"dmorph.transfer_shape_keys", "dmorph.transfer_animation"} <= found


def test_menu_entries_set_real_operator_properties(ext):
    """The parts entries set kind/action: the values must be the operator's own."""
    layout = RecordingLayout()
    settings = []
    layout.operator = lambda idname, **kw: settings.append(types.SimpleNamespace(idname=idname)) \
        or settings[-1]
    bpy.types.DMORPH_MT_parts.draw(types.SimpleNamespace(layout=layout), bpy.context)
    props = bpy.ops.dmorph.group_from_selection.get_rna_type().properties
    pairs = set()
    for entry in settings:
        if entry.idname != "dmorph.group_from_selection":
            continue
        assert entry.kind in props["kind"].enum_items.keys()
        assert entry.action in props["action"].enum_items.keys()
        pairs.add((entry.kind, entry.action))
    assert pairs == {('PART', 'ASSIGN'), ('PART', 'REMOVE'), ('BLEND', 'ASSIGN'),
                     ('BLEND', 'REMOVE')}


@pytest.fixture
def unregistered(ext):
    ext.unregister()
    try:
        yield ext
    finally:
        ext.register()


def test_unregister_removes_the_menus(unregistered):
    ext = unregistered
    for menu in BLENDER_MENUS:
        assert ours(ext, menu) == [], menu
    assert not hasattr(bpy.types, "DMORPH_MT_object")
    assert not hasattr(bpy.types, "DMORPH_OT_rig_build")
