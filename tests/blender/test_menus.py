# SPDX-License-Identifier: GPL-3.0-or-later
"""Every ``dmorph.*`` operator Blender has registered is reachable from a
menu of Blender's own (so menu search, F3, finds it), unless it is marked
INTERNAL; and unregistering takes the menus away again.

The menus are drawn for real: each draw function appended to Blender's
menus (found in the menu's ``_dyn_ui_initialize()``, the list Blender
itself draws) is called with a layout that records its ``operator`` and
``menu`` calls (and refuses an operator property that does not exist), and
every submenu it names is drawn the same way."""

import types

import bpy
import pytest

from dmtest import RecordingLayout

# Blender's menus the extension appends to.
BLENDER_MENUS = ("VIEW3D_MT_object", "VIEW3D_MT_edit_mesh", "MESH_MT_vertex_group_context_menu",
                 "MESH_MT_shape_key_context_menu")


def ours(ext, menu):
    """The draw functions of the extension in Blender's ``menu``."""
    return [f for f in getattr(bpy.types, menu)._dyn_ui_initialize()
            if getattr(f, "__module__", "").startswith(ext.__name__ + ".")]


def reachable(draws):
    """(operators, submenus) reachable by drawing ``draws``, following submenus."""
    log = []
    for draw in draws:
        draw(types.SimpleNamespace(layout=RecordingLayout(log)), bpy.context)
    seen = set()
    while True:
        todo = sorted({name for kind, name in log if kind == "menu"} - seen)
        if not todo:
            break
        seen.add(todo[0])
        getattr(bpy.types, todo[0]).draw(types.SimpleNamespace(layout=RecordingLayout(log)),
                                         bpy.context)
    return {name for kind, name in log if kind == "operator"}, seen


def registered_operators():
    """``dmorph.<name>`` of every operator Blender has registered: (public, INTERNAL)."""
    public, internal = set(), set()
    for name in dir(bpy.ops.dmorph):
        cls = getattr(bpy.types, f"DMORPH_OT_{name}")
        (internal if 'INTERNAL' in getattr(cls, "bl_options", set()) else public).add(
            f"dmorph.{name}")
    return public, internal


def test_every_operator_is_in_the_object_menu(ext):
    public, internal = registered_operators()
    assert len(public) >= 25, public  # the extension's operators are all registered
    draws = ours(ext, "VIEW3D_MT_object")
    assert draws, "nothing appended to Object"
    found, submenus = reachable(draws)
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


def test_parts_entries_set_the_operators_own_values(ext):
    """Part / conjunction, assign / remove: four entries of one operator."""
    entries = []
    layout = types.SimpleNamespace(
        operator=lambda idname, **kw: entries.append(types.SimpleNamespace()) or entries[-1],
        separator=lambda **kw: None, label=lambda **kw: None)
    bpy.types.DMORPH_MT_parts.draw(types.SimpleNamespace(layout=layout), bpy.context)
    props = bpy.ops.dmorph.group_from_selection.get_rna_type().properties
    pairs = {(e.kind, e.action) for e in entries if hasattr(e, "kind")}
    assert pairs == {('PART', 'ASSIGN'), ('PART', 'REMOVE'), ('BLEND', 'ASSIGN'),
                     ('BLEND', 'REMOVE')}
    assert {k for k, _ in pairs} <= set(props["kind"].enum_items.keys())
    assert {a for _, a in pairs} <= set(props["action"].enum_items.keys())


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
