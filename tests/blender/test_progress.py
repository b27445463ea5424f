# SPDX-License-Identifier: GPL-3.0-or-later
"""The operators that can take a while (Build Rig, Bake, Analyze, Compute
Ramps, Render Animation; Replace in Image in test_replace.py) show Blender's progress and a
status-bar line: ``progress_begin``, several ``progress_update`` in order,
``progress_end``, seen through a wrapper of the real window manager; and
their services report more than one step through ``progress(fraction,
message)``."""

import bpy
import pytest

from dmtest import assert_progress_shown, made_dog


def assert_steps(steps, at_least):
    """What a service reported: fractions rising from 0 to 1, a message each."""
    fractions = [f for f, _ in steps]
    assert len(steps) >= at_least, steps
    assert fractions == sorted(fractions) and fractions[0] == 0.0, steps
    assert abs(fractions[-1] - 1.0) < 1e-9, steps
    assert all(isinstance(m, str) and m for _, m in steps), steps


@pytest.fixture
def dog(ext):
    """The made dog with three sliders: two linear (solved in one batch), one
    pose-separated (sampled)."""
    ob, V, _, _ = made_dog(ext)
    bpy.context.view_layer.objects.active = ob
    sliders = ext.services.sliders
    sliders.add_slider(ob, "Ears", model_key="Ears up")
    sliders.add_slider(ob, "Cat", model_key="Cat")
    pose = sliders.add_slider(ob, "Ears pose", model_key="Ears up", mode='POSE')
    pose.samples = 3
    return ob


def test_build_rig_reports_each_slider(ext, dog):
    steps = []
    result = ext.services.rig.build_rig(dog, progress=lambda f, m: steps.append((f, m)))
    assert len(result.keys) >= 3
    # Start, the linear batch, the sampled slider, then each slider's keys written.
    assert_steps(steps, 3 + len(dog.dmorph.sliders))
    assert any("'Ears pose'" in m and "sampled" in m for _, m in steps), steps
    assert sum("written" in m for _, m in steps) == len(dog.dmorph.sliders), steps


def test_build_rig_operator_shows_progress(ext, dog, window_manager):
    assert bpy.ops.dmorph.rig_build() == {'FINISHED'}, dog.dmorph.status
    assert_progress_shown(window_manager.calls, at_least=5)


def test_bake_operator_shows_progress(ext, dog, window_manager, tmp_path):
    scene = bpy.context.scene
    ext.services.sliders.set_slider_value(dog, "Ears pose", 0.5)
    ext.services.sliders.set_slider_value(dog, "Cat", 0.3)
    scene.frame_start, scene.frame_end = 1, 3
    result = bpy.ops.dmorph.bake_point_cache(filepath=str(tmp_path / "dog.pc2"))
    assert result == {'FINISHED'}, dog.dmorph.status
    values = assert_progress_shown(window_manager.calls, at_least=4)
    assert values[-1] == 100


def test_bake_service_reports_steps(ext, dog, tmp_path):
    ext.services.sliders.set_slider_value(dog, "Ears pose", 0.5)
    ext.services.sliders.set_slider_value(dog, "Cat", 0.3)
    steps = []
    ext.services.bake.bake_point_cache(dog, str(tmp_path / "dog.pc2"), 1, 2,
                                       progress=lambda f, m: steps.append((f, m)))
    assert_steps(steps, 4)


def test_analysis_operator_shows_progress(ext, dog, window_manager, tmp_path):
    settings = dog.dmorph_analysis
    settings.make_scatter = True
    settings.directory = str(tmp_path / "analysis")
    assert bpy.ops.dmorph.analysis_run() == {'FINISHED'}, settings.status
    values = assert_progress_shown(window_manager.calls, at_least=4)
    assert values[-1] == 100


def test_ramps_operator_shows_progress(ext, dog, window_manager):
    assert bpy.ops.dmorph.ramps_compute() == {'FINISHED'}, dog.dmorph.status
    values = assert_progress_shown(window_manager.calls, at_least=3)
    assert values[-1] == 100


def test_a_refused_run_still_ends_the_progress(ext, dog, window_manager):
    """A failed run takes the progress bar down too (and writes nothing)."""
    dog.dmorph.sliders["Cat"].model_key = "No such key"
    with pytest.raises(RuntimeError, match="no shape key 'No such key'"):
        bpy.ops.dmorph.rig_build()
    assert window_manager.calls[0] == ("begin", 0, 100) and window_manager.calls[-1] == ("end",), window_manager.calls
    assert dog.dmorph.status.startswith("Error:")


def test_render_operator_shows_progress(ext, dog, window_manager, tmp_path):
    """Render Animation: one step a frame, and the video."""
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 3
    scene.render.resolution_x, scene.render.resolution_y = 32, 24
    result = bpy.ops.dmorph.render_animation(directory=str(tmp_path / "frames"), view='side',
                                             video=False)
    assert result == {'FINISHED'}
    values = assert_progress_shown(window_manager.calls, at_least=3)
    assert values[-1] == 100
