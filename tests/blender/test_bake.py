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
