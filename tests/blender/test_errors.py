# SPDX-License-Identifier: GPL-3.0-or-later
"""Every bad input to Build Rig: a clear error naming the object, and an
object left exactly as it was."""

import bpy
import numpy as np
import pytest


def grid(ext, name, nx=5, ny=4, z=None):
    """A quad grid mesh object with (nx*ny) vertices."""
    x, y = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny))
    V = np.stack([x.ravel(), y.ravel(), np.zeros(x.size) if z is None else z], axis=1)
    quads = [[j * nx + i, j * nx + i + 1, (j + 1) * nx + i + 1, (j + 1) * nx + i]
             for j in range(ny - 1) for i in range(nx - 1)]
    return ext.bridge.mesh.new_mesh_object(name, V, quads)


def bumped(V):
    return V + np.stack([0 * V[:, 0], 0.1 * V[:, 0], 0.3 * np.sin(3 * V[:, 0] + V[:, 1])], axis=1)


def state(ob):
    """Everything a failed build must leave alone."""
    me = ob.data
    co = np.empty(3 * len(me.vertices), dtype=np.float32)
    me.vertices.foreach_get("co", co)
    keys = {}
    if me.shape_keys is not None:
        for kb in me.shape_keys.key_blocks:
            k = np.empty(3 * len(kb.data), dtype=np.float32)
            kb.points.foreach_get("co", k)
            keys[kb.name] = k.tobytes()
    drivers = ([fc.data_path for fc in me.shape_keys.animation_data.drivers]
               if me.shape_keys is not None and me.shape_keys.animation_data else [])
    # The slider values; ob.keys() also lists the bpy.props group in 4.2.
    values = sorted((k, ob[k]) for k in ob.keys() if k.startswith("dm_"))
    return co.tobytes(), keys, drivers, values


def template_with_rig(ext, name="Horse"):
    """A template with a user key and an already built rig (so a failed
    rebuild has something to destroy)."""
    ob = grid(ext, name)
    ext.bridge.shape_keys.ensure_basis(ob)
    ext.bridge.shape_keys.write_key(ob, "Gallop", bumped(ext.bridge.mesh.read_vertices(ob)))
    ext.services.sliders.add_slider(ob, model_key="Gallop")
    ext.services.rig.build_rig(ob)
    return ob


def fails_cleanly(ext, ob, match):
    """Build Rig through the operator and the plain function: both fail with
    the message and change nothing."""
    before = state(ob)
    bpy.context.view_layer.objects.active = ob
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.dmorph.rig_build()
    assert ob.dmorph.status.startswith("Error")
    with pytest.raises(ext.services.rig.RigError, match=match):
        ext.services.rig.build_rig(ob)
    assert state(ob) == before


def test_model_object_with_another_vertex_count(ext):
    ob = template_with_rig(ext)
    cat = grid(ext, "Cat", nx=4)
    slider = ext.services.sliders.add_slider(ob, model_object=cat)
    before = state(ob)
    # The new slider's value property exists already; the keys must not change.
    fails_cleanly(ext, ob, "'Cat' has 16 vertices, the template 'Horse' has 20")
    assert state(ob) == before and slider.name == "Cat"


def test_missing_shape_key(ext):
    ob = template_with_rig(ext)
    slider = ext.services.sliders.add_slider(ob, model_key="Trot")
    assert slider.model_key == "Trot"
    fails_cleanly(ext, ob, "'Horse' has no shape key 'Trot'")


def test_no_model_chosen(ext):
    ob = template_with_rig(ext)
    ext.services.sliders.add_slider(ob, name="Empty")
    fails_cleanly(ext, ob, "slider 'Empty' of 'Horse': no model shape key chosen")


def test_rig_key_as_model(ext):
    ob = template_with_rig(ext)
    ext.services.sliders.add_slider(ob, name="Loop", model_key="dmorph:Gallop")
    fails_cleanly(ext, ob, "is one of the rig's own keys")


def test_missing_vertex_group(ext):
    ob = template_with_rig(ext)
    slider = ob.dmorph.sliders[0]
    slider.field, slider.part = 'PART', "part.head"
    fails_cleanly(ext, ob, "'Horse' has no vertex group 'part.head'")


def test_non_finite_model_key(ext):
    ob = template_with_rig(ext)
    V = ext.bridge.mesh.read_vertices(ob)
    V[3] = np.nan
    ext.bridge.shape_keys.write_key(ob, "Broken", V)
    ext.services.sliders.add_slider(ob, model_key="Broken")
    fails_cleanly(ext, ob, r"shape key 'Broken' has 1 vertices with NaN or infinite")


def test_non_finite_model_object(ext):
    ob = template_with_rig(ext)
    model = grid(ext, "Bad")
    V = ext.bridge.mesh.read_vertices(model)
    V[0, 2] = np.inf
    ext.bridge.mesh.write_vertices(model.data, V)
    ext.services.sliders.add_slider(ob, model_object=model)
    fails_cleanly(ext, ob, "model 'Bad' has 1 vertices with NaN or infinite")


def test_non_finite_template(ext):
    ob = grid(ext, "Horse")
    V = ext.bridge.mesh.read_vertices(ob)
    ext.bridge.shape_keys.ensure_basis(ob)
    ext.bridge.shape_keys.write_key(ob, "Gallop", bumped(V))
    V[5] = np.nan
    ext.bridge.mesh.write_vertices(ob.data, V)
    ext.bridge.shape_keys.write_key(ob, "Basis", V, basis=True)
    ext.services.sliders.add_slider(ob, model_key="Gallop")
    fails_cleanly(ext, ob, r"template 'Horse': 1 vertices have NaN or infinite coordinates")


def test_empty_template(ext):
    ob = ext.bridge.mesh.new_mesh_object("Horse", np.zeros((0, 3)), [])
    ext.services.sliders.add_slider(ob, name="S")
    fails_cleanly(ext, ob, "template 'Horse' has no vertices")


def test_template_without_faces(ext):
    ob = ext.bridge.mesh.new_mesh_object("Horse", np.random.default_rng(0).random((5, 3)), [])
    ext.services.sliders.add_slider(ob, name="S")
    fails_cleanly(ext, ob, "template 'Horse' has no faces")


def test_no_sliders(ext):
    ob = grid(ext, "Horse")
    fails_cleanly(ext, ob, "'Horse' has no sliders")


def test_limits_in_the_wrong_order(ext):
    ob = template_with_rig(ext)
    slider = ob.dmorph.sliders[0]
    slider.minimum, slider.maximum = 1.0, 1.0
    with pytest.raises(ext.services.rig.RigError, match="minimum 1 is not below maximum 1"):
        ext.services.rig.build_rig(ob)


def test_template_not_a_mesh(ext):
    empty = bpy.data.objects.new("Horse", None)
    bpy.context.scene.collection.objects.link(empty)
    with pytest.raises(ext.services.rig.RigError, match="'Horse' is a empty object, the template must be"):
        ext.services.rig.build_rig(empty)
    bpy.context.view_layer.objects.active = empty
    assert not bpy.ops.dmorph.rig_build.poll()


def test_degenerate_triangles_warn_but_build(ext, capfd):
    ob = grid(ext, "Horse")
    V = ext.bridge.mesh.read_vertices(ob)
    V[6] = V[7]  # collapses an edge: two triangles of zero area
    ext.bridge.mesh.write_vertices(ob.data, V)
    ext.bridge.shape_keys.ensure_basis(ob)
    ext.bridge.shape_keys.write_key(ob, "Gallop", bumped(V))
    ext.services.sliders.add_slider(ob, model_key="Gallop")
    result = ext.services.rig.build_rig(ob)
    assert any("degenerate" in w and "'Horse'" in w for w in result.warnings)
    assert result.keys == ["dmorph:Gallop"]
    assert np.isfinite(ext.bridge.shape_keys.read_key(ob, "dmorph:Gallop")).all()
    bpy.context.view_layer.objects.active = ob
    assert bpy.ops.dmorph.rig_build() == {'FINISHED'}
    assert "Warning: template 'Horse'" in capfd.readouterr().out
    assert "warning" in ob.dmorph.status


def test_template_vertices_are_never_written(ext):
    ob = template_with_rig(ext)
    before = ext.bridge.mesh.read_vertices(ob).tobytes()
    ob.dmorph.sliders[0].field = 'AXIS'
    ext.services.rig.build_rig(ob)
    ext.services.rig.clear_rig(ob)
    assert ext.bridge.mesh.read_vertices(ob).tobytes() == before


def test_absolute_shape_keys(ext):
    """Relative off: the keys play as one sequence by the Key's Evaluation
    Time, never by their values, so the rig's keys and drivers were written,
    Build Rig reported success, and no slider moved the mesh."""
    ob = template_with_rig(ext)
    ob.data.shape_keys.use_relative = False
    fails_cleanly(ext, ob, r"the template 'Horse': its shape keys are absolute \(Relative is "
                           r"off in its Shape Keys panel\)")
