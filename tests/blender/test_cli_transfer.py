# SPDX-License-Identifier: GPL-3.0-or-later
"""``dmorph transfer SOURCE.blend:Object TARGET.blend:Object --out OUT.blend``,
run as a user runs it (a separate process), on the made cat and dog."""

import json

import bpy
import numpy as np
from dmtest import dmorph, made_cat_and_dog_keys


def keys_of(ob):
    return [kb.name for kb in ob.data.shape_keys.key_blocks]


def test_one_file_and_two_files(ext, tmp_path):
    cat, dog = made_cat_and_dog_keys(ext)
    both = tmp_path / "both.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(both))
    dog_before = {kb.name: np.array([p.co for p in kb.points]) for kb in
                  dog.data.shape_keys.key_blocks}

    r = dmorph("transfer", f"{both}:Cat", f"{both}:Dog", "--out", tmp_path / "one.blend",
               "--quality", "fast", "--keys", "Nod", "Blink", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["keys"] == ["Nod", "Blink"] and report["drivers"] == 2
    assert report["report"]["poses"] == 2

    # Two files: the cat alone (with its control empty), the dog alone.
    bpy.data.objects.remove(bpy.data.objects["Dog"])
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "cat.blend"))
    bpy.ops.wm.open_mainfile(filepath=str(both))
    for name in ("Cat", "Control"):
        bpy.data.objects.remove(bpy.data.objects[name])
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "dog.blend"))
    r = dmorph("transfer", f"{tmp_path / 'cat.blend'}:Cat", f"{tmp_path / 'dog.blend'}:Dog",
               "--out", tmp_path / "two.blend", "--quality", "fast", "--mirror", "plane",
               "--mirror-axis", "y", "--keys", "Nod", "Blink")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"wrote {tmp_path / 'two.blend'}: 4 keys")

    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "one.blend"))
    dog = bpy.data.objects["Dog"]
    assert keys_of(dog) == ["Basis", "Own", "Nod", "Blink"]
    for name in ("Basis", "Own"):   # the target's own keys, bit-identical
        co = np.array([p.co for p in dog.data.shape_keys.key_blocks[name].points])
        assert np.array_equal(co, dog_before[name])
    nod = dog.data.shape_keys.animation_data.drivers[0].driver.variables[0].targets[0]
    assert nod.id == dog

    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "two.blend"))
    dog = bpy.data.objects["Dog"]
    assert keys_of(dog) == ["Basis", "Own", "Nod.L", "Nod.R", "Blink.L", "Blink.R"]
    assert "Cat" not in bpy.data.objects                        # the source was not kept
    control = bpy.data.objects["Control"]                       # ... what its drivers read was
    assert bpy.context.scene in control.users_scene
    blink = [fc for fc in dog.data.shape_keys.animation_data.drivers
             if fc.data_path == 'key_blocks["Blink.L"].value'][0]
    assert blink.driver.variables[0].targets[0].id == control


def test_bad_input_exits_2_and_writes_nothing(ext, tmp_path):
    cat, dog = made_cat_and_dog_keys(ext)
    cat.shape_key_clear()
    path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    out = tmp_path / "out.blend"
    r = dmorph("transfer", f"{path}:Cat", f"{path}:Dog", "--out", out, "--quality", "fast")
    assert r.returncode == 2 and "'Cat' has no shape keys" in r.stderr, r.stderr
    r = dmorph("transfer", f"{path}:Cat", f"{path}:Wolf", "--out", out)
    assert r.returncode == 2 and "no object named 'Wolf'" in r.stderr, r.stderr
    assert not out.exists()
