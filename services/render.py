# SPDX-License-Identifier: GPL-3.0-or-later
"""Render a scene's animation to PNG frames and an MP4 (the Render Animation
operator and the ``render`` verb).

Workbench, or Cycles on the CPU (:mod:`bridge.render`). Frames go to
``<folder>/frame_####.png``, rendered one at a time so a caller can follow
them; the video to ``<folder>/<file name>.mp4`` made by Blender's own
FFmpeg. :class:`RenderOptions` is what both callers build.
"""

import os
from dataclasses import dataclass

import bpy

from ..bridge import render
from ..core.checks import Number, check_numbers, require_finite
from ..core.errors import InputError

__all__ = ["RenderError", "RenderOptions", "blend_relative_path", "render_animation"]


class RenderError(InputError):
    """A render that cannot start; the message says why."""


_NUMBERS = {
    "samples": Number(low=1, integer=True),
    "frame_start": Number(integer=True, optional=True),
    "frame_end": Number(integer=True, optional=True),
    "fps": Number(low=1, high=1000, integer=True, optional=True),
}


@dataclass(frozen=True)
class RenderOptions:
    """What to render and how.

    Attributes
    ----------
    engine : {"WORKBENCH", "CYCLES"}
    samples : int
        Cycles samples per pixel.
    frames, video : bool
        Write PNG frames, an MP4, or both.
    frame_start, frame_end : int or None
        Default: the scene's range.
    size : (int, int) or None
        Pixels; default the scene's output size.
    fps : int or None
        Of the video; default the scene's.
    """

    engine: str = "WORKBENCH"
    samples: int = 16
    frames: bool = True
    video: bool = True
    frame_start: int = None
    frame_end: int = None
    size: tuple = None
    fps: int = None

    def check(self, name=str):
        """The options, or :class:`RenderError` naming the bad one as ``name(field)`` gives it."""
        if not (self.frames or self.video):
            raise RenderError("nothing to render: choose frames, video or both")
        if self.engine not in render.ENGINES:
            raise RenderError(f"{name('engine')} must be one of {', '.join(render.ENGINES)}, got "
                              f"{self.engine!r}")
        if self.size is not None:
            if len(self.size) != 2:
                raise RenderError(f"{name('size')} must be (width, height), got {self.size!r}")
            for side, value in zip(("width", "height"), self.size):
                require_finite(value, f"{name('size')} {side}", low=4, integer=True)
        return check_numbers(self, _NUMBERS, name)


def blend_relative_path(path, what="path"):
    """An absolute path from one that may be relative to the .blend (``//``).

    Raises
    ------
    RenderError
        A ``//`` path while the .blend is not saved.
    """
    if path.startswith("//") and not bpy.data.filepath:
        raise RenderError(f"'{path}' is relative to the .blend, which is not saved yet: save it "
                          f"or give an absolute {what}")
    return os.path.abspath(bpy.path.abspath(path))


def render_animation(scene, directory, options, progress=None):
    """Render ``scene`` to PNG frames and/or an MP4.

    Parameters
    ----------
    scene : bpy.types.Scene
    directory : str
        Output folder (``//`` is relative to the .blend); made if missing.
    options : RenderOptions
    progress : callable, optional
        ``progress(message)`` after each frame and after the video.

    Returns
    -------
    frames : list of str
        The PNG files, in frame order (empty without ``options.frames``).
    video : str or None
        The MP4.
    """
    options = options.check()
    if scene.camera is None:
        raise RenderError(f"scene '{scene.name}' has no camera to render from")
    out = blend_relative_path(directory, "folder")
    r = scene.render
    size = options.size or (r.resolution_x * r.resolution_percentage // 100,
                            r.resolution_y * r.resolution_percentage // 100)
    first = scene.frame_start if options.frame_start is None else options.frame_start
    last = scene.frame_end if options.frame_end is None else options.frame_end
    if last < first:
        raise RenderError(f"scene '{scene.name}': frame range {first}..{last} is empty")
    engine = dict(samples=options.samples, resolution=size)
    pngs = []
    if options.frames:
        for frame in range(first, last + 1):
            # One frame a call, so a caller can follow them as they are done.
            pngs += render.render_frames(scene, out, options.engine, frame_start=frame,
                                         frame_end=frame, **engine)
            if progress is not None:
                progress(f"frame {frame} -> {os.path.basename(pngs[-1])}")
    mp4 = None
    if options.video:
        stem = os.path.splitext(os.path.basename(bpy.data.filepath))[0] or scene.name
        fps = options.fps if options.fps is not None else max(1, round(r.fps / r.fps_base))
        mp4 = render.render_video(scene, os.path.join(out, f"{stem}.mp4"), options.engine,
                                  frame_start=first, frame_end=last, fps=fps, **engine)
        if progress is not None:
            progress(f"video -> {os.path.basename(mp4)}")
    return pngs, mp4
