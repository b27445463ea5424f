# SPDX-License-Identifier: GPL-3.0-or-later
"""PC2 bake of a rig whose non-linear sliders move at once: the exact morph
per frame, played by a Mesh Cache modifier, with or without the extension."""

import struct

import bpy
import numpy as np
import pytest

from deformation_morph.bridge.mesh import evaluated_vertices
from dmtest import key_values, made_dog, play_without_extension

FRAMES = range(1, 10)

@pytest.fixture
def dog(ext):
    """A dog with a pose-separated ear slider and a per-triangle "Cat" slider
    (4 samples each: ω = 0, 1/3, 2/3, 1), keyframed to move together."""
    ob, V, _, V_cat = made_dog(ext)
    bpy.context.view_layer.objects.active = ob
    for name, key, mode in (("Ears", "Ears up", 'POSE'), ("Cat", "Cat", 'TRIANGLE')):
        slider = ext.services.sliders.add_slider(ob, name, model_key=key, mode=mode)
        slider.samples = 4
    assert bpy.ops.dmorph.rig_build() == {'FINISHED'}, ob.dmorph.status
    # Frame 5: the ears at a sample (1/3), the cat at rest; frame 9: the ears
    # at 1 and the cat half-way (between samples); in between both move.
    key_values(ob, {"dm_Ears": ((1, 0.0), (5, 1 / 3), (9, 1.0)),
                    "dm_Cat": ((1, 0.0), (5, 0.0), (9, 0.5))}, bpy.context.scene)
    return ob, V, V_cat


def test_bake_is_the_exact_morph_and_the_modifier_plays_it(ext, dog, tmp_path):
    bake = ext.services.bake
    parts = ext.core.parts
    rig = ext.services.rig
    keys = ext.bridge.shape_keys
    ob, V, V_cat = dog
    rig_frames = {f: evaluated_vertices(ob, f) for f in FRAMES}   # the shape keys' hat mix

    path = tmp_path / "dog.pc2"
    result = bake.bake_point_cache(ob, str(path), 1, 9)
    X = result.positions
    assert X.shape == (9, len(V), 3) and list(result.frames) == list(FRAMES)
    assert sorted(result.muted) == sorted(k for k in keys.key_names(ob) if k.startswith("dmorph:"))
    assert all(ob.data.shape_keys.key_blocks[k].mute for k in result.muted)
    assert ob.modifiers[0].type == 'MESH_CACHE' and ob.modifiers[0].cache_format == 'PC2'
    diag = np.linalg.norm(V.max(0) - V.min(0))
    V, F, _ = rig.read_template(ob)   # the Basis as Blender holds it (float32 values)

    # Where the rig is exact, so is the bake: frame 1 the rest pose, frame 5
    # the ear slider at its sample 1/3 (the in-between key) with the cat at 0.
    assert np.abs(X[0] - V).max() < 1e-12 * diag
    assert np.abs(X[4] - rig_frames[5]).max() < 1e-5 * diag
    # Frame 9: the ears at 1 plus the per-triangle cat at ω = 0.5 exactly,
    # solved here straight through the core.
    cat_half = parts.Morpher(V, F, V_cat).blend_function("triangle")(0.5)
    ears_up = keys.read_key(ob, "dmorph:Ears@3")
    assert np.abs(X[8] - (ears_up + cat_half - V)).max() < 1e-6 * diag
    # Between samples the hat mix is not the exact morph; the bake is.
    gap = max(np.abs(X[f - 1] - rig_frames[f]).max() for f in (7, 8, 9))
    print(f"\nbake vs shape-key mix between samples: {gap / diag:.2%} of the diagonal")
    assert gap > 1e-3 * diag, gap

    # The Mesh Cache modifier plays the file: the evaluated mesh is the bake.
    for f in FRAMES:
        assert np.array_equal(evaluated_vertices(ob, f), X[f - 1].astype(np.float32)), f

    # Clearing gives the rig back.
    assert bake.clear_bake(ob)
    assert not ob.modifiers and not any(ob.data.shape_keys.key_blocks[k].mute
                                        for k in result.muted)
    assert np.array_equal(evaluated_vertices(ob, 7), rig_frames[7])


def test_baked_file_plays_in_a_fresh_process_without_the_extension(ext, dog, tmp_path):
    ob, V, _ = dog
    blend = tmp_path / "dog.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    assert bpy.ops.dmorph.bake_point_cache() == {'FINISHED'}, ob.dmorph.status
    assert ob.modifiers[0].filepath == "//Dog.pc2" and (tmp_path / "Dog.pc2").is_file()
    here = {f: evaluated_vertices(ob, f) for f in FRAMES}
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    child, there = play_without_extension(tmp_path, blend, "Dog", FRAMES)
    assert child["dmorph_registered"] is False
    for f in FRAMES:
        assert np.array_equal(there[f], here[f]), f


def test_pc2_round_trip_and_header(ext, tmp_path):
    pc = ext.bridge.pointcache
    rng = np.random.default_rng(3)
    P = rng.normal(size=(5, 7, 3))
    path = str(tmp_path / "x.pc2")
    pc.write_pc2(path, P, start_frame=12, sample_rate=0.5)
    raw = open(path, "rb").read()
    assert raw[:12] == b"POINTCACHE2\0"
    assert struct.unpack("<iiffi", raw[12:32]) == (1, 7, 12.0, 0.5, 5)
    assert len(raw) == 32 + 5 * 7 * 3 * 4
    back, start, rate = pc.read_pc2(path)
    assert (start, rate) == (12.0, 0.5)
    assert np.array_equal(back, P.astype(np.float32))
    with open(path, "r+b") as f:
        f.truncate(40)
    with pytest.raises(pc.PointCacheError, match="header announces"):
        pc.read_pc2(path)
    with pytest.raises(pc.PointCacheError, match="NaN"):
        pc.write_pc2(path, np.full((1, 2, 3), np.nan))
    with pytest.raises(pc.PointCacheError, match="not a PC2"):
        (tmp_path / "y.pc2").write_bytes(b"x" * 40)
        pc.read_pc2(str(tmp_path / "y.pc2"))


def test_bake_errors_name_the_problem(ext, dog, tmp_path):
    bake = ext.services.bake
    rig = ext.services.rig
    ob = dog[0]
    with pytest.raises(rig.RigError, match="frame range 5..2 is empty"):
        bake.bake_point_cache(ob, str(tmp_path / "a.pc2"), 5, 2)
    with pytest.raises(rig.RigError, match="does not exist"):
        bake.bake_point_cache(ob, str(tmp_path / "no" / "a.pc2"), 1, 2)
    with pytest.raises(rig.RigError, match="not saved yet"):
        bake.bake_point_cache(ob, "//a.pc2", 1, 2)
    assert not ob.modifiers                      # nothing written on errors


@pytest.fixture
def linear_dog(ext):
    """The dog with two linear sliders ("Cat", "Ears"), its rig built: the
    rig's shape-key mix is then the exact morph at every value, so a bake
    must equal what the rig plays at every frame."""
    ob, V, _, _ = made_dog(ext)
    bpy.context.view_layer.objects.active = ob
    ext.services.sliders.add_slider(ob, "Cat", model_key="Cat")
    ext.services.sliders.add_slider(ob, "Ears", model_key="Ears up")
    assert bpy.ops.dmorph.rig_build() == {'FINISHED'}, ob.dmorph.status
    bpy.context.scene.frame_start, bpy.context.scene.frame_end = 1, 9
    return ob


def assert_bake_plays_the_rig(ext, ob, tmp_path):
    diag = np.linalg.norm(np.ptp(ext.bridge.mesh.read_vertices(ob), axis=0))
    rig_frames = {f: evaluated_vertices(ob, f) for f in FRAMES}
    bpy.context.scene.frame_set(4)
    result = ext.services.bake.bake_point_cache(ob, str(tmp_path / "a.pc2"), 1, 9)
    assert bpy.context.scene.frame_current == 4          # given back
    for f in FRAMES:
        assert np.abs(result.positions[f - 1] - rig_frames[f]).max() < 1e-6 * diag, f
    return result, rig_frames


def test_a_slider_set_by_a_driver_or_nla_strips_is_baked_as_the_rig_plays_it(ext, linear_dog,
                                                                              tmp_path):
    """The slider's value comes from a driver (an empty's height) or from an
    action pushed down to an NLA strip: no F-curve of the object's active
    action holds it, and a bake that read only those took its value now as
    constant over the range (0.23 of the dog's size off at frame 1)."""
    ob = linear_dog
    control = bpy.data.objects.new("Control", None)
    bpy.context.scene.collection.objects.link(control)
    control.keyframe_insert("location", index=2, frame=1)
    control.location.z = 1.0
    control.keyframe_insert("location", index=2, frame=9)
    fcurve = ob.driver_add('["dm_Cat"]')
    var = fcurve.driver.variables.new()
    var.type = 'TRANSFORMS'
    var.targets[0].id = control
    var.targets[0].transform_type = 'LOC_Z'
    fcurve.driver.expression = var.name
    result, rig_frames = assert_bake_plays_the_rig(ext, ob, tmp_path)
    assert np.abs(rig_frames[9] - rig_frames[1]).max() > 0.1          # it moves
    assert result.omegas["Cat"][0] == 0.0 and result.omegas["Cat"][-1] == pytest.approx(1.0)
    ext.services.bake.clear_bake(ob)

    ob.driver_remove('["dm_Cat"]')
    ob["dm_Cat"] = 0.0
    key_values(ob, {"dm_Ears": ((1, 0.0), (9, 1.0))})
    action = ob.animation_data.action
    ob.animation_data.nla_tracks.new().strips.new("ears", 1, action)
    ob.animation_data.action = None
    result, _ = assert_bake_plays_the_rig(ext, ob, tmp_path)
    assert result.omegas["Ears"][0] == 0.0 and result.omegas["Ears"][-1] == pytest.approx(1.0)


def test_a_muted_rig_key_is_left_out_and_stays_muted(ext, linear_dog, tmp_path):
    """The user muted the "Cat" slider's key: the rig plays the ears alone, so
    must the bake; Clear Bake unmutes what the bake muted, not the user's key."""
    ob = linear_dog
    bake = ext.services.bake
    key_values(ob, {"dm_Cat": ((1, 0.0), (9, 1.0)), "dm_Ears": ((1, 1.0), (9, 0.0))})
    blocks = ob.data.shape_keys.key_blocks
    blocks["dmorph:Cat"].mute = True
    result, _ = assert_bake_plays_the_rig(ext, ob, tmp_path)
    assert result.muted == ["dmorph:Ears"]
    assert any("slider 'Cat' is left out of the bake" in w for w in result.warnings)
    again, _ = assert_bake_plays_the_rig(ext, ob, tmp_path)     # a re-bake knows its own mutes
    assert again.muted == [] and not any("'Ears'" in w for w in again.warnings)
    ob.dmorph.sliders["Ears"].name = "Lugs"                # renamed while baked
    assert bake.clear_bake(ob)
    assert blocks["dmorph:Cat"].mute and not blocks["dmorph:Lugs"].mute
    assert bake.BAKE_MUTED not in ob.data.shape_keys.keys()


def test_a_sampled_slider_muted_in_part_is_refused(ext, dog, tmp_path):
    ob = dog[0]
    blocks = ob.data.shape_keys.key_blocks
    blocks["dmorph:Ears@1"].mute = True
    with pytest.raises(ext.services.rig.RigError,
                       match="slider 'Ears' of 'Dog': its rig keys dmorph:Ears@1 are muted and "
                             "the others not"):
        ext.services.bake.bake_point_cache(ob, str(tmp_path / "a.pc2"), 1, 9)
    assert not ob.modifiers and not (tmp_path / "a.pc2").exists()
    assert [kb.name for kb in blocks if kb.mute] == ["dmorph:Ears@1"]


def test_a_template_sharing_its_mesh_is_refused(ext, linear_dog, tmp_path):
    """A linked duplicate plays the same rig keys (they are the mesh's): the
    bake muted them and froze the duplicate at rest (0.23 off at frame 9)."""
    ob = linear_dog
    key_values(ob, {"dm_Cat": ((1, 0.0), (9, 1.0))})
    twin = ob.copy()
    bpy.context.scene.collection.objects.link(twin)
    plays = evaluated_vertices(twin, 9)
    cache = tmp_path / "a.pc2"
    with pytest.raises(ext.services.rig.RigError,
                       match=r"the template 'Dog' shares its mesh 'Dog' with Dog.001: the bake "
                             r"mutes the rig's keys of that mesh"):
        ext.services.bake.bake_point_cache(ob, str(cache), 1, 9)
    assert not cache.exists() and not ob.modifiers
    assert not any(kb.mute for kb in ob.data.shape_keys.key_blocks)
    assert np.array_equal(evaluated_vertices(twin, 9), plays)


def test_a_key_of_the_users_in_effect_is_named(ext, linear_dog, tmp_path):
    """The dog's own key "Ears up" at 1 while the rig plays: the cache
    overwrites it, so the baked file plays without it (0.29 off at frame 9),
    which a warning now says; a key at 0, unanimated, moves nothing and is
    not named."""
    ob = linear_dog
    key_values(ob, {"dm_Cat": ((1, 0.0), (9, 1.0))})
    ob.data.shape_keys.key_blocks["Ears up"].value = 1.0
    bake = ext.services.bake
    result = bake.bake_point_cache(ob, str(tmp_path / "a.pc2"), 1, 9)
    assert any("'Dog': its shape keys Ears up (not the rig's) move it now or are animated"
               in w for w in result.warnings), result.warnings
    assert not any("Cat (not" in w or ", Cat" in w for w in result.warnings)
    bake.clear_bake(ob)
    ob.data.shape_keys.key_blocks["Ears up"].value = 0.0
    result = bake.bake_point_cache(ob, str(tmp_path / "a.pc2"), 1, 9)
    assert not any("not the rig's" in w for w in result.warnings), result.warnings
