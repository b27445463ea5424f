# SPDX-License-Identifier: GPL-3.0-or-later
"""A rigged .blend renders the same without the extension.

The rig (a linear slider and a pose-separated one with in-betweens, both
keyframed) is built here with the extension enabled and rendered; a fresh
process with an empty user folder (so no extension, script auto-run off)
opens the saved file and renders the same frames with plain bpy. The PNGs,
decoded, must be pixel-equal.
"""

import json
import os
import subprocess
import sys
import textwrap

import bpy
import numpy as np
import pytest

FRAMES = (1, 3, 5)

CHILD = textwrap.dedent("""
    import json, os, sys
    import bpy

    path, out = sys.argv[1], sys.argv[2]
    bpy.ops.wm.open_mainfile(filepath=path)
    scene = bpy.context.scene
    written = []
    for frame in json.loads(sys.argv[3]):
        scene.frame_set(frame)
        scene.render.filepath = os.path.join(out, f"frame_{frame:04d}.png")
        bpy.ops.render.render(write_still=True)
        written.append(scene.render.filepath)
    report = {"extension_enabled": any("deformation_morph" in a.module
                                       for a in bpy.context.preferences.addons),
              "dmorph_registered": hasattr(bpy.types.Object, "dmorph"),
              "auto_exec": bpy.context.preferences.filepaths.use_scripts_auto_execute,
              "frames": written}
    with open(os.path.join(out, "report.json"), "w") as f:
        json.dump(report, f)
""")


def _pixels(path):
    img = bpy.data.images.load(str(path))
    try:
        w, h = img.size
        px = np.empty(w * h * img.channels, dtype=np.float32)
        img.pixels.foreach_get(px)
        return px.reshape(h, w, img.channels)
    finally:
        bpy.data.images.remove(img)


def _rigged_dog(ext):
    from dmtest import key_values, made_dog

    sliders, rig = ext.services.sliders, ext.services.rig
    ob = made_dog(ext)[0]
    ears_slider = sliders.add_slider(ob, "Ears", model_key="Ears up", mode='POSE')
    ears_slider.samples = 4
    cat_slider = sliders.add_slider(ob, "Cat", model_key="Cat")
    result = rig.build_rig(ob)
    assert any("@" in k for k in result.keys) and "dmorph:Cat" in result.keys
    key_values(ob, {ears_slider.prop_name: ((1, 0.0), (5, 1.0)),
                    cat_slider.prop_name: ((1, 1.0), (5, 0.2))})
    return ob


def test_rigged_file_renders_pixel_equal_without_the_extension(ext, tmp_path):
    render = ext.bridge.render
    rig_file = ext.services.rig_file
    scene = bpy.context.scene
    ob = _rigged_dog(ext)
    scene.frame_start, scene.frame_end = 1, 5
    rig_file.add_camera(scene, np.array(ob.bound_box))
    rig_file.add_light(scene)
    render.configure_engine(scene, "WORKBENCH", resolution=(64, 48))
    scene.render.image_settings.file_format = 'PNG'
    scene.render.image_settings.color_mode = 'RGB'
    path = tmp_path / "dog.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))

    # Rendered here by the extension's operator: every frame of the range and an MP4.
    assert bpy.ops.dmorph.render_animation(directory=str(tmp_path / "here"),
                                           engine='WORKBENCH', video=True) == {'FINISHED'}
    assert sorted(os.listdir(tmp_path / "here")) == [
        "dog.mp4"] + [f"frame_{f:04d}.png" for f in range(1, 6)]
    clip = bpy.data.movieclips.load(str(tmp_path / "here" / "dog.mp4"))
    assert clip.frame_duration == 5 and tuple(clip.size) == (64, 48)
    here = {frame: _pixels(tmp_path / "here" / f"frame_{frame:04d}.png") for frame in FRAMES}

    there_dir = tmp_path / "there"
    there_dir.mkdir()
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    user = tmp_path / "empty-user-resources"
    user.mkdir()
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    run = subprocess.run([sys.executable, str(script), str(path), str(there_dir),
                          json.dumps(FRAMES)], env=env, timeout=300, capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    child = json.loads((there_dir / "report.json").read_text())
    assert not child["extension_enabled"] and not child["dmorph_registered"]
    assert child["auto_exec"] is False
    # The frames differ, so equality cannot come from a still scene.
    assert np.abs(here[1] - here[5]).max() > 0.1
    assert np.abs(here[3] - here[1]).max() > 0.05
    for frame, png in zip(FRAMES, child["frames"]):
        there = _pixels(png)
        assert there.shape == here[frame].shape and there.shape[:2] == (48, 64)
        assert np.array_equal(there, here[frame]), (frame, np.abs(there - here[frame]).max())


def test_render_operator_cycles_cpu_and_errors(ext, tmp_path):
    rig_file = ext.services.rig_file
    scene = bpy.context.scene
    ob = _rigged_dog(ext)
    scene.frame_start = scene.frame_end = 5
    scene.render.resolution_x, scene.render.resolution_y = 32, 24
    with pytest.raises(RuntimeError, match="has no camera"):
        bpy.ops.dmorph.render_animation(directory=str(tmp_path), video=False)
    with pytest.raises(RuntimeError, match="not saved yet"):
        rig_file.add_camera(scene, np.array(ob.bound_box))
        bpy.ops.dmorph.render_animation(directory="//render/", video=False)
    engine = scene.render.engine
    assert bpy.ops.dmorph.render_animation(directory=str(tmp_path / "c"), engine='CYCLES',
                                           samples=1, video=False) == {'FINISHED'}
    assert scene.render.engine == engine          # the scene's own engine given back
    assert os.listdir(tmp_path / "c") == ["frame_0005.png"]
    assert _pixels(tmp_path / "c" / "frame_0005.png").shape[:2] == (24, 32)


def test_output_panel_names_existing_operators(ext):
    import types

    from dmtest import RecordingLayout, uv_sphere
    from deformation_morph.bridge.mesh import new_mesh_object

    V, F = uv_sphere(8, 6)
    ob = new_mesh_object("Template", V, F)
    log = []
    bpy.types.VIEW3D_PT_dmorph_output.draw(types.SimpleNamespace(layout=RecordingLayout(log)),
                                           types.SimpleNamespace(object=ob))
    drawn = {entry[1] for entry in log}
    assert {"dmorph.render_animation", "dmorph.bake_point_cache", "dmorph.bake_clear"} <= drawn
