# SPDX-License-Identifier: GPL-3.0-or-later
"""The exact shape-key rig: each slider's key plays the least-squares morph."""

import bpy
import numpy as np
import pytest

from deformation_morph.bridge.mesh import evaluated_vertices
from deformation_morph.core import blend
from deformation_morph.core import morph as core_morph

def made_sphere(name="Template"):
    """A UV sphere (quads and pole triangles), (n, 3) vertices, and triangles."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=24, ring_count=12, radius=1.0)
    ob = bpy.context.object
    ob.name = name
    return ob


def bent(V, a=0.3, b=0.4):
    """A smooth non-rigid deformation: bend, taper and bulge."""
    x, y, z = V.T
    return np.stack([x * (1 + a * z) + 0.2 * z ** 2,
                     y * (1 - 0.5 * a * z) + b * x * y,
                     1.3 * z + 0.25 * np.sin(2 * x)], axis=1)


def modules(ext):
    return ext.bridge.mesh, ext.bridge.shape_keys, ext.services.rig, ext.services.sliders


def set_value(ob, prop, value):
    """What dragging the slider does: set the custom property and tag the
    object (a plain Python assignment to an ID property tags nothing)."""
    ob[prop] = value
    ob.update_tag()


def relative_error(X, Y, remove_translation=False):
    if remove_translation:
        X, Y = X - X.mean(axis=0), Y - Y.mean(axis=0)
    diag = np.linalg.norm(Y.max(axis=0) - Y.min(axis=0))
    return np.abs(X - Y).max() / diag


@pytest.fixture
def rigged(ext):
    """A template sphere with two user model keys, 'Bent' and 'Twist'."""
    mesh_io, keys, rig, sliders = modules(ext)
    ob = made_sphere()
    data = mesh_io.read_mesh(ob)
    V = data.V
    keys.ensure_basis(ob)
    keys.write_key(ob, "Bent", bent(V))
    keys.write_key(ob, "Twist", bent(V, a=-0.2, b=-0.5) @ np.array(
        [[0.9, -0.3, 0], [0.3, 0.9, 0], [0, 0, 1.1]]).T)
    return ob, data


def models_of(ext, ob, *names):
    _, keys, _, _ = modules(ext)
    return np.stack([keys.read_key(ob, n) for n in names])


def test_slider_at_one_reproduces_the_model(ext, rigged):
    ob, data = rigged
    _, keys, rig, sliders = modules(ext)
    sliders.add_slider(ob, model_key="Bent")
    result = rig.build_rig(ob)
    assert result.keys == ["dmorph:Bent"]
    set_value(ob, "dm_Bent", 1.0)
    X = evaluated_vertices(ob)
    M = keys.read_key(ob, "Bent")
    assert relative_error(X, M, remove_translation=True) < 1e-6


def test_half_way_equals_an_independent_solve(ext, rigged):
    ob, data = rigged
    _, keys, rig, sliders = modules(ext)
    sliders.add_slider(ob, model_key="Bent")
    bpy.ops.dmorph.rig_build()
    set_value(ob, "dm_Bent", 0.5)
    X = evaluated_vertices(ob)
    expected = core_morph.morph(data.V, data.F, models_of(ext, ob, "Bent"), [0.5])
    assert relative_error(X, expected) < 1e-6
    assert relative_error(expected, data.V) > 1e-2  # the slider did move the mesh
    # With normal frames every model edge is reproduced exactly, so a global
    # weight blends edges linearly and the solve returns the linear vertex
    # blend; the PART, AXIS and SMOOTH tests are where eq. 2-3 differ from it.
    linear = 0.5 * (data.V + keys.read_key(ob, "Bent"))
    assert relative_error(linear, expected) < 1e-6


def test_two_sliders_at_once(ext, rigged):
    ob, data = rigged
    _, keys, rig, sliders = modules(ext)
    sliders.add_slider(ob, model_key="Bent")
    sliders.add_slider(ob, model_key="Twist")
    bpy.ops.dmorph.rig_build()
    sliders.set_slider_value(ob, "Bent", 0.3)
    sliders.set_slider_value(ob, "Twist", 0.6)
    assert (ob["dm_Bent"], ob["dm_Twist"]) == (0.3, 0.6)
    X = evaluated_vertices(ob)
    expected = core_morph.morph(data.V, data.F, models_of(ext, ob, "Bent", "Twist"), [0.3, 0.6])
    assert relative_error(X, expected) < 1e-6


def test_part_slider_equals_morph_with_the_same_face_weights(ext, rigged):
    ob, data = rigged
    _, keys, rig, sliders = modules(ext)
    w = np.clip(data.V[:, 0] + 0.5, 0, 1)  # a soft-edged part: the +x side
    group = ob.vertex_groups.new(name="part.side")
    for value in np.unique(w.astype(np.float32)):
        group.add(np.flatnonzero(w.astype(np.float32) == value).tolist(), float(value), 'REPLACE')
    slider = sliders.add_slider(ob, model_key="Bent")
    slider.field, slider.part = 'PART', "part.side"
    bpy.ops.dmorph.rig_build()
    set_value(ob, "dm_Bent", 0.8)
    X = evaluated_vertices(ob)
    W = 0.8 * blend.omega_from_vertex_weights(data.F, w.astype(np.float32))
    expected = core_morph.morph(data.V, data.F, models_of(ext, ob, "Bent"), W[None])
    assert relative_error(X, expected) < 1e-6
    whole = core_morph.morph(data.V, data.F, models_of(ext, ob, "Bent"), [0.8])
    assert relative_error(whole, expected) > 1e-3


def test_axis_slider_equals_morph_with_the_ramp(ext, rigged):
    ob, data = rigged
    _, keys, rig, sliders = modules(ext)
    slider = sliders.add_slider(ob, model_key="Twist")
    slider.field, slider.axis, slider.ramp_low, slider.ramp_high = 'AXIS', 'Z', 0.3, 0.7
    bpy.ops.dmorph.rig_build()
    set_value(ob, "dm_Twist", 1.0)
    X = evaluated_vertices(ob)
    W = blend.omega_axis_ramp(data.V, data.F, "Z", 0.3, 0.7)
    assert 0 < W.mean() < 1
    expected = core_morph.morph(data.V, data.F, models_of(ext, ob, "Twist"), W[None])
    assert relative_error(X, expected) < 1e-6


def test_object_model_is_read_in_the_templates_frame(ext, rigged):
    ob, data = rigged
    mesh_io, keys, rig, sliders = modules(ext)
    M = bent(data.V)
    # The template and the model sit in different places; the model's local
    # vertices are chosen so that, seen from the template, it is M.
    ob.location, ob.rotation_euler = (1.0, -2.0, 0.5), (0.2, 0.0, 0.4)
    polygons = [data.loop_vertices[s:s + t] for s, t in zip(data.loop_starts, data.loop_totals)]
    model = mesh_io.new_mesh_object("Model", M, polygons)
    model.location, model.rotation_euler, model.scale = (4.0, 1.0, 0.0), (0.0, 0.7, 0.1), (2, 2, 2)
    bpy.context.view_layer.update()
    to_model = np.linalg.inv(np.array(model.matrix_world)) @ np.array(ob.matrix_world)
    local = M @ to_model[:3, :3].T + to_model[:3, 3]
    mesh_io.write_vertices(model.data, local)
    sliders.add_slider(ob, model_object=model)
    bpy.ops.dmorph.rig_build()
    set_value(ob, "dm_Model", 0.5)
    X = evaluated_vertices(ob)
    expected = core_morph.morph(data.V, data.F, M[None], [0.5])
    assert relative_error(X, expected) < 1e-6
    assert "viewport shows" not in ob.dmorph.status

    # A modifier that moves the model's vertices: the rig still reads its
    # mesh (the same keys), and says the viewport shows another shape.
    model.modifiers.new("Bend it", 'SIMPLE_DEFORM')
    assert bpy.ops.dmorph.rig_build() == {'FINISHED'}
    set_value(ob, "dm_Model", 0.5)
    assert relative_error(evaluated_vertices(ob), expected) < 1e-6
    result = rig.build_rig(ob)
    assert any("slider 'Model' of 'Template': the viewport shows model 'Model' changed by "
               "its modifier 'Bend it'; the rig reads its mesh without them" in w
               for w in result.warnings), result.warnings


def test_extrapolation_beyond_the_model(ext, rigged):
    ob, data = rigged
    _, keys, rig, sliders = modules(ext)
    slider = sliders.add_slider(ob, model_key="Bent")
    slider.minimum, slider.maximum = -1.0, 2.0
    bpy.ops.dmorph.rig_build()
    block = ob.data.shape_keys.key_blocks["dmorph:Bent"]
    assert (block.slider_min, block.slider_max) == (-1.0, 2.0)
    ui = ob.id_properties_ui("dm_Bent").as_dict()
    assert (ui["min"], ui["max"]) == (-1.0, 2.0)
    for value in (2.0, -1.0):
        set_value(ob, "dm_Bent", value)
        X = evaluated_vertices(ob)
        expected = core_morph.morph(data.V, data.F, models_of(ext, ob, "Bent"), [value])
        assert relative_error(X, expected) < 1e-6


def test_smooth_method_uses_eq1(ext, rigged):
    ob, data = rigged
    _, keys, rig, sliders = modules(ext)
    sliders.add_slider(ob, model_key="Bent")
    ob.dmorph.method, ob.dmorph.w_s = 'SMOOTH', 0.5
    bpy.ops.dmorph.rig_build()
    set_value(ob, "dm_Bent", 1.0)
    X = evaluated_vertices(ob)
    M = models_of(ext, ob, "Bent")
    expected = core_morph.morph(data.V, data.F, M, [1.0], method="smooth", w_s=0.5)
    assert relative_error(X, expected) < 1e-6
    normal = core_morph.morph(data.V, data.F, M, [1.0])
    assert relative_error(normal, expected) > 1e-6


def test_driver_needs_no_python(ext, rigged):
    ob, _ = rigged
    _, _, rig, sliders = modules(ext)
    sliders.add_slider(ob, model_key="Bent")
    bpy.ops.dmorph.rig_build()
    drivers = ob.data.shape_keys.animation_data.drivers
    assert [fc.data_path for fc in drivers] == ['key_blocks["dmorph:Bent"].value']
    driver = drivers[0].driver
    assert driver.type == 'AVERAGE' and driver.is_valid
    (var,) = driver.variables
    assert var.type == 'SINGLE_PROP'
    assert var.targets[0].id == ob and var.targets[0].data_path == '["dm_Bent"]'
    # A property, not bpy.props: reachable with the extension absent.
    assert "dm_Bent" in ob.keys()


def key_snapshot(ob):
    out = {}
    for kb in ob.data.shape_keys.key_blocks:
        co = np.empty(3 * len(kb.data), dtype=np.float32)
        kb.points.foreach_get("co", co)
        out[kb.name] = (co, kb.relative_key.name, kb.value, kb.slider_min, kb.slider_max)
    return out


def test_rebuild_replaces_only_the_rigs_keys(ext, rigged):
    ob, data = rigged
    _, keys, rig, sliders = modules(ext)
    sliders.add_slider(ob, model_key="Bent")
    sliders.add_slider(ob, model_key="Twist")
    ob.data.shape_keys.key_blocks["Twist"].value = 0.25  # a user setting that must survive
    bpy.ops.dmorph.rig_build()
    before = key_snapshot(ob)
    vertices_before = data.V.copy()

    # Change the first slider's field, drop the second, rebuild.
    ob.dmorph.sliders[0].field = 'AXIS'
    sliders.remove_slider(ob, 1)
    bpy.ops.dmorph.rig_build()
    after = key_snapshot(ob)
    assert list(after) == ["Basis", "Bent", "Twist", "dmorph:Bent"]
    for name in ("Basis", "Bent", "Twist"):
        co0, *rest0 = before[name]
        co1, *rest1 = after[name]
        assert co0.tobytes() == co1.tobytes() and rest0 == rest1, name
    assert after["dmorph:Bent"][0].tobytes() != before["dmorph:Bent"][0].tobytes()
    assert np.array_equal(modules(ext)[0].read_vertices(ob), vertices_before)
    assert "dm_Twist" not in ob.keys()
    assert [fc.data_path for fc in ob.data.shape_keys.animation_data.drivers] == [
        'key_blocks["dmorph:Bent"].value']

    bpy.ops.dmorph.rig_clear()
    cleared = key_snapshot(ob)
    assert list(cleared) == ["Basis", "Bent", "Twist"]
    assert len(ob.data.shape_keys.animation_data.drivers) == 0
    for name in cleared:
        assert cleared[name][0].tobytes() == before[name][0].tobytes()


def test_template_without_shape_keys_gets_a_basis(ext):
    mesh_io, keys, rig, sliders = modules(ext)
    ob = made_sphere()
    V = mesh_io.read_vertices(ob)
    polygons = [list(p.vertices) for p in ob.data.polygons]
    model = mesh_io.new_mesh_object("Bulge", bent(V), polygons)
    sliders.add_slider(ob, model_object=model)
    bpy.ops.dmorph.rig_build()
    assert keys.key_names(ob) == ["Basis", "dmorph:Bulge"]
    assert np.array_equal(keys.read_key(ob, "Basis"), V)
    set_value(ob, "dm_Bulge", 1.0)
    assert relative_error(evaluated_vertices(ob), bent(V), remove_translation=True) < 1e-6


def test_slider_operators_and_renaming(ext, rigged):
    ob, _ = rigged
    ob.active_shape_key_index = list(ob.data.shape_keys.key_blocks.keys()).index("Twist")
    bpy.ops.dmorph.slider_add()
    bpy.ops.dmorph.slider_add()
    names = [s.name for s in ob.dmorph.sliders]
    assert names == ["Twist", "Twist.001"]
    assert ob.dmorph.sliders[0].model_key == "Twist"
    assert {"dm_Twist", "dm_Twist.001"} <= set(ob.keys())
    bpy.ops.dmorph.slider_remove()  # the active one, the last added
    assert [s.name for s in ob.dmorph.sliders] == ["Twist"]
    assert "dm_Twist.001" not in ob.keys()

    bpy.ops.dmorph.rig_build()
    set_value(ob, "dm_Twist", 0.4)
    ob.keyframe_insert('["dm_Twist"]', frame=1)
    ob.dmorph.sliders[0].name = 'Twist "2"'  # quotes would break data paths
    slider = ob.dmorph.sliders[0]
    assert slider.name == "Twist '2'"
    assert slider.prop_name == "dm_Twist '2'" and ob["dm_Twist '2'"] == pytest.approx(0.4)
    assert "dm_Twist" not in ob.keys()
    block = ob.data.shape_keys.key_blocks["dmorph:Twist '2'"]
    bpy.context.view_layer.update()
    assert block.value == pytest.approx(0.4)
    compat = ext.bridge.compat
    assert [fc.data_path for fc in compat.action_fcurves(ob)] == ['["dm_Twist \'2\'"]']
    for name in ("slider_add", "slider_remove", "rig_build", "rig_clear"):
        cls = getattr(bpy.types, f"DMORPH_OT_{name}")
        assert {'REGISTER', 'UNDO'} <= cls.bl_options


def test_panel_and_list_are_registered(ext):
    assert bpy.types.VIEW3D_PT_dmorph.is_registered
    assert bpy.types.VIEW3D_PT_dmorph.bl_category == "Morph"
    assert bpy.types.DMORPH_UL_sliders.is_registered


def test_panel_names_only_existing_properties_and_operators(ext):
    # Panels cannot be drawn headless; this at least catches a misspelt
    # property or operator, which Blender would only show as a drawing error.
    import pathlib
    import re

    source = (pathlib.Path(ext.__file__).parent / "panels" / "morph.py").read_text()
    properties = ext.properties
    known = {p.identifier for cls in properties.classes for p in cls.bl_rna.properties}
    used = set(re.findall(r'\.prop(?:_search)?\((?:slider|settings|item), "(\w+)"', source))
    used |= set(re.findall(r'template_list\([^)]*settings, "(\w+)"', source))
    assert len(used) >= 12 and used <= known, used - known
    for idname in re.findall(r'\.operator\("(dmorph\.\w+)"', source):
        category, name = idname.split(".")
        assert getattr(getattr(bpy.ops, category), name).poll is not None
        assert hasattr(bpy.types, f"DMORPH_OT_{name}"), idname


def test_build_from_edit_mode_keeps_the_rig(ext, rigged):
    ob, data = rigged
    _, keys, rig, sliders = modules(ext)
    sliders.add_slider(ob, model_key="Bent")
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode='EDIT')
    with pytest.raises(rig.RigError, match="'Template' is in Edit Mode"):
        rig.build_rig(ob)  # the plain function refuses; the operator handles it
    assert bpy.ops.dmorph.rig_build() == {'FINISHED'}
    assert ob.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')  # leaving Edit Mode must not drop the key
    assert "dmorph:Bent" in keys.key_names(ob)
    set_value(ob, "dm_Bent", 1.0)
    M = keys.read_key(ob, "Bent")
    assert relative_error(evaluated_vertices(ob), M, remove_translation=True) < 1e-6


def test_remove_slider_in_edit_mode_is_refused(ext, rigged):
    """Removed under Edit Mode, the slider's rig key came back when Edit Mode
    was left (the edited mesh's keys are written back), with no slider, value
    or driver left to play it."""
    ob, _ = rigged
    _, keys, rig, sliders = modules(ext)
    sliders.add_slider(ob, model_key="Bent")
    assert bpy.ops.dmorph.rig_build() == {'FINISHED'}
    names = keys.key_names(ob)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode='EDIT')
    with pytest.raises(RuntimeError, match="'Template' is in Edit Mode: leave it to remove a "
                                           "slider"):
        bpy.ops.dmorph.slider_remove()
    bpy.ops.object.mode_set(mode='OBJECT')
    assert keys.key_names(ob) == names and [s.name for s in ob.dmorph.sliders] == ["Bent"]
    assert "dm_Bent" in ob.keys()
    assert bpy.ops.dmorph.slider_remove() == {'FINISHED'}
    assert "dmorph:Bent" not in keys.key_names(ob) and not ob.dmorph.sliders


def test_names_stay_unique_and_limits_follow(ext, rigged):
    ob, _ = rigged
    _, keys, rig, sliders = modules(ext)
    a = sliders.add_slider(ob, model_key="Bent")
    b = sliders.add_slider(ob, model_key="Twist")
    b.name = "Bent"  # taken: gets a suffix, and the property follows
    assert b.name == "Bent.001" and b.prop_name == "dm_Bent.001"
    assert {"dm_Bent", "dm_Bent.001"} <= set(ob.keys()) and "dm_Twist" not in ob.keys()
    bpy.ops.dmorph.rig_build()
    a.minimum, a.maximum = -0.5, 1.5
    block = ob.data.shape_keys.key_blocks["dmorph:Bent"]
    assert (block.slider_min, block.slider_max) == (-0.5, 1.5)
    ui = ob.id_properties_ui("dm_Bent").as_dict()
    assert (ui["min"], ui["max"], ui["soft_min"], ui["soft_max"]) == (-0.5, 1.5, -0.5, 1.5)
    # Removing a slider takes its value, keyframes and key with it.
    ob["dm_Bent.001"] = 0.5
    ob.keyframe_insert('["dm_Bent.001"]', frame=3)
    ob.keyframe_insert('["dm_Bent"]', frame=3)
    sliders.remove_slider(ob, 1)
    compat = ext.bridge.compat
    assert [fc.data_path for fc in compat.action_fcurves(ob)] == ['["dm_Bent"]']
    assert "dm_Bent.001" not in ob.keys()
    assert keys.key_names(ob) == ["Basis", "Bent", "Twist", "dmorph:Bent"]
