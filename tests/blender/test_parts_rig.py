# SPDX-License-Identifier: GPL-3.0-or-later
"""The parts rig in Blender: part and conjunction groups from the selection,
ramps, pose-separated / per-triangle / size / merge sliders played by
in-between shape keys, interpenetration refinement on the samples, and a
saved file that plays without the extension."""

import importlib

import bpy
from dmtest import RecordingLayout, assert_plays_without_extension, bend, key_values, tube
import numpy as np
import pytest

from deformation_morph.bridge.mesh import evaluated_vertices
from deformation_morph.bridge.vertex_groups import select_vertices
from deformation_morph.core import collide, mesh, parts, primitives, regions
from deformation_morph.core.deformation import matrices_to_models


# ---------------------------------------------------------------- made meshes

def bent_tube(ext, degrees=120.0, z0=1.4, rho=0.4):
    """A tube object 'Arm' with its end turned by ``degrees`` as shape key
    'Bent'; masks of the base, the end and the joint between."""
    V, F = tube(n_around=16, n_along=41)
    M = bend(V, z0, rho, np.radians(degrees))
    ob = ext.bridge.mesh.new_mesh_object("Arm", V, F)
    ext.bridge.shape_keys.ensure_basis(ob)
    ext.bridge.shape_keys.write_key(ob, "Bent", M)
    z = V[:, 2]
    base = z < z0 - 1e-9
    end = z > z0 + rho * np.radians(degrees) + 1e-9
    return ob, V, F, M, base, end, ~base & ~end


def select(ob, mask):
    """Select the vertices in ``mask`` in Edit Mode, as a user would."""
    bpy.context.view_layer.objects.active = ob
    select_vertices(ob, mask)


def paint(ob, kind, name, mask):
    """part.<name> / blend.<name> from the selection through the operator."""
    select(ob, mask)
    assert bpy.ops.dmorph.group_from_selection(kind=kind, name=name) == {'FINISHED'}
    bpy.ops.object.mode_set(mode='OBJECT')


def paint_tube(ob, base, end, joint):
    paint(ob, 'PART', "base", base)
    paint(ob, 'PART', "end", end)
    paint(ob, 'BLEND', "joint", joint)


def play(ob, prop, value):
    ob[prop] = value
    ob.update_tag()
    return evaluated_vertices(ob)


def diagonal(V):
    return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))


def tube_ramps(V, F, base, end, joint, method="dijkstra"):
    names, Wv, _ = regions.conjunction_weights(V, F, {"base": base * 1.0, "end": end * 1.0},
                                               [joint], method=method)
    assert names == ["base", "end"]
    return Wv, np.stack([base, end]) * 1.0


def direct_pose(V, F, M, Wv, painted, field=None):
    """The core's pose-separated blend function, as a test would call it."""
    Q = matrices_to_models(V, M[None], F)[0]
    return parts.Morpher(V, F, M, Q=Q).blend_function(
        "pose", field=field, rotation_weights=Wv, rotation_parts=painted)


# ---------------------------------------------------------------- groups and ramps

def test_part_and_conjunction_groups_from_the_selection(ext):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    keep = ob.vertex_groups.new(name="part.base")
    # A weight painted before must survive an assignment that does not select it.
    outside = int(np.flatnonzero(~base)[0])
    keep.add([outside], 0.3, 'REPLACE')
    select(ob, base)
    assert bpy.ops.dmorph.group_from_selection(kind='PART', name="base") == {'FINISHED'}
    assert ob.mode == 'EDIT'  # the operator steps out to write and back in
    bpy.ops.object.mode_set(mode='OBJECT')
    w = ext.bridge.vertex_groups.read_weights(ob, "part.base")
    assert np.all(w[base] == 1.0)
    assert w[outside] == pytest.approx(0.3)
    assert np.count_nonzero(w) == base.sum() + 1
    # The panel's Name is the default; a prefixed name is kept as it is.
    ob.dmorph.group_name = "joint"
    select(ob, joint)
    bpy.ops.dmorph.group_from_selection(kind='BLEND')
    bpy.ops.dmorph.group_from_selection(kind='PART', name="part.end")  # wrong, then fixed:
    bpy.ops.dmorph.group_from_selection(kind='PART', name="end", action='REMOVE')
    bpy.ops.object.mode_set(mode='OBJECT')
    assert np.array_equal(ext.bridge.vertex_groups.read_weights(ob, "blend.joint") > 0, joint)
    assert not np.any(ext.bridge.vertex_groups.read_weights(ob, "part.end") > 0)
    # Object Mode uses the stored selection.
    ob.data.vertices.foreach_set("select", end)
    ext.services.parts.group_from_selection(ob, 'PART', "end")
    assert np.array_equal(ext.bridge.vertex_groups.read_weights(ob, "part.end") > 0, end)
    # Nothing selected: a clear error, nothing made.
    ob.data.vertices.foreach_set("select", np.zeros(len(V), dtype=bool))
    with pytest.raises(ext.services.parts.PartsError, match="'Arm': no vertex is selected"):
        ext.services.parts.group_from_selection(ob, 'PART', "other")
    assert ob.vertex_groups.get("part.other") is None


@pytest.mark.parametrize("method", ["DIJKSTRA", "HEAT"])
def test_ramp_groups_are_a_partition_of_unity(ext, method):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    paint_tube(ob, base, end, joint)
    ob.dmorph.geodesic = method
    bpy.context.view_layer.objects.active = ob
    assert bpy.ops.dmorph.ramps_compute() == {'FINISHED'}
    r_base = ext.bridge.vertex_groups.read_weights(ob, "ramp.base")
    r_end = ext.bridge.vertex_groups.read_weights(ob, "ramp.end")
    assert np.abs(r_base + r_end - 1.0).max() < 1e-6  # float32 weights
    assert np.all(r_base[base] == 1) and np.all(r_end[end] == 1)
    inner = joint & (r_base > 1e-6) & (r_end > 1e-6)
    assert inner.sum() >= 0.75 * joint.sum()  # all but the two rim rings
    Wv, _ = tube_ramps(V, F, base, end, joint, method.lower())
    assert np.abs(r_end - Wv[1]).max() < 1e-6
    # Along the tube the end's ramp rises with height through the joint.
    z = V[:, 2]
    order = np.argsort(z[joint])
    assert np.all(np.diff(r_end[joint][order]) >= -1e-3)


# ---------------------------------------------------------------- in-betweens

@pytest.mark.parametrize("mode", ["POSE", "TRIANGLE"])
def test_in_betweens_equal_the_direct_solve_at_every_sample(ext, mode):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    paint_tube(ob, base, end, joint)
    slider = ext.services.sliders.add_slider(ob, model_key="Bent", mode=mode)
    slider.minimum = -0.5  # extrapolation below the template, and 0 among the samples
    result = ext.services.rig.build_rig(ob)
    omegas = result.samples["Bent"]
    assert len(omegas) == 8 and omegas[0] == -0.5 and omegas[-1] == 1 and 0.0 in omegas
    # The sample at ω = 0 is the Basis: no key for it.
    zero = int(np.flatnonzero(omegas == 0)[0])
    assert result.keys == [f"dmorph:Bent@{k}" for k in range(8) if k != zero]
    if mode == "POSE":
        f = direct_pose(V, F, M, *tube_ramps(V, F, base, end, joint))
    else:
        Q = matrices_to_models(V, M[None], F)[0]
        f = parts.Morpher(V, F, M, Q=Q).blend_function("triangle")
    diag = diagonal(V)
    errors = [np.abs(play(ob, slider.prop_name, w) - f(w)).max() / diag for w in omegas]
    print(f"\n{mode.lower()} slider, tube bent 120°: largest error at the 8 samples "
          f"{max(errors):.1e} of the diagonal")
    assert max(errors) < 1e-6
    assert np.abs(f(1.0) - f(0.5)).max() > 0.1 * diag  # the samples do differ
    # Beyond the range the ends hold (constant extrapolation of the hats).
    ob[slider.prop_name] = 1.0
    assert np.abs(evaluated_beyond(ob, slider.prop_name, 1.5) - f(1.0)).max() < 1e-6 * diag


def evaluated_beyond(ob, prop, value):
    """The evaluated mesh with the property past its UI limits (a driver
    reads whatever value the property holds)."""
    ob.id_properties_ui(prop).update(max=value, soft_max=value)
    return play(ob, prop, value)


def test_in_betweens_need_no_python(ext):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    paint_tube(ob, base, end, joint)
    ext.services.sliders.add_slider(ob, model_key="Bent", mode='TRIANGLE')
    result = ext.services.rig.build_rig(ob)
    drivers = ob.data.shape_keys.animation_data.drivers
    assert sorted(fc.data_path for fc in drivers) == sorted(
        f'key_blocks["{k}"].value' for k in result.keys)
    omegas = result.samples["Bent"]
    hats = parts.hat_keyframes(omegas)
    for fc in drivers:
        k = int(fc.data_path.split("@")[1].split('"')[0])
        assert fc.driver.type == 'AVERAGE' and fc.driver.is_valid
        (var,) = fc.driver.variables
        assert var.targets[0].id == ob and var.targets[0].data_path == '["dm_Bent"]'
        assert len(fc.modifiers) == 0 and fc.extrapolation == 'CONSTANT'
        pts = np.array([tuple(p.co) for p in fc.keyframe_points])
        assert np.allclose(pts, hats[k], atol=1e-7)
        assert {p.interpolation for p in fc.keyframe_points} == {'LINEAR'}


def test_error_between_samples_falls_with_the_sample_count(ext):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    paint_tube(ob, base, end, joint)
    slider = ext.services.sliders.add_slider(ob, model_key="Bent", mode='POSE')
    f = direct_pose(V, F, M, *tube_ramps(V, F, base, end, joint))
    fine = np.linspace(0, 1, 61)
    exact = f(fine)
    diag = diagonal(V)
    errors = []
    print("\npose slider, tube bent 120°: evaluated Blender mesh against the direct solve")
    for N in (2, 3, 5, 8, 17):
        slider.samples = N
        ext.services.rig.build_rig(ob)
        err = max(np.abs(play(ob, slider.prop_name, w) - X).max() for w, X in zip(fine, exact))
        errors.append(err / diag)
        print(f"  N = {N:2d}: largest error between samples {errors[-1]:.2e} of the diagonal")
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert errors[3] < 0.01  # the default N = 8: under 1% of the diagonal anywhere


# ---------------------------------------------------------------- collapse

def part_area(X, F, faces):
    return mesh.face_areas(X, F)[faces].sum()


def test_rotation_aware_sliders_keep_a_turning_part_whole(ext):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    paint_tube(ob, base, end, joint)
    for mode in ('LINEAR', 'POSE', 'TRIANGLE'):
        ext.services.sliders.add_slider(ob, mode.title(), model_key="Bent", mode=mode)
    ext.services.rig.build_rig(ob)
    endf = end[F].all(axis=1)
    A0 = mesh.face_areas(V, F)[endf]
    mean = 0.5 * (A0.sum() + part_area(M, F, endf))
    out = {}
    print("\ntube bent 120°, end part at ω = 0.5 in the evaluated Blender mesh "
          "(N = 8 in-betweens for the rotation-aware modes):")
    for slider in ob.dmorph.sliders:
        X = play(ob, slider.prop_name, 0.5)
        play(ob, slider.prop_name, 0.0)
        A = mesh.face_areas(X, F)[endf]
        out[slider.mode] = (A.sum() / mean, (A / A0).min())
        print(f"  {slider.name:9s} area / mean of the ends {out[slider.mode][0]:.4f}, "
              f"smallest triangle area ratio {out[slider.mode][1]:.4f}")
    for mode in ('POSE', 'TRIANGLE'):
        assert abs(out[mode][0] - 1) < 0.05 and out[mode][1] > 0.9
    assert out['LINEAR'][0] < 0.95 and out['LINEAR'][1] < 0.9


def test_pose_slider_turns_dog_ears_without_collapse(ext):
    V, F = primitives.creature(primitives.DOG, resolution=1)
    Vp, _ = primitives.creature(primitives.DOG, ear_angle=5.0, resolution=1)  # pricked
    moved = np.linalg.norm(Vp - V, axis=1)
    ears = moved > 0.25 * moved.max()
    root = (moved > 1e-9) & ~ears
    ob = ext.bridge.mesh.new_mesh_object("Dog", V, F)
    ext.bridge.shape_keys.ensure_basis(ob)
    ext.bridge.shape_keys.write_key(ob, "Pricked", Vp)
    paint(ob, 'PART', "ear_l", ears & (V[:, 1] > 0))
    paint(ob, 'PART', "ear_r", ears & (V[:, 1] < 0))
    paint(ob, 'BLEND', "ear_root", root)  # the rest of the dog: the implicit part "rest"
    slider = ext.services.sliders.add_slider(ob, "Ears", model_key="Pricked", mode='POSE')
    slider.samples = 9  # ω = 0.5 is a sample
    ext.services.rig.build_rig(ob)
    X = play(ob, slider.prop_name, 0.5)
    print("\ndog ears from hanging (115°) to pricked (5°), area at ω = 0.5 / mean of the ends:")
    for side, mask in (("left", ears & (V[:, 1] > 0)), ("right", ears & (V[:, 1] < 0))):
        faces = mask[F].all(axis=1)
        ratio = part_area(X, F, faces) / (0.5 * (part_area(V, F, faces) + part_area(Vp, F, faces)))
        print(f"  {side} ear {ratio:.4f}")
        assert abs(ratio - 1) < 0.05
    assert np.abs(play(ob, slider.prop_name, 1.0) - Vp).max() < 1e-6 * diagonal(V)


# ---------------------------------------------------------------- size and merge

def test_size_slider_evaluates_to_resize_part(ext):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    paint_tube(ob, base, end, joint)
    slider = ext.services.sliders.add_slider(ob, "Size", kind='SIZE')
    slider.part, slider.size_factor = "part.end", 2.0
    slider.minimum, slider.maximum, slider.samples = -1.0, 1.0, 5
    result = ext.services.rig.build_rig(ob)
    assert result.samples["Size"].tolist() == [-1.0, -0.5, 0.0, 0.5, 1.0]
    Wv, _ = tube_ramps(V, F, base, end, joint)
    diag = diagonal(V)
    for w in result.samples["Size"]:
        expected = parts.resize_part(V, F, Wv[1], 2.0 ** w)
        assert np.abs(play(ob, slider.prop_name, w) - expected).max() < 1e-6 * diag, w
    X = play(ob, slider.prop_name, 1.0)
    extent = np.ptp(X[end], axis=0).max() / np.ptp(V[end], axis=0).max()
    assert extent == pytest.approx(2.0, rel=0.02)
    assert np.abs(X[base] - V[base]).max() < 1e-6 * diag  # the base stays


def test_merge_slider_evaluates_to_core_merge(ext):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    A = V * [1.5, 1.5, 1.0]                       # a thick tube
    B = bend(V * [0.7, 0.7, 1.0], 1.4, 0.4, np.radians(60))  # a thin one, bent
    ext.bridge.shape_keys.write_key(ob, "Thick", A)
    ext.bridge.shape_keys.write_key(ob, "Thin", B)
    paint_tube(ob, base, end, joint)
    slider = ext.services.sliders.add_slider(ob, "Chimera", kind='MERGE')
    ext.services.sliders.add_merge_part(slider, "part.base", 'SHAPE_KEY', "Thick")
    ext.services.sliders.add_merge_part(slider, "part.end", 'SHAPE_KEY', "Thin")
    slider.merge_stiffness = 5.0
    result = ext.services.rig.build_rig(ob)
    assert result.keys == ["dmorph:Chimera"]  # linear in ω: one exact key
    Wv, _ = tube_ramps(V, F, base, end, joint)
    models = np.stack([A, B])
    expected = parts.merge(V, F, models, Wv, Q_models=matrices_to_models(V, models, F),
                           part_stiffness=5.0)
    diag = diagonal(V)
    X = play(ob, slider.prop_name, 1.0)
    assert np.abs(X - expected).max() < 1e-6 * diag
    # Away from the joint each part is its model's (up to where the merge puts
    # it), once the models are brought to the body's size.
    (A_n, B_n), factors = parts.normalise_sizes(models, F, Wv)
    assert abs(factors[0] * factors[1] - 1.0) > 0.1      # the two tubes' sizes do differ
    basef = (V[:, 2] < 1.0)[F].all(axis=1)
    endf = (V[:, 2] > 2.6)[F].all(axis=1)
    assert np.allclose(mesh.face_areas(X, F)[basef], mesh.face_areas(A_n, F)[basef], rtol=0.02)
    assert np.allclose(mesh.face_areas(X, F)[endf], mesh.face_areas(B_n, F)[endf], rtol=0.02)
    half = play(ob, slider.prop_name, 0.5)
    assert np.abs(half - 0.5 * (V + expected)).max() < 1e-6 * diag
    # A part left out of the list stays the template's; the same merge in
    # pose-separated mode is sampled.
    slider.merge_parts.remove(0)
    slider.mode = 'POSE'
    result = ext.services.rig.build_rig(ob)
    assert result.keys == [f"dmorph:Chimera@{k}" for k in range(1, 8)]
    expected = parts.merge(V, F, np.stack([V, B]), Wv,
                           Q_models=matrices_to_models(V, np.stack([V, B]), F),
                           part_stiffness=5.0)
    assert np.abs(play(ob, slider.prop_name, 1.0) - expected).max() < 1e-6 * diag


# ---------------------------------------------------------------- refinement

def ear_into_head(depth=0.15):
    """A unit-sphere head and a thin ellipsoid ear whose tip is ``depth``
    inside it (the model), and the same ear outside (the template)."""
    Vh, Fh = primitives.icosphere(3)
    Ve, Fe = primitives.icosphere(2)
    Ve = Ve * [0.15, 0.15, 0.6]
    tilt = np.radians(30)
    R = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    axis = R @ [0, 0, 1.0]
    outside = Ve @ R.T + axis * (1.0 + 0.6 + 0.05)
    inside = Ve @ R.T + axis * (1.0 + 0.6 - depth)
    V0 = np.vstack([Vh, outside])
    V1 = np.vstack([Vh, inside])
    F = np.vstack([Fh, Fe + len(Vh)])
    ear = np.zeros(len(V0), dtype=bool)
    ear[len(Vh):] = True
    return V0, V1, F, ear, len(Fh)


def sunk_ear_head(ext, depth=0.15):
    """:func:`ear_into_head` as the object "Head": the sunk ear its key
    "Sunk", the ear and the head its parts ``part.ear``, ``part.head``."""
    V0, V1, F, ear, n_head_faces = ear_into_head(depth)
    ob = ext.bridge.mesh.new_mesh_object("Head", V0, F)
    ext.bridge.shape_keys.ensure_basis(ob)
    ext.bridge.shape_keys.write_key(ob, "Sunk", V1)
    paint(ob, 'PART', "ear", ear)
    paint(ob, 'PART', "head", ~ear)
    return ob, V0, F, ear, n_head_faces


def test_refinement_pushes_the_ear_out_in_every_sample(ext):
    ob, V0, F, ear, n_head_faces = sunk_ear_head(ext)
    plain = ext.services.sliders.add_slider(ob, "Plain", model_key="Sunk")
    refined = ext.services.sliders.add_slider(ob, "Refined", model_key="Sunk")
    refined.refine, refined.samples = True, 3
    refined.refine_moving, refined.refine_obstacle = "part.ear", "part.head"
    result = ext.services.rig.build_rig(ob)
    assert "dmorph:Plain" in result.keys and "dmorph:Refined@2" in result.keys
    Vh, Fh = V0[~ear], F[:n_head_faces]

    def inside(X):
        return collide.inside_closed_mesh(X[ear], Vh, Fh)

    X_plain = play(ob, plain.prop_name, 1.0)
    play(ob, plain.prop_name, 0.0)
    X_ref = play(ob, refined.prop_name, 1.0)
    moved = np.linalg.norm(X_ref - X_plain, axis=1)
    print(f"\near sunk 0.15 into the head: {inside(X_plain).sum()} ear vertices inside "
          f"without refinement, {inside(X_ref).sum()} with; largest push {moved.max():.3f}")
    assert inside(X_plain).sum() > 10
    assert inside(X_ref).sum() == 0
    assert moved[~ear].max() < 1e-6           # the head is not touched
    assert moved.max() < 0.4                  # small against the unit head


def test_a_refinement_that_stops_short_is_reported_by_the_rig_and_the_bake(ext, tmp_path):
    """One iteration cannot push a deeply sunk ear out: Build Rig says so, and
    so does the bake of the same slider (which once dropped the warning)."""
    ob = sunk_ear_head(ext, depth=0.4)[0]
    slider = ext.services.sliders.add_slider(ob, "Refined", model_key="Sunk")
    slider.refine, slider.samples, slider.refine_iterations = True, 3, 1
    slider.refine_moving, slider.refine_obstacle = "part.ear", "part.head"
    stuck = "still have vertices inside 'part.head' after 1 iterations"
    assert any(stuck in w for w in ext.services.rig.build_rig(ob).warnings)
    key_values(ob, {slider.prop_name: ((1, 0.0), (3, 1.0))})
    baked = ext.services.bake.bake_point_cache(ob, str(tmp_path / "head.pc2"), 1, 3)
    assert any(stuck in w for w in baked.warnings), baked.warnings
    bpy.context.view_layer.objects.active = ob
    ext.services.bake.clear_bake(ob)
    with bpy.context.temp_override(object=ob, active_object=ob):
        assert bpy.ops.dmorph.bake_point_cache(filepath=str(tmp_path / "op.pc2"),
                                               use_scene_range=False, frame_start=1,
                                               frame_end=3) == {'FINISHED'}
    assert "Baked 3 frame(s)" in ob.dmorph.status


# ---------------------------------------------------------------- rebuild, rename, errors

def test_rebuild_rename_and_remove_keep_to_the_rigs_keys(ext):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    paint_tube(ob, base, end, joint)
    slider = ext.services.sliders.add_slider(ob, model_key="Bent", mode='POSE')
    slider.samples = 4
    ext.services.rig.build_rig(ob)
    assert ext.bridge.shape_keys.key_names(ob) == ["Basis", "Bent", "dmorph:Bent@1", "dmorph:Bent@2",
                                      "dmorph:Bent@3"]
    play(ob, "dm_Bent", 2 / 3)
    slider.name = "Arm@2"  # '@' is the in-between separator: not allowed in names
    assert slider.name == "Arm_2"
    names = ext.bridge.shape_keys.key_names(ob)
    assert names == ["Basis", "Bent", "dmorph:Arm_2@1", "dmorph:Arm_2@2", "dmorph:Arm_2@3"]
    bpy.context.view_layer.update()
    assert ob.data.shape_keys.key_blocks["dmorph:Arm_2@2"].value == pytest.approx(1.0)
    slider.maximum = 2.0  # the in-betweens hold the old range: the status says so
    assert "build the rig again to re-sample it" in ob.dmorph.status
    slider.mode = 'LINEAR'
    result = ext.services.rig.build_rig(ob)
    assert result.keys == ["dmorph:Arm_2"] and len(result.removed) == 3
    assert ext.bridge.shape_keys.key_names(ob) == ["Basis", "Bent", "dmorph:Arm_2"]
    assert np.array_equal(ext.bridge.mesh.read_vertices(ob), V.astype(np.float32))
    slider.mode = 'TRIANGLE'
    ext.services.rig.build_rig(ob)
    ext.services.sliders.remove_slider(ob, 0)
    assert ext.bridge.shape_keys.key_names(ob) == ["Basis", "Bent"]
    assert len(ob.data.shape_keys.animation_data.drivers) == 0
    # The user's model key and the Basis went through all of it untouched.
    assert np.array_equal(ext.bridge.shape_keys.read_key(ob, "Bent"), M.astype(np.float32))
    assert np.array_equal(ext.bridge.shape_keys.read_key(ob, "Basis"), V.astype(np.float32))


def test_parts_errors_name_the_object_and_write_nothing(ext):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    slider = ext.services.sliders.add_slider(ob, model_key="Bent")
    ext.services.rig.build_rig(ob)

    def state():
        return ([(kb.name, kb.data[0].co[:]) for kb in ob.data.shape_keys.key_blocks],
                len(ob.data.shape_keys.animation_data.drivers))

    before = state()

    def fails(match):
        with pytest.raises(ext.services.rig.RigError, match=match):
            ext.services.rig.build_rig(ob)
        assert state() == before

    slider.mode = 'POSE'
    fails(r"slider 'Bent' of 'Arm': 'Arm' has no part\.\* vertex groups")
    slider.mode, slider.kind = 'LINEAR', 'SIZE'
    fails("slider 'Bent' of 'Arm': no part")
    slider.kind = 'MERGE'
    fails("no parts chosen to merge")
    paint_tube(ob, base, end, joint)
    ext.services.sliders.add_merge_part(slider, "part.nose", 'SHAPE_KEY', "Bent")
    fails("'part.nose' is not a part of 'Arm'")
    slider.merge_parts[0].part = "part.end"
    slider.merge_parts[0].model_key = "Missing"
    fails("'Arm' has no shape key 'Missing'")
    slider.kind, slider.refine = 'MORPH', True
    fails("refinement needs a moving part")
    # A vertex in no part and no conjunction is fine (the implicit rest);
    # a conjunction that touches no part is not.
    ob.vertex_groups.remove(ob.vertex_groups["part.base"])
    ob.vertex_groups.remove(ob.vertex_groups["part.end"])
    ob.vertex_groups.new(name="part.end").add(np.flatnonzero(end).tolist(), 1.0, 'REPLACE')
    slider.refine, slider.mode = False, 'POSE'
    ext.services.rig.build_rig(ob)  # base is the implicit 'rest' part now
    assert state() != before
    with pytest.raises(ext.services.parts.PartsError, match="'Arm': the part ramps could not be made"):
        g = ob.vertex_groups["blend.joint"]
        g.add(np.flatnonzero(~joint).tolist(), 1.0, 'REPLACE')  # the conjunction is everything
        ext.services.parts.read_parts(ob, V, F)


def test_parts_panel_names_existing_properties_and_operators(ext):
    import pathlib
    import re

    assert bpy.types.VIEW3D_PT_dmorph_parts.is_registered
    assert bpy.types.DMORPH_UL_merge_parts.is_registered
    properties = ext.properties
    known = {p.identifier for cls in properties.classes for p in cls.bl_rna.properties}
    root = pathlib.Path(ext.__file__).parent
    source = (root / "panels" / "parts.py").read_text() + (root / "panels" / "morph.py").read_text()
    used = set(re.findall(r'\.prop(?:_search)?\((?:slider|settings|item), "(\w+)"', source))
    assert {"mode", "kind", "samples", "geodesic", "group_name", "size_factor"} <= used
    assert used <= known, used - known
    for idname in set(re.findall(r'\.operator\("(dmorph\.\w+)"', source)):
        assert hasattr(bpy.types, f"DMORPH_OT_{idname.split('.')[1]}"), idname
    for name in ("group_from_selection", "ramps_compute", "merge_part_add", "merge_part_remove"):
        assert {'REGISTER', 'UNDO'} <= getattr(bpy.types, f"DMORPH_OT_{name}").bl_options


# ---------------------------------------------------------------- without the extension

FRAMES = (1, 7, 13, 20, 31, 40)


def test_saved_sampled_rig_plays_without_the_extension(ext, tmp_path):
    ob, V, F, M, base, end, joint = bent_tube(ext)
    paint_tube(ob, base, end, joint)
    ext.services.sliders.add_slider(ob, "Pose", model_key="Bent", mode='POSE')
    size = ext.services.sliders.add_slider(ob, "Size", kind='SIZE')
    size.part = "part.end"
    ext.services.rig.build_rig(ob)
    scene = bpy.context.scene
    key_values(ob, {"dm_Pose": ((1, 0.0), (40, 1.0)), "dm_Size": ((1, 0.0), (40, 1.0))}, scene)
    here = {}
    for frame in FRAMES:
        scene.frame_set(frame)
        here[frame] = evaluated_vertices(ob).astype(np.float32)
    assert np.abs(here[40] - here[1]).max() > 0.5
    assert_plays_without_extension(tmp_path, ob, FRAMES, here)


# ---------------------------------------------------------------- the demo's creatures

def test_demo_dog_ears_and_chimera(ext):
    """What `make demo` shows, checked: the dog's ears swing up whole; the
    chimera's head is the horse's and its body the cat's."""
    import types

    from dmtest import REPO
    from deformation_morph.core.rotation import kabsch

    spec = importlib.util.spec_from_file_location("dmorph_demo", REPO / "scripts" / "demo.py")
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    args = types.SimpleNamespace(resolution=1)
    dog, dog_prop, (V, V_up) = demo.add_dog(bpy, args, (0.0, 0.0, 0.0))
    F = ext.bridge.mesh.read_mesh(dog).F
    ears = np.zeros(len(V), dtype=bool)
    for side in ("part.ear_l", "part.ear_r"):
        ears |= ext.bridge.vertex_groups.read_weights(dog, side) > 0
    faces = ears[F].all(axis=1)
    X = play(dog, dog_prop, 0.5)
    ratio = part_area(X, F, faces) / (0.5 * (part_area(V, F, faces) + part_area(V_up, F, faces)))
    assert abs(ratio - 1) < 0.05
    assert np.abs(play(dog, dog_prop, 1.0) - V_up).max() < 1e-6 * diagonal(V)

    chimera, prop, (V_cat, merged) = demo.add_chimera(bpy, args, (0.0, 0.0, 0.0))
    V_horse = ext.bridge.shape_keys.read_key(chimera, "Horse")
    X = play(chimera, prop, 1.0)
    assert np.abs(X - merged).max() < 1e-6 * diagonal(V_cat)
    head = ext.bridge.vertex_groups.read_weights(chimera, "part.head") > 0
    body = ext.bridge.vertex_groups.read_weights(chimera, "part.body") > 0
    # The horse's head comes cat-sized: the horse brought to the cat's area first.
    V_horse = V_horse * np.sqrt(mesh.face_areas(V_cat, F).sum() / mesh.face_areas(V_horse, F).sum())
    errors = []
    for part, source in ((head, V_horse), (body, V_cat)):
        R, t = kabsch(source[part], X[part])
        errors.append(np.linalg.norm(source[part] @ R.T + t - X[part], axis=1).max()
                      / diagonal(V_cat))
    print(f"\ndemo chimera (resolution 1): horse head within {errors[0]:.2%}, cat body within "
          f"{errors[1]:.2%} of the cat's diagonal after rigid alignment; dog ears at "
          f"ω = 0.5: area {ratio:.3f} of the ends' mean")
    # The coarse resolution-1 mesh (0.11% and 0.27%); 0.09% and 0.08% at the
    # demo's resolution 2.
    assert errors[0] < 0.01 and errors[1] < 0.015


def test_panels_draw_every_slider_kind(ext):
    import types

    ob, V, F, M, base, end, joint = bent_tube(ext)
    paint_tube(ob, base, end, joint)
    panel = bpy.types.VIEW3D_PT_dmorph
    parts_panel = bpy.types.VIEW3D_PT_dmorph_parts
    context = types.SimpleNamespace(object=ob)
    drawn = set()
    for kind in ('MORPH', 'SIZE', 'MERGE'):
        for mode in ('LINEAR', 'POSE', 'TRIANGLE'):
            for refine in (False, True):
                slider = ext.services.sliders.add_slider(ob, model_key="Bent", kind=kind, mode=mode)
                slider.refine = refine
                ext.services.sliders.add_merge_part(slider, "part.end", 'SHAPE_KEY', "Bent")
                ext.services.sliders.add_merge_part(slider, "part.base", 'OBJECT')
                log = []
                me = types.SimpleNamespace(layout=RecordingLayout(log),
                                           _draw_slider=panel._draw_slider)
                panel.draw(me, context)
                list_type = bpy.types.DMORPH_UL_merge_parts
                for row in slider.merge_parts:
                    list_type.draw_item(None, context, RecordingLayout(log), slider, row, 0,
                                        slider, "active_merge_part")
                drawn |= {entry[1] for entry in log}
                ext.services.sliders.remove_slider(ob, ob.dmorph.active_slider)
    log = []
    parts_panel.draw(types.SimpleNamespace(layout=RecordingLayout(log)), context)
    drawn |= {entry[1] for entry in log}
    assert {"kind", "mode", "samples", "size_factor", "merge_parts", "merge_stiffness",
            "refine_moving", "refine_epsilon", "dmorph.merge_part_add", "model_key",
            "model_object", "source", "geodesic", "group_name", "dmorph.ramps_compute",
            "dmorph.group_from_selection", "part.base", "blend.joint"} <= drawn
