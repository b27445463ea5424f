# SPDX-License-Identifier: GPL-3.0-or-later
"""Marker pairs as vertex groups ``marker.<name>`` (issue 3), in real bpy:
adding from indices and from the Edit-Mode selection, rename, remove,
select, export and import, and the flag of a marker with no partner."""

import types

import bmesh
import bpy
import numpy as np
import pytest


def grid(n=6, size=1.0):
    x, y = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n))
    V = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1), indexing="ij")
    a = i * n + j
    return V, np.stack([a, a + 1, a + n + 1, a + n], -1).reshape(-1, 4)


@pytest.fixture
def pair(ext):
    """A template (active) and a target (selected), both 6 x 6 grids."""
    V, Q = grid()
    template = ext.bridge.mesh.new_mesh_object("Template", V, Q)
    target = ext.bridge.mesh.new_mesh_object("Target", V * 2 + [3, 0, 0], Q)
    for ob in (template, target):
        ob.select_set(True)
    bpy.context.view_layer.objects.active = template
    return template, target


def in_context(template, target):
    return bpy.context.temp_override(object=template, active_object=template,
                                     selected_objects=[template, target])


def members(ext, ob, name):
    return ext.bridge.markers.marker_vertices(ob, [name])[name][0].tolist()


def test_add_from_indices_names_and_refuses_clashes(ext, pair):
    template, target = pair
    with in_context(template, target):
        assert bpy.ops.dmorph.marker_add(template_vertex=3, target_vertex=7) == {'FINISHED'}
        bpy.ops.dmorph.marker_add(template_vertex=4, target_vertex=8)
        bpy.ops.dmorph.marker_add(template_vertex=5, target_vertex=9, name="nose")
        with pytest.raises(RuntimeError, match="already has a vertex group 'marker.nose'"):
            bpy.ops.dmorph.marker_add(template_vertex=6, target_vertex=10, name="nose")
        with pytest.raises(RuntimeError, match="outside 0..35"):
            bpy.ops.dmorph.marker_add(template_vertex=2, target_vertex=36)
    for ob in pair:
        assert ext.bridge.markers.marker_group_names(ob) == ["marker.001", "marker.002", "marker.nose"]
    assert members(ext, template, "marker.001") == [3] and members(ext, target, "marker.001") == [7]
    assert members(ext, template, "marker.nose") == [5]
    assert members(ext, target, "marker.nose") == [9]
    found = ext.bridge.markers.pair_markers(template, target)
    assert found.pairs.tolist() == [[3, 7], [4, 8], [5, 9]] and not found.unpaired
    assert template.vertex_groups.active.name == "marker.nose"


def test_target_must_be_a_mesh_and_not_the_template(ext, pair):
    template, target = pair
    empty = bpy.data.objects.new("Empty", None)
    bpy.context.scene.collection.objects.link(empty)
    with bpy.context.temp_override(object=template, active_object=template,
                                   selected_objects=[template, empty]):
        with pytest.raises(RuntimeError, match="'Empty' is a empty object, not a mesh"):
            bpy.ops.dmorph.marker_add(template_vertex=1, target_vertex=1)
    with bpy.context.temp_override(object=template, active_object=template,
                                   selected_objects=[template]):
        with pytest.raises(RuntimeError, match="select exactly one other object"):
            bpy.ops.dmorph.marker_add(template_vertex=1, target_vertex=1)
        with pytest.raises(RuntimeError, match="is the template itself"):
            bpy.ops.dmorph.marker_add(template_vertex=1, target_vertex=1, target="Template")
        # The panel's target needs no selection.
        template.dmorph_correspond.target = target
        assert bpy.ops.dmorph.marker_add(template_vertex=1, target_vertex=2) == {'FINISHED'}
    assert not template.vertex_groups.get("marker.002")
    assert members(ext, target, "marker.001") == [2]


def pick_in_edit_mode(ob, vertex):
    """Test helper: make ``vertex`` the selected, active vertex of ``ob`` in Edit Mode."""
    bm = bmesh.from_edit_mesh(ob.data)
    for v in bm.verts:
        v.select = False
    bm.verts.ensure_lookup_table()
    bm.verts[vertex].select = True
    bm.select_history.clear()
    bm.select_history.add(bm.verts[vertex])
    bm.select_flush(False)
    bmesh.update_edit_mesh(ob.data)


def test_add_from_the_edit_mode_selection(ext, pair):
    template, target = pair
    bpy.ops.object.mode_set(mode='EDIT')
    assert template.mode == 'EDIT' and target.mode == 'EDIT'
    pick_in_edit_mode(template, 14)
    pick_in_edit_mode(target, 20)
    with in_context(template, target):
        assert bpy.ops.dmorph.marker_add() == {'FINISHED'}
        # Several selected and none active: the user is told to pick one.
        bm = bmesh.from_edit_mesh(target.data)
        bm.select_history.clear()
        bm.verts.ensure_lookup_table()
        bm.verts[21].select = True
        bmesh.update_edit_mesh(target.data)
        with pytest.raises(RuntimeError, match="'Target': select one vertex"):
            bpy.ops.dmorph.marker_add()
    assert template.mode == 'EDIT'   # the user stays in Edit Mode
    bpy.ops.object.mode_set(mode='OBJECT')
    assert members(ext, template, "marker.001") == [14]
    assert members(ext, target, "marker.001") == [20]
    assert ext.bridge.markers.marker_group_names(target) == ["marker.001"]


def test_rename_and_remove_both_sides(ext, pair):
    template, target = pair
    with in_context(template, target):
        bpy.ops.dmorph.marker_add(template_vertex=1, target_vertex=2)
        bpy.ops.dmorph.marker_add(template_vertex=3, target_vertex=4)
        assert bpy.ops.dmorph.marker_rename(name="marker.001", new_name="ear") == {'FINISHED'}
        with pytest.raises(RuntimeError, match="already has a vertex group 'marker.002'"):
            bpy.ops.dmorph.marker_rename(name="ear", new_name="002")
        for ob in pair:
            assert ext.bridge.markers.marker_group_names(ob) == ["marker.ear", "marker.002"]
        assert members(ext, target, "marker.ear") == [2]
        template.vertex_groups.active_index = template.vertex_groups["marker.002"].index
        assert bpy.ops.dmorph.marker_remove() == {'FINISHED'}   # the active marker
        for ob in pair:
            assert ext.bridge.markers.marker_group_names(ob) == ["marker.ear"]
        bpy.ops.dmorph.marker_remove(name="ear")
        for ob in pair:
            assert ext.bridge.markers.marker_group_names(ob) == []
        with pytest.raises(RuntimeError, match="no object has the marker 'marker.ear'"):
            bpy.ops.dmorph.marker_remove(name="ear")


def test_select_jumps_to_the_pair_in_edit_mode(ext, pair):
    template, target = pair
    with in_context(template, target):
        bpy.ops.dmorph.marker_add(template_vertex=7, target_vertex=30, name="tail")
        bpy.ops.dmorph.marker_add(template_vertex=8, target_vertex=31)
        assert bpy.ops.dmorph.marker_select(name="tail") == {'FINISHED'}
    assert template.mode == 'EDIT' and target.mode == 'EDIT'
    for ob, vertex in ((template, 7), (target, 30)):
        bm = bmesh.from_edit_mesh(ob.data)
        assert [v.index for v in bm.verts if v.select] == [vertex]
        assert bm.select_history.active.index == vertex
    bpy.ops.object.mode_set(mode='OBJECT')


def test_an_import_that_replaces_never_stops_half_way(ext, pair, tmp_path):
    """A pair named "marker." (nothing after the prefix) made add_pair refuse
    after the replacing import had removed every marker: the objects were
    left with half the pairs. Such a name now gets a free one."""
    template, target = pair
    path = tmp_path / "pairs.txt"
    path.write_text("1 2  # marker.a\n5 35  # marker.\n20 0  # marker.b\n")
    for ob in pair:
        ext.bridge.markers.add_marker(ob, "marker.old", 3)
    with in_context(template, target):
        assert bpy.ops.dmorph.markers_import(filepath=str(path), replace=True) == {'FINISHED'}
    for ob in pair:
        assert ext.bridge.markers.marker_group_names(ob) == ["marker.a", "marker.001",
                                                             "marker.b"]
    assert ext.bridge.markers.pair_markers(template, target).pairs.tolist() == \
        [[1, 2], [5, 35], [20, 0]]


def test_export_import_round_trip(ext, pair, tmp_path):
    template, target = pair
    path = tmp_path / "pairs.txt"
    with in_context(template, target):
        for a, b, name in ((1, 2, ""), (5, 35, "nose"), (20, 0, "")):
            bpy.ops.dmorph.marker_add(template_vertex=a, target_vertex=b, name=name)
        template.vertex_groups.new(name="marker.lonely")   # left out, with a warning
        assert bpy.ops.dmorph.markers_export(filepath=str(path)) == {'FINISHED'}
        text = path.read_text().splitlines()
        assert text[1:] == ["1 2  # marker.001", "5 35  # marker.nose", "20 0  # marker.002"]
        # The core reads what the operator writes.
        from deformation_morph.core.correspond import read_markers
        assert read_markers(path).tolist() == [[1, 2], [5, 35], [20, 0]]

        assert bpy.ops.dmorph.markers_import(filepath=str(path), replace=True) == {'FINISHED'}
        for ob in pair:
            assert ext.bridge.markers.marker_group_names(ob) == ["marker.001", "marker.nose",
                                                         "marker.002"]
        assert ext.bridge.markers.pair_markers(template, target).pairs.tolist() == \
            [[1, 2], [5, 35], [20, 0]]
        # Importing again adds nothing: the pairs are there.
        bpy.ops.dmorph.markers_import(filepath=str(path))
        assert len(template.vertex_groups) == 3

        # A file of the shared data's kind: a count line, "a, b" pairs, no names.
        cons = tmp_path / "other.cons"
        cons.write_text("2\n7, 8\n9, 10\n")
        bpy.ops.dmorph.markers_import(filepath=str(cons))
        assert ext.bridge.markers.marker_group_names(target)[-2:] == ["marker.003", "marker.004"]
        assert members(ext, target, "marker.004") == [10]
        # Bad indices: nothing written.
        bad = tmp_path / "bad.txt"
        bad.write_text("1 2\n3 99\n")
        before = [g.name for g in template.vertex_groups]
        with pytest.raises(RuntimeError, match="target vertex 99, outside 0..35"):
            bpy.ops.dmorph.markers_import(filepath=str(bad))
        assert [g.name for g in template.vertex_groups] == before


def test_unpaired_and_empty_markers_are_flagged(ext, pair):
    template, target = pair
    with in_context(template, target):
        bpy.ops.dmorph.marker_add(template_vertex=1, target_vertex=2)
    template.vertex_groups.new(name="marker.left")
    ext.bridge.markers.add_marker(target, "marker.right", 3)
    found = ext.bridge.markers.pair_markers(template, target)
    assert found.names == ["marker.001"]
    assert found.template_only == ["marker.left"] and found.target_only == ["marker.right"]

    # The panel's list says which markers have no partner.
    log = []

    class Row:
        def row(self, **kwargs):
            return self

        def label(self, text="", icon=""):
            log.append((text, icon))

    context = types.SimpleNamespace(selected_objects=[template, target])
    ul = bpy.types.DMORPH_UL_markers
    for group in template.vertex_groups:
        ul.draw_item(None, context, Row(), template, group, 0, template.vertex_groups,
                     "active_index")
    assert ("paired", 'CHECKMARK') in log and ("not on Target", 'ERROR') in log
    flags, _ = ul.filter_items(types.SimpleNamespace(filter_name="", bitflag_filter_item=1),
                               context, template, "vertex_groups")
    assert sum(flags) == 2   # marker groups only

    # A paired marker group with no vertex is an error naming the object and group.
    target.vertex_groups.new(name="marker.left")
    with pytest.raises(ext.bridge.markers.MarkerError,
                       match="'Template': marker group 'marker.left' holds no vertex"):
        ext.bridge.markers.pair_markers(template, target)
    # A vertex of weight 0 is no member (Blender shows it in the group all the same).
    template.vertex_groups["marker.left"].add([3], 0.0, 'REPLACE')
    with pytest.raises(ext.bridge.markers.MarkerError,
                       match="'Template': marker group 'marker.left' holds no vertex of weight "
                             "above 0"):
        ext.bridge.markers.pair_markers(template, target)


def test_a_group_of_several_vertices_stands_for_its_centroid(ext, pair):
    template, target = pair
    V = ext.bridge.mesh.read_vertices(template)
    ext.bridge.markers.add_marker(target, "marker.a", 0)
    # Vertices 0, 2 and 12, 14 of the 6 x 6 grid: their centroid is nearest vertex 7.
    ext.bridge.markers.add_marker(template, "marker.a", 0)
    template.vertex_groups["marker.a"].add([2, 12, 14], 1.0, 'REPLACE')
    found = ext.bridge.markers.pair_markers(template, target, V)
    assert found.pairs.tolist() == [[7, 0]] and found.several == ["marker.a"]


def test_marker_read_is_one_pass_and_quick(ext):
    """A 40,000-vertex grid with 50 markers reads in one pass over the vertices."""
    import time

    V, Q = grid(200)
    ob = ext.bridge.mesh.new_mesh_object("Big", V, Q)
    ob.vertex_groups.new(name="other").add(list(range(0, len(V), 2)), 0.5, 'REPLACE')
    for k in range(50):
        ext.bridge.markers.add_marker(ob, f"marker.{k:03d}", 800 * k)
    start = time.perf_counter()
    found = ext.bridge.markers.marker_vertices(ob)
    seconds = time.perf_counter() - start
    assert [found[f"marker.{k:03d}"][0].tolist() for k in range(50)] == [[800 * k]
                                                                         for k in range(50)]
    assert seconds < 1.0, seconds
