# SPDX-License-Identifier: GPL-3.0-or-later
"""The rig and render verbs, run as a user runs them: separate processes,
files in, a .blend, PNG frames and an MP4 out."""

import json

import bpy
import numpy as np
import pytest

from deformation_morph.bridge.mesh import evaluated_vertices
from deformation_morph.core import meshfile
from deformation_morph.core.primitives import CAT, DOG, HORSE, creature
from dmtest import dmorph, write_obj_unchecked


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    V, F = creature(CAT, resolution=1)
    meshfile.write_mesh(d / "cat.obj", V, F)
    V_horse, _ = creature(HORSE, resolution=1)
    meshfile.write_mesh(d / "horse.ply", V_horse, F)
    V_dog, F_dog = creature(DOG, resolution=1)
    V_up, _ = creature(DOG, resolution=1, ear_angle=5.0)
    meshfile.write_mesh(d / "dog.obj", V_dog, F_dog)
    meshfile.write_mesh(d / "dog_up.off", V_up, F_dog)
    V_other, F_other = creature(CAT, resolution=2)
    meshfile.write_mesh(d / "fine_cat.obj", V_other, F_other)
    V_nan = V_horse.copy()
    V_nan[3, 1] = np.nan
    write_obj_unchecked(d / "nan.obj", V_nan, F)
    (d / "empty.obj").write_text("")
    (d / "broken.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                  "end_header\n0\n")
    (d / "text.blend").write_text("not a blend file\n")
    # The dog's ears as parts and their roots as a conjunction, as the demo makes them.
    moved = np.linalg.norm(V_up - V_dog, axis=1)
    ears = moved > 0.25 * moved.max()
    groups = {"part.ear_l": np.flatnonzero(ears & (V_dog[:, 1] > 0)).tolist(),
              "part.ear_r": np.flatnonzero(ears & (V_dog[:, 1] < 0)).tolist(),
              "blend.ear_root": np.flatnonzero((moved > 1e-9) & ~ears).tolist()}
    spec = {"template": "dog.obj", "object": "Dog", "models": {"Up": "dog_up.off"},
            "groups": groups, "camera": True, "light": True,
            "sliders": [{"name": "Ears", "model": "Up", "mode": "pose", "samples": 5,
                         "keyframes": [[1, 0.0], [5, 1.0]]}]}
    (d / "dog.json").write_text(json.dumps(spec))
    return d, V, F, V_horse, V_dog, V_up


def test_rig_from_models_plays_the_morph_and_renders(files, tmp_path):
    d, V, F, V_horse, _, _ = files
    toml = tmp_path / "cat.toml"
    toml.write_text(f'template = "{d / "cat.obj"}"\nobject = "Cat"\nframes = [1, 3]\n'
                    '[[sliders]]\nmodel = "Horse"\nkeyframes = [[1, 0.0], [3, 1.0]]\n')
    out = tmp_path / "cat.blend"
    r = dmorph("rig", "--spec", toml, "--models", f"Horse={d / 'horse.ply'}", "--out", out,
               "--camera", "--light", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)                     # stdout is only the report
    assert report["keys"] == ["dmorph:Horse"] and report["frames"] == [1, 3]
    assert report["camera"] is True
    bpy.ops.wm.open_mainfile(filepath=str(out))
    ob = bpy.data.objects["Cat"]
    assert [k.name for k in ob.data.shape_keys.key_blocks] == ["Basis", "Horse", "dmorph:Horse"]
    assert np.allclose(evaluated_vertices(ob, 1), V, atol=1e-5)
    # The linear slider at ω = 1 with exact matrices is the horse.
    assert np.allclose(evaluated_vertices(ob, 3), V_horse, atol=1e-4)
    assert bpy.context.scene.camera is not None

    frames = tmp_path / "frames"
    r = dmorph("render", out, "--out", frames, "--size", "48x32", "--video", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert [p.rsplit("/", 1)[1] for p in report["frames"]] == [
        "frame_0001.png", "frame_0002.png", "frame_0003.png"]
    assert (frames / "cat.mp4").read_bytes()[4:8] == b"ftyp"
    assert "[100%]" in r.stderr and "3/4 frame 3" in r.stderr       # the progress line
    first, last = (bpy.data.images.load(str(frames / f"frame_000{k}.png")) for k in (1, 3))
    a, b = (np.array(img.pixels[:]) for img in (first, last))
    assert tuple(first.size) == (48, 32)
    assert a.std() > 0.01 and np.abs(a - b).mean() > 1e-3           # a creature, morphing


def test_rig_pose_slider_from_json_groups_and_render_range(files, tmp_path):
    d, _, _, _, V_dog, V_up = files
    out = tmp_path / "dog.blend"
    r = dmorph("rig", "--spec", d / "dog.json", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout and "'Dog'" in r.stdout
    bpy.ops.wm.open_mainfile(filepath=str(out))
    ob = bpy.data.objects["Dog"]
    keys = [k.name for k in ob.data.shape_keys.key_blocks]
    assert [k for k in keys if k.startswith("dmorph:Ears@")] == [
        f"dmorph:Ears@{k}" for k in range(1, 5)]    # sample 0 is the Basis
    assert {g.name for g in ob.vertex_groups} >= {"part.ear_l", "part.ear_r", "blend.ear_root"}
    assert np.allclose(evaluated_vertices(ob, 5), V_up, atol=1e-4)
    # Half-way the ears have turned, not shrunk: their length is kept.
    mid = evaluated_vertices(ob, 3)
    moved = np.linalg.norm(V_up - V_dog, axis=1)
    ear = np.flatnonzero(moved > 0.25 * moved.max())
    spread = [np.linalg.norm(X[ear] - X[ear].mean(0), axis=1).mean() for X in (V_dog, mid)]
    assert spread[1] == pytest.approx(spread[0], rel=0.05)

    r = dmorph("render", out, "--out", tmp_path / "f", "--frames", "2-3", "--size", "32x24",
               "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (tmp_path / "f").iterdir()) == [
        "frame_0002.png", "frame_0003.png"]
    assert "[" not in r.stderr.replace("[ERROR]", "")                  # --quiet


@pytest.mark.parametrize("case, message", [
    ("missing template", "no such file"),
    ("empty model", "has no vertices"),
    ("unreadable model", "broken.ply"),
    ("NaN model", "NaN or infinite"),
    ("vertex count", "has 3106 vertices, the template"),
    ("no NAME=", "give NAME=FILE"),
    ("not .blend", "must be a .blend"),
    ("unknown model", "is not among the models"),
    ("bad spec key", "unknown key(s) ['colour']"),
    ("missing group", "which [groups] does not define"),
    ("bad toml", "cannot be read as TOML"),
    ("bad frames", "frames must be two numbers"),
    ("bad samples", "samples must be a number"),
    # Its key would have been the rig's rest shape: the template's replaced by the horse.
    ("model called Basis", "a model is called 'Basis', the name of the template's rest shape"),
])
def test_rig_bad_input_exits_2(files, tmp_path, case, message):
    d = files[0]
    out = tmp_path / "o.blend"
    args = [d / "cat.obj", "--models", f"Horse={d / 'horse.ply'}", "--out", out]
    if case == "missing template":
        args[0] = d / "gone.obj"
    elif case == "empty model":
        args[2] = f"Horse={d / 'empty.obj'}"
    elif case == "unreadable model":
        args[2] = f"Horse={d / 'broken.ply'}"
    elif case == "NaN model":
        args[2] = f"Horse={d / 'nan.obj'}"
    elif case == "vertex count":
        args[2] = f"Horse={d / 'fine_cat.obj'}"
    elif case == "model called Basis":
        args[2] = f"Basis={d / 'horse.ply'}"
    elif case == "no NAME=":
        args[2] = str(d / "horse.ply")
    elif case == "not .blend":
        args[-1] = tmp_path / "o.obj"
    else:
        spec = tmp_path / ("s.toml" if case == "bad toml" else "s.json")
        spec.write_text({
            "unknown model": json.dumps({"sliders": [{"model": "Zebra"}]}),
            "bad spec key": json.dumps({"colour": "red"}),
            "missing group": json.dumps({"sliders": [{"model": "Horse", "field": "part",
                                                      "part": "part.head"}]}),
            "bad toml": "sliders = [[[\n",
            "bad frames": json.dumps({"frames": [1]}),
            "bad samples": json.dumps({"sliders": [{"model": "Horse", "samples": "many"}]}),
            }[case])
        args += ["--spec", spec]
    r = dmorph("rig", *args)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert message in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_render_bad_input_exits_2(files, tmp_path):
    d = files[0]
    for blend, extra, message in ((d / "gone.blend", (), "no such file"),
                                  (d / "text.blend", (), "is not a .blend file"),
                                  (d / "text.blend", ("--frames", "5-2"), "range is empty"),
                                  (d / "text.blend", ("--size", "big"), "give WxH")):
        r = dmorph("render", blend, "--out", tmp_path / "f", *extra)
        assert r.returncode == 2, (blend, extra, r.stderr)
        assert message in r.stderr, r.stderr
    # A .blend without a camera: rig without --camera.
    out = tmp_path / "nocam.blend"
    assert dmorph("rig", d / "cat.obj", "--models", f"Horse={d / 'horse.ply'}",
                  "--out", out).returncode == 0
    r = dmorph("render", out, "--out", tmp_path / "f")
    assert r.returncode == 2 and "has no camera" in r.stderr, r.stderr


def test_rig_bake_writes_a_point_cache_the_file_plays(files, tmp_path):
    from deformation_morph.bridge.pointcache import read_pc2

    d = files[0]
    out = tmp_path / "dog.blend"
    r = dmorph("rig", "--spec", d / "dog.json", "--out", out, "--bake", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["bake"] == str(tmp_path / "dog.pc2")
    P, start, rate = read_pc2(report["bake"])
    assert P.shape[0] == 5 and (start, rate) == (1.0, 1.0)
    bpy.ops.wm.open_mainfile(filepath=str(out))
    ob = bpy.data.objects["Dog"]
    assert ob.modifiers[0].type == 'MESH_CACHE' and ob.modifiers[0].filepath == "//dog.pc2"
    assert all(k.mute for k in ob.data.shape_keys.key_blocks if k.name.startswith("dmorph:"))
    for frame in (1, 3, 5):
        assert np.array_equal(evaluated_vertices(ob, frame).astype(np.float32), P[frame - 1]), frame


def test_verbs_inside_blender_through_the_registered_command(ext, files, tmp_path):
    """What ``blender --command dmorph`` calls: commands.execute with the
    arguments; the rig verb then uses the extension it runs in."""
    commands = ext.commands
    d = files[0]
    out = tmp_path / "cat.blend"
    assert commands.execute(["check", str(d / "cat.obj")]) == 0
    assert commands.execute(["check", str(d / "nan.obj")]) == 2
    assert commands.execute(["rig", str(d / "cat.obj"), "--models",
                             f"Horse={d / 'horse.ply'}", "--out", str(out)]) == 0
    assert commands.execute(["rig", str(d / "cat.obj"), "--models",
                             f"Horse={d / 'fine_cat.obj'}", "--out", str(out)]) == 2
    assert commands.execute(["rig", "--help"]) == 0
    bpy.ops.wm.open_mainfile(filepath=str(out))
    assert "dmorph:Horse" in bpy.data.objects["cat"].data.shape_keys.key_blocks


def test_rig_and_render_on_shared_data(tmp_path):
    """Sumner's horse with two of its poses (one face array) as sliders."""
    from dmtest import shared_data

    horse = shared_data("sumner_deftransfer", "horse")
    spec = {"template": str(horse / "horse-reference.obj"), "object": "Horse",
            "models": {"Pose1": str(horse / "horse-01.obj"),
                       "Pose2": str(horse / "horse-02.obj")},
            "camera": True, "light": True,
            "sliders": [{"model": "Pose1", "keyframes": [[1, 0.0], [3, 1.0]]},
                        {"model": "Pose2", "field": "axis", "axis": "Z", "ramp": [0.3, 0.7],
                         "keyframes": [[1, 0.0], [2, 0.5], [3, 0.0]]}]}
    (tmp_path / "horse.json").write_text(json.dumps(spec))
    out = tmp_path / "horse.blend"
    r = dmorph("rig", "--spec", tmp_path / "horse.json", "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["keys"] == ["dmorph:Pose1", "dmorph:Pose2"]
    r = dmorph("render", out, "--out", tmp_path / "f", "--frames", "3", "--size", "32x24")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "f" / "frame_0003.png").stat().st_size > 0
    bpy.ops.wm.open_mainfile(filepath=str(out))
    ob = bpy.data.objects["Horse"]
    reference = meshfile.read_mesh(horse / "horse-reference.obj").V
    pose1 = meshfile.read_mesh(horse / "horse-01.obj").V
    diag = np.linalg.norm(np.ptp(reference, axis=0))
    # Frame 1 the reference; frame 3 Pose1 alone at 1, which exact matrices
    # reproduce; frame 2 half of Pose1 and a ramped half of Pose2.
    assert np.abs(evaluated_vertices(ob, 1) - reference).max() < 1e-6 * diag
    assert np.abs(evaluated_vertices(ob, 3) - pose1).max() < 1e-4 * diag
    mid = evaluated_vertices(ob, 2)
    assert np.abs(mid - reference).max() > 1e-3 * diag and np.abs(mid - pose1).max() > 1e-3 * diag


def test_blend_objects_as_meshes_and_cycles_render(files, tmp_path):
    """A rig's object read back from its .blend (check, and as a rig template),
    and the render verb on Cycles (CPU)."""
    d = files[0]
    first = tmp_path / "first.blend"
    assert dmorph("rig", d / "cat.obj", "--models", f"Horse={d / 'horse.ply'}", "--out", first,
                  "--camera").returncode == 0
    r = dmorph("check", f"{first}:cat", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)[0]["vertices"] == len(files[1])
    r = dmorph("check", f"{first}:Horse")
    assert r.returncode == 2 and "has no object named 'Horse'" in r.stderr, r.stderr
    second = tmp_path / "second.blend"
    r = dmorph("rig", f"{first}:cat", "--models", f"Horse={d / 'horse.ply'}", "--out", second,
               "--camera", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["object"] == "cat"
    r = dmorph("render", second, "--out", tmp_path / "c", "--engine", "cycles", "--samples", "1",
               "--size", "16x12", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["engine"] == "CYCLES" and len(report["frames"]) == 1
