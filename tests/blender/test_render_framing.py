# SPDX-License-Identifier: GPL-3.0-or-later
"""Framed renders: a placed view, the silhouette's share of the frame, a
focus group, a ground, a transparent film; and Render Animation leaving the
scene exactly as it found it."""

import math
import os

import bpy
import numpy as np
import pytest

from dmtest import dmorph, key_values, made_dog

SIZE = (96, 64)


def _rigged_dog(ext):
    """The made dog turned to face -Y (Blender's front), its "Cat" slider
    keyframed over frames 1..3 so the shape changes across the range."""
    sliders, rig = ext.services.sliders, ext.services.rig
    ob = made_dog(ext)[0]
    ob.rotation_euler = (0.0, 0.0, -math.pi / 2)           # +x (its nose) -> -y
    ob.location = (0.3, 0.2, 0.1)
    cat = sliders.add_slider(ob, "Cat", model_key="Cat")
    rig.build_rig(ob)
    key_values(ob, {cat.prop_name: ((1, 0.0), (3, 1.0))})
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 3
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    scene.render.resolution_percentage = 100
    return ob


def _alpha(path):
    img = bpy.data.images.load(str(path))
    try:
        w, h = img.size
        assert img.channels == 4
        px = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(px)
        return px.reshape(h, w, 4)[..., 3]
    finally:
        bpy.data.images.remove(img)


def _silhouette_shares(folder, frames=(1, 2, 3)):
    """Width and height shares of the union of the frames' silhouettes: every
    pixel the subject covers at all (a thin tail tip covers only part of one,
    so a half-alpha cut would miss it)."""
    mask = np.zeros(SIZE[::-1], dtype=bool)
    for f in frames:
        mask |= _alpha(os.path.join(folder, f"frame_{f:04d}.png")) > 0.5 / 255
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return (cols[-1] - cols[0] + 1) / SIZE[0], (rows[-1] - rows[0] + 1) / SIZE[1]


def _render(tmp_path, name, **options):
    assert bpy.ops.dmorph.render_animation(directory=str(tmp_path / name), video=False,
                                           transparent=True, **options) == {'FINISHED'}
    return str(tmp_path / name)


def test_side_view_fills_the_asked_share_and_views_differ(ext, tmp_path):
    _rigged_dog(ext)
    sx, sy = _silhouette_shares(_render(tmp_path, "side", view='side', fill=0.8))
    # Whole pixels: each edge of the silhouette is within a pixel of the exact
    # share (0.03 of 64 rows is 1.9 pixels).
    assert max(sx, sy) == pytest.approx(0.8, abs=0.03)
    assert sx > sy                                         # its flank: longer than tall
    fx, fy = _silhouette_shares(_render(tmp_path, "front", view='front', fill=0.8))
    assert max(fx, fy) == pytest.approx(0.8, abs=0.03)
    assert fy > fx                                         # head-on: taller than wide
    tx, ty = _silhouette_shares(_render(tmp_path, "top", view='top', fill=0.8))
    assert ty == pytest.approx(0.8, abs=0.03) and tx < 0.6 * ty   # its length runs up
    half_x, half_y = _silhouette_shares(_render(tmp_path, "half", view='side', fill=0.4))
    assert max(half_x, half_y) == pytest.approx(0.4, abs=0.03)


def test_focus_frames_one_group_and_bad_groups_are_named(ext, tmp_path):
    ob = _rigged_dog(ext)
    ext.bridge.vertex_groups.write_weights(ob, "empty", np.zeros(len(ob.data.vertices)))
    # The ears alone fill the frame; the whole dog would then overflow it.
    ears_x, ears_y = _silhouette_shares(_render(tmp_path, "ears", view='side', fill=0.8,
                                                focus="part.ear_l"))
    assert ears_x > 0.99 or ears_y > 0.99
    with pytest.raises(RuntimeError, match="no vertex group 'nose'.*its groups: 'part.ear_l'"):
        bpy.ops.dmorph.render_animation(directory=str(tmp_path / "x"), view='side',
                                        focus="nose", video=False)
    with pytest.raises(RuntimeError, match="vertex group 'empty' of 'Dog' is empty"):
        bpy.ops.dmorph.render_animation(directory=str(tmp_path / "x"), view='side',
                                        focus="Dog:empty", video=False)
    assert not (tmp_path / "x").exists() or not os.listdir(tmp_path / "x")


def _grey(path):
    img = bpy.data.images.load(str(path))
    try:
        w, h = img.size
        return np.array(img.pixels[:]).reshape(h, w, -1)[..., :3].mean(axis=2)
    finally:
        bpy.data.images.remove(img)


def test_ground_shows_a_shadow(ext, tmp_path):
    _rigged_dog(ext)
    bpy.context.scene.frame_end = 1
    # Seen from above: where the dog is (its transparent render's alpha), and
    # the ground around it, darker in its shadow than elsewhere.
    dog = _alpha(os.path.join(_render(tmp_path, "dog", view='top'), "frame_0001.png")) > 0
    assert bpy.ops.dmorph.render_animation(directory=str(tmp_path / "ground"), view='top',
                                           ground=True, video=False) == {'FINISHED'}
    grey = _grey(tmp_path / "ground" / "frame_0001.png")
    ground = grey[~dog]
    shadow = ground < np.median(ground) - 0.03
    assert 0.01 < shadow.mean() < 0.5, (shadow.mean(), np.median(ground), ground.min())
    # Without the ground the background is the world, one flat colour.
    assert bpy.ops.dmorph.render_animation(directory=str(tmp_path / "bare"), view='top',
                                           video=False) == {'FINISHED'}
    bare = _grey(tmp_path / "bare" / "frame_0001.png")[~dog]
    assert np.ptp(bare) < 0.02 and abs(np.median(bare) - np.median(ground)) > 0.05


def _dump(scene):
    """Every property of the structs a render touches, the camera, frame and objects."""
    structs = {"render": scene.render, "image": scene.render.image_settings,
               "ffmpeg": scene.render.ffmpeg, "display": scene.display,
               "shading": scene.display.shading, "view": scene.view_settings}
    if hasattr(scene, "cycles"):
        structs["cycles"] = scene.cycles
    out = {}
    for label, struct in structs.items():
        for prop in struct.bl_rna.properties:
            if prop.type in {'POINTER', 'COLLECTION'} or prop.identifier in {
                    "rna_type", "wireframe_color_type"}:
                continue
            value = getattr(struct, prop.identifier)
            if hasattr(value, "__len__") and not isinstance(value, str):
                value = tuple(value) if not isinstance(value, set) else frozenset(value)
            out[f"{label}.{prop.identifier}"] = value
    out["camera"] = scene.camera
    out["frame"] = (scene.frame_current, scene.frame_subframe, scene.frame_start,
                    scene.frame_end)
    for kind in ("objects", "cameras", "meshes", "materials", "lights"):
        out[kind] = frozenset(b.name for b in getattr(bpy.data, kind))
    return out


def _differences(before, after):
    return {k: (before[k], after.get(k)) for k in before if after.get(k) != before[k]}


@pytest.mark.parametrize("engine", ['WORKBENCH', 'CYCLES'])
def test_render_animation_leaves_the_scene_as_it_found_it(ext, tmp_path, engine):
    ob = _rigged_dog(ext)
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Mine", bpy.data.cameras.new("Mine"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    # Settings unlike the ones a render sets, so a missed restore shows.
    scene.render.engine = 'CYCLES' if engine == 'WORKBENCH' else 'BLENDER_WORKBENCH'
    scene.render.image_settings.file_format = 'JPEG'
    scene.render.image_settings.quality = 42
    scene.render.filepath = "//mine_"
    scene.render.resolution_x, scene.render.resolution_y = 50, 30
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = engine == 'CYCLES'
    scene.display.shading.show_cavity = False
    scene.display.shading.light = 'FLAT'
    scene.display.render_aa = 'OFF'
    scene.cycles.samples = 77
    scene.frame_set(2)
    before = _dump(scene)
    options = dict(engine=engine, samples=1, video=engine == 'WORKBENCH', view='three-quarter',
                   ground=True, transparent=True, fill=0.7)
    assert bpy.ops.dmorph.render_animation(directory=str(tmp_path / "a"),
                                           **options) == {'FINISHED'}
    assert len([p for p in os.listdir(tmp_path / "a") if p.endswith(".png")]) == 3
    assert _differences(before, _dump(scene)) == {}
    assert scene.camera == cam and ob.name in scene.objects
    # A failed run (its focus group is missing) gives everything back too.
    with pytest.raises(RuntimeError, match="no vertex group 'tail'"):
        bpy.ops.dmorph.render_animation(directory=str(tmp_path / "b"), focus="tail", **options)
    assert _differences(before, _dump(scene)) == {}
    # And so does a plain render from the scene's camera.
    assert bpy.ops.dmorph.render_animation(directory=str(tmp_path / "c"), engine=engine,
                                           samples=1, video=False) == {'FINISHED'}
    assert _differences(before, _dump(scene)) == {}


@pytest.mark.parametrize("fit, size", [('AUTO', (96, 64)), ('AUTO', (64, 96)),
                                       ('VERTICAL', (96, 64)), ('HORIZONTAL', (64, 96))])
def test_frame_tangents_match_blenders_view_frame(ext, fit, size):
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = size
    data = bpy.data.cameras.new("C")
    data.lens, data.sensor_width, data.sensor_height, data.sensor_fit = 35.0, 36.0, 20.0, fit
    corners = np.array([tuple(v) for v in data.view_frame(scene=scene)])
    depth = -corners[0, 2]
    expected = (corners[:, 0].max() / depth, corners[:, 1].max() / depth)
    assert ext.bridge.framing.camera_tangents(scene, data) == pytest.approx(expected, rel=1e-6)


def test_verb_places_a_camera_hides_blenders_chatter_and_names_bad_groups(ext, tmp_path):
    _rigged_dog(ext)
    path = tmp_path / "dog.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))       # a file with no camera
    r = dmorph("render", path, "--out", tmp_path / "f", "--frames", "1", "--size", "48x32")
    assert r.returncode == 2 and "has no camera" in r.stderr and "--view" in r.stderr
    r = dmorph("render", path, "--out", tmp_path / "f", "--frames", "1-2", "--size", "48x32",
               "--view", "side", "--transparent")
    assert r.returncode == 0, r.stderr
    assert "Saved:" not in r.stderr and "EGL" not in r.stderr and "Read blend" not in r.stderr
    assert "2/2 frame 2" in r.stderr                        # the progress line still shows
    assert sorted(os.listdir(tmp_path / "f")) == ["frame_0001.png", "frame_0002.png"]
    r = dmorph("render", path, "--out", tmp_path / "v", "--frames", "1", "--size", "48x32",
               "--view", "front", "--verbose")
    assert r.returncode == 0 and "Saved:" in r.stderr
    r = dmorph("render", path, "--out", tmp_path / "g", "--view", "side", "--focus", "Dog:nose")
    assert r.returncode == 2
    assert "--focus: 'Dog' has no vertex group 'nose'" in r.stderr
    r = dmorph("render", path, "--out", tmp_path / "g", "--view", "side", "--fill", "1.5")
    assert r.returncode == 2 and "--fill" in r.stderr
    assert not (tmp_path / "g").exists() or not os.listdir(tmp_path / "g")


def test_noise_filter_keeps_errors(ext):
    is_noise = ext.verbs.is_noise
    for line in ("EGL Error (0x3009): EGL_BAD_MATCH: Arguments are inconsistent",
                 "00:02.500  render           | Saved: '/tmp/f_0001.png'",
                 "Saved: '/tmp/f_0001.png'", "Time: 00:01.89 (Saving: 00:00.09)", "",
                 "Fra:1 Mem:12.00M (Peak 12.00M) | Time:00:00.01 | Rendering 1 / 1 samples",
                 "00:01.207  cycles           | WARNING CUEW initialization failed: x",
                 "00:01.430  render           | Video append frame 1"):
        assert is_noise(line), line
    for line in ("Error: Cannot write to '/read-only/f.png'",
                 "00:01.0  render | ERROR Unable to allocate",
                 "Traceback (most recent call last):"):
        assert not is_noise(line), line


def test_subject_points_hold_every_frame_of_a_moving_object(ext):
    """An object keyframed to travel: the union over the range, in world space,
    reaches both ends of the path (each frame's hull, not the first frame's)."""
    prims = ext.core.primitives
    V, Q = prims.creature_quads(prims.CAT, resolution=1)
    ob = ext.bridge.mesh.new_mesh_object("Cat", V, Q)
    scene = bpy.context.scene
    ob.location = (-5.0, 0.0, 0.0)
    ob.keyframe_insert("location", frame=1)
    ob.location = (5.0, 0.0, 1.0)
    ob.keyframe_insert("location", frame=3)
    P = ext.bridge.framing.subject_points(scene, [ob], [1, 2, 3])
    assert P[:, 0].min() == pytest.approx(V[:, 0].min() - 5.0, abs=1e-5)
    assert P[:, 0].max() == pytest.approx(V[:, 0].max() + 5.0, abs=1e-5)
    assert P[:, 2].max() == pytest.approx(V[:, 2].max() + 1.0, abs=1e-5)
    assert len(P) < 3 * len(V)                           # hull vertices only


def test_fill_alone_keeps_the_scene_cameras_direction(ext, tmp_path):
    """No view: the scene camera's direction, moved for the share, and put back."""
    from mathutils import Vector

    _rigged_dog(ext)
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Mine", bpy.data.cameras.new("Mine"))
    scene.collection.objects.link(cam)
    direction = Vector((1.0, -0.2, 0.1)).normalized()           # mostly from the side
    cam.location = 30.0 * direction                             # far: the dog is small
    cam.rotation_euler = (-direction).to_track_quat('-Z', 'Y').to_euler()
    scene.camera = cam
    render = ext.services.render
    far, _ = render.render_animation(scene, str(tmp_path / "far"), render.RenderOptions(
        video=False, transparent=True))
    assert max(_silhouette_shares(str(tmp_path / "far"))) < 0.3
    framed, _ = render.render_animation(scene, str(tmp_path / "framed"), render.RenderOptions(
        video=False, transparent=True, fill=0.6))
    sx, sy = _silhouette_shares(str(tmp_path / "framed"))
    assert max(sx, sy) == pytest.approx(0.6, abs=0.03) and sx > sy    # still its flank
    assert scene.camera == cam and tuple(cam.location) == pytest.approx(tuple(30 * direction))
