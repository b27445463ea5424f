# SPDX-License-Identifier: GPL-3.0-or-later
"""A saved rig plays without the extension.

The slider values are plain custom properties and the drivers are AVERAGE
drivers, so a fresh Blender with the extension *not* installed and script
auto-run off must evaluate exactly the mesh the building process evaluated.
"""

import importlib
import json
import os
import subprocess
import sys
import textwrap

import bpy
import numpy as np

RIG = "bl_ext.dev.deformation_morph"
FRAMES = (1, 12, 24, 37, 48)

CHILD = textwrap.dedent("""
    import json, sys
    import bpy
    import numpy as np

    path, out = sys.argv[1], sys.argv[2]
    bpy.ops.wm.open_mainfile(filepath=path)
    ob = bpy.data.objects["Template"]
    report = {
        "extension_enabled": any("deformation_morph" in a.module
                                 for a in bpy.context.preferences.addons),
        "dmorph_registered": hasattr(bpy.types.Object, "dmorph"),
        "auto_exec": bpy.context.preferences.filepaths.use_scripts_auto_execute,
        "frames": {},
    }
    for frame in json.loads(sys.argv[3]):
        bpy.context.scene.frame_set(frame)
        depsgraph = bpy.context.evaluated_depsgraph_get()
        evaluated = ob.evaluated_get(depsgraph)
        me = evaluated.to_mesh()
        co = np.empty(3 * len(me.vertices), dtype=np.float32)
        me.vertices.foreach_get("co", co)
        evaluated.to_mesh_clear()
        report["frames"][str(frame)] = co.tolist()
    with open(out, "w") as f:
        json.dump(report, f)
""")


def evaluated_at(ob, frame):
    bpy.context.scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = ob.evaluated_get(depsgraph)
    me = evaluated.to_mesh()
    co = np.empty(3 * len(me.vertices), dtype=np.float32)
    me.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    return co


def test_saved_rig_plays_in_a_fresh_process_without_the_extension(ext, tmp_path):
    mesh_io = importlib.import_module(f"{RIG}.bridge.mesh")
    keys = importlib.import_module(f"{RIG}.bridge.shape_keys")
    sliders = importlib.import_module(f"{RIG}.operators.sliders")

    bpy.ops.mesh.primitive_uv_sphere_add(segments=20, ring_count=10)
    ob = bpy.context.object
    ob.name = "Template"
    V = mesh_io.read_vertices(ob)
    x, y, z = V.T
    keys.ensure_basis(ob)
    keys.write_key(ob, "Stretch", np.stack([x * (1 + 0.4 * z), y, 1.5 * z + 0.2 * x * x], 1))
    keys.write_key(ob, "Lean", np.stack([x + 0.5 * z * z, y - 0.2 * x, z], 1))
    sliders.add_slider(ob, model_key="Stretch")
    lean = sliders.add_slider(ob, model_key="Lean")
    lean.field, lean.axis, lean.ramp_low, lean.ramp_high = 'AXIS', 'Z', 0.2, 0.8
    bpy.ops.dmorph.rig_build()

    for frame, stretch, lean_value in ((1, 0.0, 1.0), (48, 1.0, 0.0)):
        ob["dm_Stretch"], ob["dm_Lean"] = stretch, lean_value
        ob.keyframe_insert('["dm_Stretch"]', frame=frame)
        ob.keyframe_insert('["dm_Lean"]', frame=frame)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 48
    here = {frame: evaluated_at(ob, frame) for frame in FRAMES}
    # The frames differ, so equal results cannot come from a rig that does nothing.
    assert np.abs(here[1] - here[48]).max() > 0.1
    assert np.abs(here[24] - here[1]).max() > 0.01

    path = tmp_path / "rig.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    out = tmp_path / "child.json"
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    user = tmp_path / "empty-user-resources"
    user.mkdir()
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    subprocess.run([sys.executable, str(script), str(path), str(out), json.dumps(FRAMES)],
                   env=env, check=True, timeout=120, capture_output=True)
    child = json.loads(out.read_text())
    assert not child["extension_enabled"] and not child["dmorph_registered"]
    assert child["auto_exec"] is False
    for frame in FRAMES:
        there = np.array(child["frames"][str(frame)], dtype=np.float32)
        assert np.array_equal(there, here[frame]), frame
