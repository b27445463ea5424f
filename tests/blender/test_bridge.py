# SPDX-License-Identifier: GPL-3.0-or-later
"""bridge: Blender data to and from numpy, exactly."""

import bmesh
import bpy
import numpy as np
import pytest

from deformation_morph.core.mesh import triangulate_polygons

# Two quads, a triangle and a pentagon, sharing edges.
V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0], [3, 0.5, 0.2],
              [0.5, 2, 0.1], [-0.5, 1.5, 0]], dtype=np.float64)
POLYGONS = [[0, 1, 2, 3], [1, 4, 5, 2], [4, 6, 5], [3, 2, 5, 7, 8]]


@pytest.fixture
def bridge(ext):
    """The bridge modules by the short names these tests use."""
    b = ext.bridge
    return type("Bridge", (), dict(mesh=b.mesh, keys=b.shape_keys, groups=b.vertex_groups,
                                   compat=b.compat))


def test_mesh_round_trip_quads_triangle_ngon(bridge):
    ob = bridge.mesh.new_mesh_object("Mixed", V, POLYGONS)
    assert ob.name in bpy.context.scene.collection.objects
    me = ob.data
    assert [list(p.vertices) for p in me.polygons] == POLYGONS
    assert len(me.edges) == 12  # edges are derived from the polygons
    data = bridge.mesh.read_mesh(ob)
    assert data.V.dtype == np.float64 and data.F.dtype == np.int64
    assert np.array_equal(data.V, V.astype(np.float32).astype(np.float64))
    assert data.loop_totals.tolist() == [4, 4, 3, 5]
    F, face_polygon = triangulate_polygons(
        np.concatenate(POLYGONS), [0, 4, 8, 11], [4, 4, 3, 5])
    assert np.array_equal(data.F, F) and np.array_equal(data.face_polygon, face_polygon)
    assert data.F[:2].tolist() == [[0, 1, 2], [0, 2, 3]]  # fan, vertex order kept
    assert data.face_polygon.tolist() == [0, 0, 1, 1, 2, 3, 3, 3]


def test_mesh_from_triangle_array(bridge):
    F = np.array([[0, 1, 2], [0, 2, 3]])
    ob = bridge.mesh.new_mesh_object("Tris", V[:4], F)
    data = bridge.mesh.read_mesh(ob)
    assert np.array_equal(data.F, F)
    with pytest.raises(ValueError, match="'Bad': polygon corners use vertex indices outside"):
        bridge.mesh.new_mesh_object("Bad", V[:3], np.array([[0, 1, 3]]))


def test_read_sees_edit_mode_changes(bridge):
    ob = bridge.mesh.new_mesh_object("Editing", V, POLYGONS)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode='EDIT')
    bm = bmesh.from_edit_mesh(ob.data)
    bm.verts.ensure_lookup_table()
    bm.verts[6].co.z = 5.0
    bmesh.update_edit_mesh(ob.data)
    assert ob.data.vertices[6].co.z != 5.0  # the mesh itself has not seen it yet
    assert bridge.mesh.read_mesh(ob).V[6, 2] == 5.0
    bpy.ops.object.mode_set(mode='OBJECT')


def test_write_vertices_round_trip(bridge):
    ob = bridge.mesh.new_mesh_object("W", V, POLYGONS)
    W = V * 2 + 1
    bridge.mesh.write_vertices(ob.data, W)
    assert np.array_equal(bridge.mesh.read_vertices(ob), W.astype(np.float32))
    with pytest.raises(ValueError, match="has 9 vertices"):
        bridge.mesh.write_vertices(ob.data, W[:4])


def test_vertices_in_space_of(bridge):
    a = bridge.mesh.new_mesh_object("A", V, POLYGONS)
    b = bridge.mesh.new_mesh_object("B", V, POLYGONS)
    a.location, a.rotation_euler, a.scale = (1, 2, 3), (0.3, -0.2, 1.1), (2, 1, 0.5)
    b.location, b.rotation_euler, b.scale = (-1, 0, 4), (0.0, 0.5, -0.4), (1, 3, 1)
    bpy.context.view_layer.update()
    got = bridge.mesh.vertices_in_space_of(a, b)
    inverse = b.matrix_world.inverted()
    expected = np.array([inverse @ (a.matrix_world @ v.co) for v in a.data.vertices])
    assert np.allclose(got, expected, atol=1e-5)
    # An object seen from itself is its own local vertices.
    assert np.allclose(bridge.mesh.vertices_in_space_of(a, a), bridge.mesh.read_vertices(a),
                       atol=1e-6)


def test_not_a_mesh(bridge):
    empty = bpy.data.objects.new("Nothing", None)
    with pytest.raises(TypeError, match="'Nothing' is a empty object, not a mesh object"):
        bridge.mesh.read_mesh(empty)


def test_shape_keys_round_trip(bridge):
    ob = bridge.mesh.new_mesh_object("Keys", V, POLYGONS)
    rng = np.random.default_rng(1)
    K = V + rng.normal(size=V.shape)
    basis = bridge.keys.ensure_basis(ob)
    assert bridge.keys.ensure_basis(ob) == basis  # made once
    block = bridge.keys.write_key(ob, "Up", K)
    assert block.value == 0.0 and block.relative_key == basis
    assert np.array_equal(bridge.keys.read_key(ob, "Up"), K.astype(np.float32))
    assert np.array_equal(bridge.keys.read_key(ob, "Basis"), V.astype(np.float32))
    assert np.array_equal(np.array([d.co for d in block.data]), K.astype(np.float32))
    block.value = 0.7
    bridge.keys.write_key(ob, "Up", 2 * K)  # overwriting keeps the value
    assert block.value == pytest.approx(0.7)
    assert np.array_equal(bridge.keys.read_key(ob, "Up"), (2 * K).astype(np.float32))
    other = bridge.keys.write_key(ob, "Other", K, relative_key=block)
    assert other.relative_key == block
    with pytest.raises(KeyError, match="'Keys' has no shape key 'Down'"):
        bridge.keys.read_key(ob, "Down")


def test_a_key_named_like_the_basis_never_replaces_the_rest(bridge):
    """An object with no keys gets a Basis called "Basis": a key of that name
    written then was the rest shape itself (the wrap onto an object called
    "Basis" replaced the template's rest with the dog)."""
    ob = bridge.mesh.new_mesh_object("Keys", V, POLYGONS)
    assert bridge.keys.basis_name(ob) == "Basis"
    with pytest.raises(ValueError, match="'Keys': 'Basis' is its Basis, the rest shape"):
        bridge.keys.write_key(ob, "Basis", V + 1)
    assert ob.data.shape_keys is None
    bridge.keys.ensure_basis(ob).name = "Rest"
    assert bridge.keys.basis_name(ob) == "Rest"
    with pytest.raises(ValueError, match="'Rest' is its Basis"):
        bridge.keys.write_key(ob, "Rest", V + 1)
    bridge.keys.write_key(ob, "Basis", V + 1)            # an ordinary key now
    assert np.array_equal(bridge.keys.read_key(ob, "Rest"), V.astype(np.float32))
    bridge.keys.write_key(ob, "Rest", V + 2, basis=True)  # asked for
    assert np.array_equal(bridge.keys.read_key(ob, "Rest"), (V + 2).astype(np.float32))


def test_remove_keys_by_predicate_keeps_basis_and_drops_drivers(bridge):
    ob = bridge.mesh.new_mesh_object("Keys", V, POLYGONS)
    for name in ("x:a", "x:b", "keep"):
        bridge.keys.write_key(ob, name, V + 1)
    ob.data.shape_keys.key_blocks["x:a"].driver_add("value")
    ob.data.shape_keys.key_blocks["keep"].driver_add("value")
    removed = bridge.keys.remove_keys(ob, lambda n: n.startswith("x:") or n == "Basis")
    assert removed == ["x:a", "x:b"]
    assert bridge.keys.key_names(ob) == ["Basis", "keep"]
    assert [fc.data_path for fc in ob.data.shape_keys.animation_data.drivers] == [
        'key_blocks["keep"].value']


def test_vertex_groups_round_trip(bridge):
    ob = bridge.mesh.new_mesh_object("Groups", V, POLYGONS)
    w = np.array([0, 0.25, 0.5, 1, 0, 0.125, 0.3, 1, 0.9])
    other = np.linspace(1, 0, len(V))
    bridge.groups.write_weights(ob, "other", other)  # overlapping groups
    bridge.groups.write_weights(ob, "part.a", w)
    assert np.array_equal(bridge.groups.read_weights(ob, "part.a"), w.astype(np.float32))
    assert np.array_equal(bridge.groups.read_weights(ob, "other"), other.astype(np.float32))
    assert [g.group for g in ob.data.vertices[0].groups] == [ob.vertex_groups["other"].index]
    bridge.groups.write_weights(ob, "part.a", 1 - w)  # rewrite replaces all
    assert np.array_equal(bridge.groups.read_weights(ob, "part.a"), (1 - w).astype(np.float32))
    with pytest.raises(KeyError, match="'Groups' has no vertex group 'part.b'"):
        bridge.groups.read_weights(ob, "part.b")
    with pytest.raises(ValueError, match="has 9 vertices"):
        bridge.groups.write_weights(ob, "part.a", w[:3])


def test_select_vertices_is_the_edit_mode_selection(bridge):
    ob = bridge.mesh.new_mesh_object("Mixed", V, POLYGONS)   # made with everything selected
    bpy.context.view_layer.objects.active = ob
    mask = np.zeros(len(V), dtype=bool)
    mask[[0, 1, 2, 3]] = True                                  # closes the first quad only
    bridge.groups.select_vertices(ob, mask)
    assert ob.mode == 'EDIT'
    bm = bmesh.from_edit_mesh(ob.data)
    assert [f.select for f in bm.faces] == [True, False, False, False]
    bpy.ops.object.mode_set(mode='OBJECT')
    assert bridge.groups.selected_vertices(ob).tolist() == [0, 1, 2, 3]


def test_compat_fcurves_of_a_custom_property(bridge):
    ob = bridge.mesh.new_mesh_object("Anim", V, POLYGONS)
    assert bridge.compat.action_fcurves(ob) == []
    ob["dm_a"], ob["dm_b"] = 0.0, 0.0
    for frame in (1, 10):
        ob.keyframe_insert('["dm_a"]', frame=frame)
    ob.keyframe_insert('["dm_b"]', frame=1)
    curves = bridge.compat.action_fcurves(ob)
    assert sorted(fc.data_path for fc in curves) == ['["dm_a"]', '["dm_b"]']
    assert len([fc for fc in curves if fc.data_path == '["dm_a"]'][0].keyframe_points) == 2
    assert bridge.compat.rename_fcurves(ob, '["dm_b"]', '["dm_c"]') == 1
    assert bridge.compat.remove_fcurves(ob, '["dm_a"]') == 1
    assert [fc.data_path for fc in bridge.compat.action_fcurves(ob)] == ['["dm_c"]']


def test_decimated_remeshes_and_leaves_nothing_behind(ext):
    import numpy as np

    from dmtest import uv_sphere
    from deformation_morph.bridge.mesh import decimated

    V, F = uv_sphere(24, 16)
    before = (len(bpy.data.objects), len(bpy.data.meshes))
    Vd, Fd = decimated(V, F, 0.5)
    assert 0.4 * len(F) <= len(Fd) <= 0.6 * len(F)
    assert Fd.dtype == np.int64 and Fd.max() < len(Vd)
    assert np.allclose(np.linalg.norm(Vd, axis=1), 1.0, atol=0.1)
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == before
