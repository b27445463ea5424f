# SPDX-License-Identifier: GPL-3.0-or-later
"""Headless rendering of a scene to PNG frames and an MP4.

Used by ``make demo`` and its test. Workbench is the default (fast) engine;
Cycles on the CPU with few samples is the nicer-looking option. EEVEE needs a GPU context and crawls on software GL,
so it is not offered.

The one output setting that differs between the supported Blender versions
(5.0 made the video/image choice a separate ``media_type``) is handled in
:func:`_use_video_output` and nowhere else.
"""

import glob
import os
import tempfile

import bpy

from ..core.errors import InputError
from .images import image_pixels

__all__ = ["ENGINES", "configure_engine", "configure_frames", "render_frames", "render_video",
           "render_still", "render_rgba"]

# Short names accepted for the engines; values are Blender's ids.
ENGINES = {"WORKBENCH": "BLENDER_WORKBENCH", "CYCLES": "CYCLES"}


def _engine_id(engine):
    engine = engine.upper()
    if engine in ENGINES:
        return ENGINES[engine]
    if engine in ENGINES.values():
        return engine
    raise ValueError(f"unknown render engine {engine!r}; use one of {sorted(ENGINES)}")


def configure_engine(scene, engine="WORKBENCH", samples=16, resolution=(480, 270),
                     transparent=False):
    """Set the engine, its quality and the output size of ``scene``.

    Parameters
    ----------
    scene : bpy.types.Scene
    engine : {"WORKBENCH", "CYCLES"}
        Cycles always renders on the CPU (no GPU here, and CI has none).
    samples : int
        Cycles samples per pixel (denoising off: the OIDN build is slow on 2 cores).
    resolution : (int, int)
        Width and height in pixels.
    transparent : bool
        A transparent film (the world not drawn; alpha where nothing is).
    """
    r = scene.render
    r.engine = _engine_id(engine)
    r.resolution_x, r.resolution_y = int(resolution[0]), int(resolution[1])
    r.resolution_percentage = 100
    r.film_transparent = bool(transparent)
    if r.engine == "CYCLES":
        scene.cycles.device = 'CPU'
        scene.cycles.samples = int(samples)
        scene.cycles.use_denoising = False
        scene.cycles.max_bounces = 4
    else:
        shading = scene.display.shading
        shading.light = 'STUDIO'
        shading.color_type = 'MATERIAL'
        shading.show_shadows = True
        shading.show_cavity = True
        shading.cavity_type = 'WORLD'
        scene.display.render_aa = '8'


def _use_image_output(image_settings, file_format="PNG"):
    if hasattr(image_settings, "media_type"):
        image_settings.media_type = 'IMAGE'
    image_settings.file_format = file_format


def _use_video_output(scene):
    """Select FFmpeg H.264 in an MP4 container.

    Blender 5.0 split "what kind of output" (``media_type``: IMAGE, VIDEO,
    MULTI_LAYER_IMAGE) from the format; before 5.0 ``file_format = 'FFMPEG'``
    alone chose video. Feature detection keeps both working.
    """
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = 'VIDEO'
    settings.file_format = 'FFMPEG'
    ff = scene.render.ffmpeg
    ff.format = 'MPEG4'
    ff.codec = 'H264'
    ff.constant_rate_factor = 'MEDIUM'
    ff.audio_codec = 'NONE'


def _frame_range(scene, frame_start, frame_end):
    start = scene.frame_start if frame_start is None else int(frame_start)
    end = scene.frame_end if frame_end is None else int(frame_end)
    if end < start:
        raise ValueError(f"frame range {start}..{end} is empty")
    return start, end


def configure_frames(scene, engine="WORKBENCH", transparent=False, **engine_options):
    """Set ``scene`` to render as :func:`render_frames` does: the engine and
    size (:func:`configure_engine`), RGB (RGBA when ``transparent``) PNG
    files. A farm's ``blender -b`` then renders the saved file the same
    (``services.farm_job``)."""
    configure_engine(scene, engine, transparent=transparent, **engine_options)
    _use_image_output(scene.render.image_settings, 'PNG')
    scene.render.image_settings.color_mode = 'RGBA' if transparent else 'RGB'
    scene.render.use_file_extension = True


def render_frames(scene, out_dir, engine="WORKBENCH", frame_start=None, frame_end=None,
                  prefix="frame_", transparent=False, **engine_options):
    """Render every frame of a range to ``out_dir/<prefix>####.png``.

    Parameters
    ----------
    scene : bpy.types.Scene
        Needs a camera.
    out_dir : str
        Made if missing.
    engine : {"WORKBENCH", "CYCLES"}
    frame_start, frame_end : int, optional
        Default: the scene's range.
    prefix : str
    transparent : bool
        RGBA PNGs of a transparent film; else RGB.
    **engine_options
        ``samples`` and ``resolution`` for :func:`configure_engine`.

    Returns
    -------
    list of str
        The PNG files written, in frame order.
    """
    if scene.camera is None:
        raise InputError(f"scene '{scene.name}' has no camera to render from")
    start, end = _frame_range(scene, frame_start, frame_end)
    os.makedirs(out_dir, exist_ok=True)
    configure_frames(scene, engine, transparent=transparent, **engine_options)
    kept = (scene.frame_start, scene.frame_end, scene.render.filepath)
    scene.frame_start, scene.frame_end = start, end
    scene.render.filepath = os.path.join(os.path.abspath(out_dir), prefix + "####")
    try:
        bpy.ops.render.render(animation=True, scene=scene.name)
    finally:
        scene.frame_start, scene.frame_end, scene.render.filepath = kept
    paths = [os.path.join(os.path.abspath(out_dir), f"{prefix}{f:04d}.png")
             for f in range(start, end + 1)]
    missing = [p for p in paths if not os.path.exists(p)]
    if missing:
        raise RuntimeError(f"rendering '{scene.name}' did not write {len(missing)} frame(s), "
                           f"first {missing[0]}")
    return paths


def render_video(scene, path, engine="WORKBENCH", frame_start=None, frame_end=None,
                 fps=24, **engine_options):
    """Render a frame range to an H.264 MP4 with Blender's own FFmpeg.

    Parameters
    ----------
    scene : bpy.types.Scene
    path : str
        The .mp4 to write (Blender names it after the frame range; it is
        moved to ``path``).
    engine, frame_start, frame_end, **engine_options
        As for :func:`render_frames`.
    fps : int

    Returns
    -------
    str
        ``path``.
    """
    if scene.camera is None:
        raise InputError(f"scene '{scene.name}' has no camera to render from")
    if not bpy.app.build_options.codec_ffmpeg:
        raise RuntimeError("this Blender build has no FFmpeg; cannot write a video")
    start, end = _frame_range(scene, frame_start, frame_end)
    path = os.path.abspath(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    configure_engine(scene, engine, **engine_options)
    r = scene.render
    kept = (scene.frame_start, scene.frame_end, r.filepath, r.fps, r.fps_base,
            r.image_settings.file_format)
    stem = os.path.splitext(path)[0] + "_"
    scene.frame_start, scene.frame_end = start, end
    r.fps, r.fps_base = int(fps), 1.0
    r.filepath = stem
    r.use_file_extension = True
    _use_video_output(scene)
    try:
        bpy.ops.render.render(animation=True, scene=scene.name)
    finally:
        scene.frame_start, scene.frame_end, r.filepath, r.fps, r.fps_base = kept[:5]
        _use_image_output(r.image_settings, kept[5] if kept[5] != 'FFMPEG' else 'PNG')
    # Blender writes "<stem><start>-<end>.mp4" (4-digit frame numbers).
    written = sorted(glob.glob(glob.escape(stem) + "*.mp4"), key=os.path.getmtime)
    if not written:
        raise RuntimeError(f"rendering '{scene.name}' to video wrote no .mp4 next to {path}")
    os.replace(written[-1], path)
    return path


def render_still(scene, path, engine="WORKBENCH", frame=None, **engine_options):
    """Render one frame to a PNG at ``path`` and return the path."""
    if scene.camera is None:
        raise InputError(f"scene '{scene.name}' has no camera to render from")
    path = os.path.abspath(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    configure_engine(scene, engine, **engine_options)
    _use_image_output(scene.render.image_settings, 'PNG')
    if frame is not None:
        scene.frame_set(int(frame))
    kept = scene.render.filepath
    scene.render.filepath = path
    try:
        bpy.ops.render.render(write_still=True, scene=scene.name)
    finally:
        scene.render.filepath = kept
    return path


def render_rgba(scene, engine="WORKBENCH", flat=False, samples=16):
    """Render the scene camera's view with a transparent film; (h, w, 4) pixels.

    Parameters
    ----------
    engine : {"WORKBENCH", "CYCLES"}
    flat : bool
        Workbench flat white, no anti-aliasing: the alpha is a clean mask.

    Render settings touched here are put back afterwards.
    """
    if scene.camera is None:
        raise InputError(f"scene '{scene.name}' has no camera to render from")
    r = scene.render
    shading = scene.display.shading
    kept = dict(engine=r.engine, film=r.film_transparent, path=r.filepath,
                color=r.image_settings.color_mode, fmt=r.image_settings.file_format,
                view=scene.view_settings.view_transform, light=shading.light,
                color_type=shading.color_type, single=tuple(shading.single_color),
                shadows=shading.show_shadows, cavity=shading.show_cavity,
                aa=scene.display.render_aa)
    size = (r.resolution_x, r.resolution_y)
    configure_engine(scene, engine, samples=samples, resolution=size)
    r.film_transparent = True
    if hasattr(r.image_settings, "media_type"):
        r.image_settings.media_type = 'IMAGE'
    r.image_settings.file_format = 'PNG'
    r.image_settings.color_mode = 'RGBA'
    scene.view_settings.view_transform = 'Standard'
    if flat:
        shading.light = 'FLAT'
        shading.color_type = 'SINGLE'
        shading.single_color = (1.0, 1.0, 1.0)
        shading.show_shadows = False
        shading.show_cavity = False
        scene.display.render_aa = 'OFF'
    handle, path = tempfile.mkstemp(suffix=".png", prefix="dm_replace_")
    os.close(handle)
    try:
        r.filepath = path
        bpy.ops.render.render(write_still=True, scene=scene.name)
        image = bpy.data.images.load(path)
        try:
            pixels = image_pixels(image).copy()
        finally:
            bpy.data.images.remove(image)
    finally:
        os.remove(path)
        r.engine = kept["engine"]
        r.film_transparent = kept["film"]
        r.filepath = kept["path"]
        r.image_settings.color_mode = kept["color"]
        r.image_settings.file_format = kept["fmt"]
        scene.view_settings.view_transform = kept["view"]
        shading.light = kept["light"]
        shading.color_type = kept["color_type"]
        shading.single_color = kept["single"]
        shading.show_shadows = kept["shadows"]
        shading.show_cavity = kept["cavity"]
        scene.display.render_aa = kept["aa"]
    return pixels
