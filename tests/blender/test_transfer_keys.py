# SPDX-License-Identifier: GPL-3.0-or-later
"""Transfer Shape Keys (``dmorph.transfer_shape_keys``, issue 14) in real bpy.

A made cat (778 vertices, quads) carries its keys onto a made dog of
another topology (3,106 vertices: one more subdivision) placed elsewhere in
the scene. The subdivision keeps the cage's vertices first, so cage vertex
i is vertex i on both: those are the markers (``marker.*`` groups).

The cat's keys: "Nod" (the head nods; a slider range, a value, linear
interpolation, limited to the vertex group "head" both have), driven by a
custom property of the cat itself; "Blink" (a bump on the back, muted,
limited to a group only the cat has), driven by an empty's height through a
driver curve; "Fix" (relative to "Nod"), driven by Nod's own value.
"""

import types

import bpy
import numpy as np
import pytest
from dmtest import (CAGE, assert_plays_without_extension, bump, key_values,
                    made_cat_and_dog_keys, nod)

from deformation_morph.core.primitives import CAT, DOG, creature_quads


def key_co(ob, name):
    kb = ob.data.shape_keys.key_blocks[name]
    co = np.empty(3 * len(kb.data), dtype=np.float32)
    kb.points.foreach_get("co", co)
    return co.reshape(-1, 3)


def snapshot(ob):
    """Every key of ``ob`` (name -> bytes) and its drivers' paths."""
    keys = ob.data.shape_keys
    if keys is None:
        return {}, []
    anim = keys.animation_data
    return ({kb.name: key_co(ob, kb.name).tobytes() for kb in keys.key_blocks},
            sorted(fc.data_path for fc in anim.drivers) if anim else [])


@pytest.fixture
def scene(ext):
    return made_cat_and_dog_keys(ext)


def transfer(**settings):
    dog = bpy.data.objects["Dog"]
    for name, value in settings.items():
        setattr(dog.dmorph_transfer, name, value)
    return bpy.ops.dmorph.transfer_shape_keys()


def test_keys_names_ranges_relatives_and_groups(ext, scene):
    cat, dog = scene
    # Undriven here, so the value is the one set (a driver would set its own).
    cat.data.shape_keys.driver_remove('key_blocks["Nod"].value')
    cat.data.shape_keys.key_blocks["Nod"].value = 0.25
    before = key_co(dog, "Basis").copy(), key_co(dog, "Own").copy()
    mesh_before = ext.bridge.mesh.read_vertices(dog)
    assert transfer() == {'FINISHED'}
    blocks = dog.data.shape_keys.key_blocks
    assert [kb.name for kb in blocks] == ["Basis", "Own", "Nod", "Blink", "Fix"]
    # The target's Basis, its own key and its mesh: bit-identical.
    assert key_co(dog, "Basis").tobytes() == before[0].tobytes()
    assert key_co(dog, "Own").tobytes() == before[1].tobytes()
    assert np.array_equal(ext.bridge.mesh.read_vertices(dog), mesh_before)
    nod_key = blocks["Nod"]
    assert (nod_key.slider_min, nod_key.slider_max) == (-1.0, 2.0)
    assert nod_key.value == pytest.approx(0.25) and nod_key.interpolation == 'KEY_LINEAR'
    assert nod_key.vertex_group == "head" and nod_key.relative_key.name == "Basis"
    assert blocks["Blink"].mute and blocks["Blink"].vertex_group == ""  # the dog has no "back"
    assert blocks["Fix"].relative_key.name == "Nod"
    assert set(ext.services.transfer_scene.made_keys(dog)) == {"Nod", "Blink", "Fix"}

    # The dog's head nods: its tip moves, its rump does not.
    Vd = before[0].astype(np.float64)
    moved = np.linalg.norm(key_co(dog, "Nod") - Vd, axis=1)
    head, rump = Vd[:, 0] > 0.9, Vd[:, 0] < 0.0
    assert moved[head].mean() > 0.1 and moved[rump].max() < 0.01, (moved[head].mean(),
                                                                     moved[rump].max())
    # Nod's relative key is the Basis, Fix's is Nod: Fix - Nod is the cat's lift, carried over.
    lift = key_co(dog, "Fix") - key_co(dog, "Nod")
    assert np.allclose(lift[:, 2].mean(), 0.02, atol=0.004) and np.abs(lift[:, :2]).max() < 0.01


def test_the_keys_are_what_the_core_gives(ext, scene):
    """Scene plumbing (frames, order, markers) adds nothing to the core's answer."""
    cat, dog = scene
    assert transfer() == {'FINISHED'}
    core = ext.core.transfer
    Vc, Qc = creature_quads(CAT, resolution=1)
    Vd, Qd = creature_quads(DOG, resolution=2)
    tri = ext.core.primitives.quads_to_triangles
    M = np.linalg.inv(np.array(dog.matrix_world)) @ np.array(cat.matrix_world)
    setup = core.TransferSetup.build(Vc @ M[:3, :3].T + M[:3, 3], tri(Qc), Vd, tri(Qd),
                                     np.array([[i, i] for i in CAGE]),
                                     wrap_options=core.transfer_wrap_options("fast"))
    X = setup.transfer(nod(Vc) @ M[:3, :3].T + M[:3, 3])
    assert np.abs(key_co(dog, "Nod") - X).max() < 1e-5


def test_drivers_point_where_the_source_did_and_self_references_become_the_target(ext, scene):
    cat, dog = scene
    assert transfer() == {'FINISHED'}
    key_id = dog.data.shape_keys
    drivers = {fc.data_path: fc for fc in key_id.animation_data.drivers}
    assert set(drivers) == {f'key_blocks["{k}"].value' for k in ("Nod", "Blink", "Fix")}
    nod_d = drivers['key_blocks["Nod"].value'].driver
    assert nod_d.type == 'SCRIPTED' and nod_d.expression == "v * 2"
    assert nod_d.variables[0].targets[0].id == dog                      # was the cat itself
    assert nod_d.variables[0].targets[0].data_path == '["nod"]' and dog["nod"] == 0.5
    assert dog.id_properties_ui("nod").as_dict()["max"] == 3.0      # its range came along
    blink = drivers['key_blocks["Blink"].value']
    t = blink.driver.variables[0].targets[0]
    assert blink.driver.variables[0].type == 'TRANSFORMS' and t.id == bpy.data.objects["Control"]
    assert t.transform_type == 'LOC_Z' and t.transform_space == 'WORLD_SPACE'
    assert [tuple(p.co) for p in blink.keyframe_points] == [(0.0, 0.0), (2.0, 1.0)]
    fix = drivers['key_blocks["Fix"].value'].driver.variables[0].targets[0]
    assert fix.id == key_id and fix.data_path == 'key_blocks["Nod"].value'   # the dog's own Key

    # They drive: the dog's own property moves its Nod, the control its Blink.
    bpy.context.view_layer.update()
    dog["nod"] = 0.3
    bpy.data.objects["Control"].location.z = 1.0
    key_id.update_tag()
    bpy.context.view_layer.update()
    bpy.context.evaluated_depsgraph_get().update()
    blocks = key_id.key_blocks
    assert blocks["Nod"].value == pytest.approx(0.6)
    assert blocks["Blink"].value == pytest.approx(0.5)
    assert blocks["Fix"].value == pytest.approx(0.6)


def test_a_source_key_named_like_the_basis_the_target_will_get_is_refused(ext, scene):
    """The target with no keys yet gets a Basis called "Basis": a source key
    of that name (the source's own Basis called "Rest") became the target's
    rest shape, the nod written over its rest."""
    cat, dog = scene
    dog.shape_key_clear()
    cat.data.shape_keys.reference_key.name = "Rest"
    cat.data.shape_keys.key_blocks["Nod"].name = "Basis"
    co = ext.bridge.mesh.read_vertices(dog)
    with pytest.raises(RuntimeError, match=r"'Dog': its Basis is called 'Basis' \(or will be, "
                                           r"when it has no keys yet\), like a key the transfer "
                                           r"would make"):
        transfer()
    assert dog.data.shape_keys is None
    assert ext.bridge.mesh.read_vertices(dog).tobytes() == co.tobytes()
    assert transfer(keys="Blink") == {'FINISHED'}
    assert [kb.name for kb in dog.data.shape_keys.key_blocks] == ["Basis", "Blink"]
    assert key_co(dog, "Basis").tobytes() == co.astype(np.float32).tobytes()


def test_a_target_with_absolute_keys_is_refused(ext, scene):
    """Relative off on the dog: the transferred keys joined its key sequence,
    where their values play nothing."""
    cat, dog = scene
    dog.data.shape_keys.use_relative = False
    before = snapshot(dog)
    with pytest.raises(RuntimeError, match="the target 'Dog': its shape keys are absolute"):
        transfer()
    assert snapshot(dog) == before


def test_a_rerun_updates_its_keys_and_never_a_users_key(ext, scene):
    cat, dog = scene
    assert transfer() == {'FINISHED'}
    first = key_co(dog, "Nod").copy()
    Vc = ext.bridge.mesh.read_vertices(cat)
    ext.bridge.shape_keys.write_key(cat, "Nod", nod(Vc, degrees=-50.0))
    own = key_co(dog, "Own").copy()
    assert transfer() == {'FINISHED'}
    names = [kb.name for kb in dog.data.shape_keys.key_blocks]
    assert names == ["Basis", "Own", "Nod", "Blink", "Fix"]          # updated, none added
    assert np.abs(key_co(dog, "Nod") - first).max() > 0.02
    assert key_co(dog, "Own").tobytes() == own.tobytes()
    assert len(dog.data.shape_keys.animation_data.drivers) == 3       # not doubled

    # A transferred key the user has sculpted since is the user's now.
    blocks = dog.data.shape_keys.key_blocks
    sculpted = key_co(dog, "Blink").copy()
    sculpted[0] += 0.01
    blocks["Blink"].points.foreach_set("co", sculpted.ravel())
    before = snapshot(dog)
    with pytest.raises(RuntimeError, match=r"own named Blink \(Blink made by a transfer, but "
                                           r"edited since\)"):
        transfer()
    assert snapshot(dog) == before
    assert transfer(keys="Nod") == {'FINISHED'}          # the untouched ones still update

    # A key the user made under one of those names is never overwritten.
    ext.bridge.shape_keys.write_key(cat, "Own", Vc + [0.0, 0.0, 0.1])
    before = snapshot(dog)
    with pytest.raises(RuntimeError, match="already has keys of its own named Own"):
        transfer(keys="Own")
    assert snapshot(dog) == before


def test_mirror_halves_sum_to_the_whole_key(ext, scene):
    cat, dog = scene
    assert transfer(keys="Nod, Blink") == {'FINISHED'}
    whole = {k: key_co(dog, k).astype(np.float64) for k in ("Nod", "Blink")}
    rest = key_co(dog, "Basis").astype(np.float64)
    # Keep the whole keys apart from the halves: rename them (they are no longer the extension's).
    for k in ("Nod", "Blink"):
        dog.data.shape_keys.key_blocks[k].name = k + " whole"
    assert transfer(mirror='PLANE', mirror_axis='Y', seam=0.05) == {'FINISHED'}
    blocks = dog.data.shape_keys.key_blocks
    for k in ("Nod", "Blink"):
        left, right = key_co(dog, k + ".L"), key_co(dog, k + ".R")
        assert np.abs((left - rest) + (right - rest) - (whole[k] - rest)).max() < 1e-5
    assert blocks["Nod.L"].vertex_group == blocks["Nod.R"].vertex_group == "head"
    left = np.linalg.norm(key_co(dog, "Nod.L") - rest, axis=1)
    y = rest[:, 1]
    assert left[y < -0.1].max() < 1e-6 and left[y > 0.1].max() > 0.05   # +Y is .L
    assert len([fc for fc in dog.data.shape_keys.animation_data.drivers
                if fc.data_path.startswith('key_blocks["Nod.')]) == 2   # each half driven


def test_a_driver_reading_a_split_key_is_reported(ext, scene):
    cat, dog = scene
    job = ext.services.transfer_scene.prepare(cat, dog, ext.services.transfer.TransferOptions(
        keys=("Fix", "Blink"), mirror="plane", quality="fast"))
    # Fix is relative to Nod, so Nod comes along whole; Fix's driver reads Nod: fine.
    assert [p.names for p in job.plans] == [("Blink.L", "Blink.R"), ("Fix.L", "Fix.R"),
                                            ("Nod",)]
    assert not any("which is split" in w for w in job.warnings)
    # A driver on Blink reading Fix, which is split: the copy would read nothing.
    key_id = cat.data.shape_keys
    key_id.driver_remove('key_blocks["Blink"].value')
    fc = key_id.driver_add('key_blocks["Blink"].value')
    var = fc.driver.variables.new()
    var.targets[0].id_type, var.targets[0].id = 'KEY', key_id
    var.targets[0].data_path = 'key_blocks["Fix"].value'
    job = ext.services.transfer_scene.prepare(cat, dog, ext.services.transfer.TransferOptions(
        keys=("Fix", "Blink"), mirror="plane", quality="fast"))
    assert any("a driver of 'Blink' reads key 'Fix', which is split" in w for w in job.warnings)


def test_cancelled_and_failed_runs_write_nothing(ext, scene):
    cat, dog = scene
    before = snapshot(dog)
    assert bpy.ops.dmorph.transfer_shape_keys(cancel_after=1) == {'CANCELLED'}
    assert snapshot(dog) == before
    # A NaN in a source key: refused, naming it, before anything runs.
    Vc = ext.bridge.mesh.read_vertices(cat)
    bad = nod(Vc)
    bad[7] = np.nan
    ext.bridge.shape_keys.write_key(cat, "Nod", bad)
    with pytest.raises(RuntimeError, match="'Cat': pose 'Nod' has NaN"):
        transfer()
    assert snapshot(dog) == before
    assert "NaN" in dog.dmorph_transfer.status
    # No keys at all on the source.
    cat.shape_key_clear()
    with pytest.raises(RuntimeError, match="'Cat' has no shape keys"):
        transfer()
    assert snapshot(dog) == before


def test_min_matched_is_the_panels_to_set(ext, scene):
    """The panel's Min Matched reaches the transfer: asked for more than the
    wrap matched, it refuses, names the setting, and writes nothing; at the
    default the same transfer goes through."""
    cat, dog = scene
    before = snapshot(dog)
    assert dog.dmorph_transfer.min_matched == pytest.approx(0.85)
    with pytest.raises(RuntimeError, match="Min Matched"):
        transfer(min_matched=1.0)
    assert snapshot(dog) == before
    assert transfer(min_matched=0.85) == {'FINISHED'}
    assert snapshot(dog) != before


def test_the_modal_run_escape_writes_nothing_and_a_full_run_writes(ext, scene):
    import time

    from dmtest import modal_stand_in

    cat, dog = scene
    cls = bpy.types.DMORPH_OT_transfer_shape_keys
    scene_service = ext.services.transfer_scene
    before = snapshot(dog)
    for first, final in ((types.SimpleNamespace(type='ESC', value='PRESS'), {'CANCELLED'}),
                         (types.SimpleNamespace(type='MOUSEMOVE', value='NOTHING'), {'FINISHED'})):
        job = scene_service.prepare(cat, dog, scene_service.options_from_settings(
            dog.dmorph_transfer))
        fake, reports = modal_stand_in(cls, _worker=scene_service.BackgroundTransfer(job))
        bpy.context.window_manager.progress_begin(0, 100)
        fake._worker.thread.start()
        results = [cls.modal(fake, bpy.context, first)]
        while results[-1] & {'RUNNING_MODAL', 'PASS_THROUGH'}:
            time.sleep(0.05)
            results.append(cls.modal(fake, bpy.context,
                                     types.SimpleNamespace(type='TIMER', value='NOTHING')))
        assert results[-1] == final, reports
        if final == {'CANCELLED'}:
            assert snapshot(dog) == before
            assert any("nothing written on 'Dog'" in text for _, text in reports)
    assert "Nod" in ext.bridge.shape_keys.key_names(dog)


def test_a_marker_file_serves_as_well_as_groups(ext, scene, tmp_path):
    cat, dog = scene
    for ob in (cat, dog):
        for name in [g.name for g in ob.vertex_groups if g.name.startswith("marker.")]:
            ob.vertex_groups.remove(ob.vertex_groups[name])
    with pytest.raises(RuntimeError, match="share 0 marker pairs"):
        transfer(keys="Nod")
    path = tmp_path / "pairs.txt"
    path.write_text("".join(f"{i} {i}\n" for i in CAGE))
    assert transfer(keys="Nod", markers_file=str(path)) == {'FINISHED'}
    assert "Nod" in ext.bridge.shape_keys.key_names(dog)


def test_a_saved_file_plays_the_transferred_keys_without_the_extension(ext, scene, tmp_path):
    cat, dog = scene
    assert transfer() == {'FINISHED'}
    dog.data.shape_keys.key_blocks["Blink"].mute = False
    key_values(dog, {"nod": ((1, 0.0), (20, 0.5))}, bpy.context.scene)
    control = bpy.data.objects["Control"]
    control.location.z = 0.0
    control.keyframe_insert("location", index=2, frame=1)
    control.location.z = 2.0
    control.keyframe_insert("location", index=2, frame=20)
    frames = (1, 7, 20)
    here = {f: ext.bridge.mesh.evaluated_vertices(dog, f) for f in frames}
    assert np.abs(here[20] - here[1]).max() > 0.1      # the keys play
    assert_plays_without_extension(tmp_path, dog, frames, here)


def test_the_panel_draws(ext, scene):
    from dmtest import RecordingLayout

    cat, dog = scene
    log = []
    for mirror in ('NONE', 'PLANE', 'GROUP'):
        dog.dmorph_transfer.mirror = mirror
        bpy.types.VIEW3D_PT_dmorph_transfer.draw(
            types.SimpleNamespace(layout=RecordingLayout(log)), bpy.context)
    drawn = {entry[1] for entry in log}
    assert {"source", "keys", "markers_file", "quality", "frame", "mirror", "mirror_axis",
            "seam", "mirror_group", "dmorph.transfer_shape_keys", "cache_path",
            "dmorph.transfer_animation"} <= drawn
    assert "3 keys on 'Cat', 49 shared markers" in drawn


def test_an_animation_is_transferred_frame_by_frame_to_a_point_cache(ext, scene, tmp_path):
    """The cat's keys keyframed over 6 frames (its animation); the dog plays
    each frame's transfer from a PC2 file, with or without the extension."""
    cat, dog = scene
    for name in ("Nod", "Blink", "Fix"):
        cat.data.shape_keys.driver_remove(f'key_blocks["{name}"].value')
    blocks = cat.data.shape_keys.key_blocks
    blocks["Blink"].mute = False
    for frame, (nod_value, blink_value) in ((1, (0.0, 0.0)), (6, (1.0, 1.0))):
        blocks["Nod"].value, blocks["Blink"].value = nod_value, blink_value
        blocks["Nod"].keyframe_insert("value", frame=frame)
        blocks["Blink"].keyframe_insert("value", frame=frame)
    scene_ = bpy.context.scene
    scene_.frame_start, scene_.frame_end = 1, 6
    frames = list(range(1, 7))
    evaluated = np.stack([ext.bridge.mesh.evaluated_vertices(cat, f) for f in frames])
    before = snapshot(dog)
    path = tmp_path / "dog.pc2"
    dog.dmorph_transfer.cache_path = str(path)
    assert bpy.ops.dmorph.transfer_animation(cancel_after=1) == {'CANCELLED'}
    assert not path.exists() and "dmorph transfer" not in dog.modifiers

    assert bpy.ops.dmorph.transfer_animation() == {'FINISHED'}
    assert snapshot(dog) == before                       # its keys untouched
    samples, start, _ = ext.bridge.pointcache.read_pc2(str(path))
    assert samples.shape == (6, len(dog.data.vertices), 3) and start == 1
    core = ext.core.transfer
    M = np.linalg.inv(np.array(dog.matrix_world)) @ np.array(cat.matrix_world)
    Vc = ext.bridge.mesh.read_vertices(cat)
    Vd = ext.bridge.mesh.read_vertices(dog)
    Fc = ext.bridge.mesh.read_mesh(cat).F
    Fd = ext.bridge.mesh.read_mesh(dog).F
    setup = core.TransferSetup.build(Vc @ M[:3, :3].T + M[:3, 3], Fc, Vd, Fd,
                                     np.array([[i, i] for i in range(0, 196, 4)]),
                                     wrap_options=core.transfer_wrap_options("fast"))
    X = setup.transfer(evaluated @ M[:3, :3].T + M[:3, 3])
    assert np.abs(samples - X).max() < 1e-5
    assert np.abs(samples[-1] - samples[0]).max() > 0.1    # it moves
    here = {f: ext.bridge.mesh.evaluated_vertices(dog, f) for f in frames}
    for k, f in enumerate(frames):
        assert np.array_equal(here[f].astype(np.float32), samples[k]), f
    assert_plays_without_extension(tmp_path, dog, frames, here)


def test_the_objects_are_checked_as_the_wrap_checks_them(ext, scene):
    """services.mesh_pair: the one check of two objects the wrap and the
    transfers share, with the transfer's roles in its messages."""
    from deformation_morph.services.mesh_pair import check_mesh_pair
    from deformation_morph.services.transfer_scene import TransferSceneError, check_objects

    cat, dog = bpy.data.objects["Cat"], bpy.data.objects["Dog"]
    with pytest.raises(TransferSceneError, match="the target 'Cat' is the source itself"):
        check_objects(cat, cat)
    with pytest.raises(TransferSceneError, match="no source object"):
        check_objects(None, dog)
    lamp = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", 'POINT'))
    with pytest.raises(TransferSceneError, match="the target 'Lamp' is a light object"):
        check_objects(cat, lamp)
    bpy.context.view_layer.objects.active = dog
    for ob in bpy.context.view_layer.objects:
        ob.select_set(ob == dog)
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        with pytest.raises(TransferSceneError, match="'Dog' is in Edit Mode: leave it, to "
                                                     "transfer keys"):
            check_objects(cat, dog)
        # The wrap writes to its template only: a target in Edit Mode is read as saved.
        check_mesh_pair(cat, dog, ("template", "target"), TransferSceneError,
                        {"template": "the result is written as a shape key"})
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')


def test_a_marker_of_several_vertices_is_said_as_the_wrap_says_it(ext, scene):
    """A target marker group of several vertices stands for the vertex nearest
    their centroid; the wrap said so, the transfer said nothing."""
    cat, dog = scene
    group = dog.vertex_groups[ext.bridge.markers.marker_group_names(dog)[0]]
    F = ext.bridge.mesh.read_mesh(dog).F
    first = int(ext.bridge.markers.marker_vertices(dog, [group.name])[group.name][0][0])
    around = np.unique(F[np.any(F == first, axis=1)])
    group.add([int(v) for v in around if v != first], 1.0, 'REPLACE')
    service = ext.services.transfer_scene
    job = service.prepare(cat, dog, service.options_from_settings(dog.dmorph_transfer))
    assert (f"markers of several vertices use the vertex nearest their centroid: {group.name}"
            in job.warnings), job.warnings


def mirror_in_place(ext, ob):
    """Mirror the mesh and every key of ``ob`` across y, rewound, and give the
    object the scale (1, -1, 1): the world sees it as before."""
    keys = ext.bridge.shape_keys
    for name in keys.key_names(ob):
        keys.write_key(ob, name, keys.read_key(ob, name) * [1, -1, 1],
                       basis=name == keys.basis_name(ob))
    ext.bridge.mesh.write_vertices(ob.data, ext.bridge.mesh.read_vertices(ob) * [1, -1, 1])
    ob.data.flip_normals()
    ob.scale = (1.0, -1.0, 1.0)
    bpy.context.view_layer.update()


@pytest.mark.parametrize("mirrored", ["Cat", "Dog"])
def test_a_mirrored_source_or_target_is_taken_as_blender_draws_it(ext, scene, mirrored,
                                                                  tmp_path):
    """A negative scale on either object (its mesh mirrored back, so it looks
    as before): the source in the target's frame is wound inside out, and the
    transfer refused, telling the user to recalculate the normals of a mesh
    that Blender draws right. As the wrap does, it now takes the winding as
    Blender draws it: the keys are the unmirrored run's (mirrored back on the
    dog's own data)."""
    cat, dog = scene
    assert transfer() == {'FINISHED'}
    made = ("Nod", "Blink", "Fix")
    expected = {name: key_co(dog, name) for name in made}
    ext.bridge.shape_keys.remove_keys(dog, lambda name: name in made)
    mirror_in_place(ext, bpy.data.objects[mirrored])
    assert transfer() == {'FINISHED'}
    flip = [1, -1, 1] if mirrored == "Dog" else [1, 1, 1]
    diag = np.linalg.norm(np.ptp(expected["Nod"], axis=0))
    for name in made:
        assert np.abs(key_co(dog, name) * flip - expected[name]).max() < 1e-6 * diag, name

    service = ext.services.transfer_animation
    job = service.prepare(cat, dog, 1, 2, str(tmp_path / "dog.pc2"), ext.services.transfer_scene
                          .options_from_settings(dog.dmorph_transfer))
    assert np.array_equal(job.job.source.F, ext.bridge.mesh.read_mesh(cat).F[:, ::-1])


def test_the_keys_follow_the_target_through_a_rename(ext, scene, tmp_path):
    """Renamed during the run, and a copy of it given its old name, the target
    still gets the keys (found by identity, as the wrap finds its template);
    they went to the copy, and the target got nothing."""
    cat, dog = scene
    service = ext.services.transfer_scene
    job = service.prepare(cat, dog, service.options_from_settings(dog.dmorph_transfer))
    animation = ext.services.transfer_animation.prepare(
        cat, dog, 1, 2, str(tmp_path / "dog.pc2"),
        service.options_from_settings(dog.dmorph_transfer))
    dog.name = "Renamed"
    cat.name = "Puss"
    impostor = dog.copy()
    impostor.data = dog.data.copy()
    impostor.name = "Dog"
    bpy.context.scene.collection.objects.link(impostor)
    before = snapshot(impostor)
    written = service.write(job, service.run(job))
    assert written["target"] == "Renamed"
    assert [kb.name for kb in dog.data.shape_keys.key_blocks] == ["Basis", "Own", "Nod", "Blink",
                                                                   "Fix"]
    assert snapshot(impostor) == before
    # The self-references of the drivers read the target, by the source's old name too.
    nod = dog.data.shape_keys.animation_data.drivers.find('key_blocks["Nod"].value')
    assert nod.driver.variables[0].targets[0].id == dog
    cached = ext.services.transfer_animation.write(animation, ext.services.transfer_animation
                                                   .run(animation))
    assert cached["target"] == "Renamed" and not impostor.modifiers and dog.modifiers
