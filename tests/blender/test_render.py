# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless rendering: PNG frames and an MP4 from a tiny animated scene."""

import os

import bpy
import numpy as np
import pytest
from mathutils import Vector


def _modules(ext):
    return ext.bridge.render, ext.bridge.mesh, ext.core.primitives


def _scene(ext, frames=3, camera=True):
    """A creature moving along x over ``frames`` frames, seen by a camera."""
    _, mesh_io, prims = _modules(ext)
    scene = bpy.context.scene
    V, Q = prims.creature_quads(prims.CAT, resolution=1)
    ob = mesh_io.new_mesh_object("Cat", V, Q)
    scene.frame_start, scene.frame_end = 1, frames
    ob.location = (-0.5, 0.0, 0.0)
    ob.keyframe_insert("location", frame=1)
    ob.location = (0.5, 0.0, 0.0)
    ob.keyframe_insert("location", frame=frames)
    if camera:
        cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
        scene.collection.objects.link(cam)
        direction = Vector((0.3, -1.0, 0.3)).normalized()
        cam.location = Vector((0.0, 0.0, 0.6)) + 4.0 * direction
        cam.rotation_euler = (-direction).to_track_quat('-Z', 'Y').to_euler()
        scene.camera = cam
    return scene


def _pixels(path):
    img = bpy.data.images.load(path)
    try:
        w, h = img.size
        px = np.empty(w * h * img.channels, dtype=np.float32)
        img.pixels.foreach_get(px)
        return (w, h), px.reshape(h, w, img.channels)
    finally:
        bpy.data.images.remove(img)


def test_frames_are_pngs_of_the_asked_size_showing_the_motion(ext, tmp_path):
    render, _, _ = _modules(ext)
    scene = _scene(ext, frames=3)
    paths = render.render_frames(scene, str(tmp_path / "frames"), "WORKBENCH",
                                 resolution=(64, 36))
    assert [os.path.basename(p) for p in paths] == [
        "frame_0001.png", "frame_0002.png", "frame_0003.png"]
    images = []
    for p in paths:
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
        size, px = _pixels(p)
        assert size == (64, 36)
        images.append(px[..., :3])
    # Something is in view (not a flat background), and it moves between frames.
    assert images[0].std() > 0.01
    assert np.abs(images[0] - images[2]).mean() > 1e-3
    # The scene's own settings are given back.
    assert (scene.frame_start, scene.frame_end) == (1, 3)


def test_video_is_an_mp4_with_every_frame(ext, tmp_path):
    render, _, _ = _modules(ext)
    scene = _scene(ext, frames=4)
    path = render.render_video(scene, str(tmp_path / "clip.mp4"), "WORKBENCH",
                               resolution=(64, 36), fps=12)
    assert path == str(tmp_path / "clip.mp4")
    assert sorted(os.listdir(tmp_path)) == ["clip.mp4"]  # renamed, nothing left behind
    with open(path, "rb") as f:
        head = f.read(12)
    assert head[4:8] == b"ftyp"  # an ISO/MP4 container
    clip = bpy.data.movieclips.load(path)
    try:
        assert clip.frame_duration == 4
        assert tuple(clip.size) == (64, 36)
    finally:
        bpy.data.movieclips.remove(clip)
    # Stills after a video render are PNGs again.
    still = render.render_still(scene, str(tmp_path / "still.png"), resolution=(32, 18))
    with open(still, "rb") as f:
        assert f.read(4) == b"\x89PNG"


def test_cycles_cpu_renders_a_frame(ext, tmp_path):
    render, _, _ = _modules(ext)
    scene = _scene(ext, frames=1)
    paths = render.render_frames(scene, str(tmp_path), "CYCLES", samples=1,
                                 resolution=(32, 18))
    assert scene.render.engine == "CYCLES" and scene.cycles.device == 'CPU'
    assert _pixels(paths[0])[0] == (32, 18)


def test_clear_errors(ext, tmp_path):
    render, _, _ = _modules(ext)
    scene = _scene(ext, frames=2, camera=False)
    with pytest.raises(ValueError, match="has no camera"):
        render.render_frames(scene, str(tmp_path), "WORKBENCH")
    with pytest.raises(ValueError, match="has no camera"):
        render.render_video(scene, str(tmp_path / "x.mp4"))
    scene = _scene(ext, frames=2)
    with pytest.raises(ValueError, match="unknown render engine 'EEVEE'"):
        render.render_frames(scene, str(tmp_path), "EEVEE")
    with pytest.raises(ValueError, match="frame range 5..2 is empty"):
        render.render_frames(scene, str(tmp_path), frame_start=5, frame_end=2)


def test_demo_script_end_to_end(tmp_path):
    """``make demo`` in miniature: rig built through the operators, frames,
    video, .blend and contact sheet written (a separate process, as make runs it)."""
    import subprocess
    import sys

    from dmtest import REPO

    out = tmp_path / "out"
    sheet = tmp_path / "sheet.png"
    run = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "demo.py"), "--out", str(out), "--frames", "3",
         "--size", "64x36", "--resolution", "1", "--sheet", str(sheet)],
        capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    assert "Rig: 1 slider key(s)" in run.stdout
    for name in ("frame_0001.png", "frame_0002.png", "frame_0003.png"):
        assert (out / "frames" / name).stat().st_size > 0
    assert (out / "demo.mp4").stat().st_size > 0
    assert (out / "demo.blend").stat().st_size > 0
    assert not (out / "demo.blend1").exists()
    assert sheet.read_bytes()[:4] == b"\x89PNG"
    assert f"video:  {out / 'demo.mp4'}" in run.stdout
