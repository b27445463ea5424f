# SPDX-License-Identifier: GPL-3.0-or-later
"""Render a scene's animation to PNG frames and an MP4 (the Render Animation
operator and the ``render`` verb).

Workbench, or Cycles on the CPU (:mod:`bridge.render`). Frames go to
``<folder>/frame_####.png``, rendered one at a time so a caller can follow
them; the video to ``<folder>/<file name>.mp4`` made by Blender's own
FFmpeg. :class:`RenderOptions` is what both callers build.

A render may frame the subject itself: a named view (front, side, back, top,
three-quarter, in Blender's conventions: models face -Y) and a share of the
frame the silhouette takes over the whole range (:mod:`core.framing`), of
the whole subject or of one vertex group; a ground plane with a shadow; a
transparent film. The camera and ground it makes are temporary: every
setting and object of the scene is given back afterwards, also after a
failed render (:mod:`bridge.scene_state`).
"""

import os
from dataclasses import dataclass

import bpy
import numpy as np

from ..bridge import framing as framing_io
from ..bridge import render, scene_state, vertex_groups
from ..core import framing
from ..core.checks import Number, check_numbers, require_finite
from ..core.errors import InputError

__all__ = ["RenderError", "RenderOptions", "VIEWS", "DEFAULT_FILL", "blend_relative_path",
           "subject_objects", "render_animation", "prepare_scene"]

VIEWS = tuple(framing.VIEWS)
# The share of the frame the subject takes when a view is asked without a fill.
DEFAULT_FILL = 0.8


class RenderError(InputError):
    """A render that cannot start; the message says why."""


_NUMBERS = {
    "samples": Number(low=1, integer=True),
    "frame_start": Number(integer=True, optional=True),
    "frame_end": Number(integer=True, optional=True),
    "fps": Number(low=1, high=1000, integer=True, optional=True),
    "fill": Number(low=0.0, high=1.0, low_open=True, optional=True),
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
    view : str or None
        One of :data:`VIEWS`: a camera placed there for this render (the
        scene's camera, if any, lends its lens and sensor). None: the
        scene's camera as it is, unless ``fill`` or ``focus`` asks for
        framing, which then keeps that camera's direction.
    fill : float or None
        0 < fill <= 1: the silhouette's share of the frame's width or height,
        whichever binds, over every frame of the range; default
        :data:`DEFAULT_FILL` when framing.
    focus : str or None
        ``GROUP`` or ``OBJECT:GROUP``: frame only the vertices of that vertex
        group (weight > 0.5); the object defaults to the rig's.
    ground : bool
        A ground plane under the lowest point of the range, with shadows.
    transparent : bool
        A transparent film and RGBA frames (the video stays opaque: H.264
        has no alpha).
    """

    engine: str = "WORKBENCH"
    samples: int = 16
    frames: bool = True
    video: bool = True
    frame_start: int = None
    frame_end: int = None
    size: tuple = None
    fps: int = None
    view: str = None
    fill: float = None
    focus: str = None
    ground: bool = False
    transparent: bool = False

    @property
    def frames_subject(self):
        """Whether the render places its own camera."""
        return self.view is not None or self.fill is not None or bool(self.focus)

    def check(self, name=str):
        """The options, or :class:`RenderError` naming the bad one as ``name(field)`` gives it."""
        if not (self.frames or self.video):
            raise RenderError("nothing to render: choose frames, video or both")
        if self.engine not in render.ENGINES:
            raise RenderError(f"{name('engine')} must be one of {', '.join(render.ENGINES)}, got "
                              f"{self.engine!r}")
        if self.view is not None and self.view not in framing.VIEWS:
            raise RenderError(f"{name('view')} must be one of {', '.join(VIEWS)}, got "
                              f"{self.view!r}")
        if self.focus is not None and not isinstance(self.focus, str):
            raise RenderError(f"{name('focus')} must be a vertex group name, got {self.focus!r}")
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


def _rigged(ob):
    """Whether ``ob`` carries a dmorph rig (sliders, or the keys a rig writes)."""
    settings = getattr(ob, "dmorph", None)
    if settings is not None and len(settings.sliders):
        return True
    keys = ob.data.shape_keys
    return keys is not None and any(k.name.startswith("dmorph:") for k in keys.key_blocks)


def subject_objects(scene):
    """The mesh objects a framed render frames: the rigged ones, else every
    mesh object that renders.

    Raises
    ------
    RenderError
        The scene renders no mesh object.
    """
    meshes = [ob for ob in scene.objects if ob.type == 'MESH' and not ob.hide_render]
    if not meshes:
        raise RenderError(f"scene '{scene.name}' has no mesh object to frame")
    return [ob for ob in meshes if _rigged(ob)] or meshes


def _focus_object(scene, focus, name):
    """The object and group name of ``focus`` (``GROUP`` or ``OBJECT:GROUP``)."""
    head, sep, tail = focus.rpartition(":")
    if sep and head in scene.objects:
        ob = scene.objects[head]
        if ob.type != 'MESH':
            raise RenderError(f"{name('focus')} {focus!r}: '{head}' is not a mesh object")
        return ob, tail
    candidates = subject_objects(scene)
    if len(candidates) != 1:
        listed = ", ".join(f"'{ob.name}'" for ob in candidates)
        raise RenderError(f"{name('focus')} {focus!r}: which object's group? give OBJECT:GROUP "
                          f"(mesh objects: {listed})")
    return candidates[0], focus


def _focus_mask(scene, focus, name):
    ob, group = _focus_object(scene, focus, name)
    if ob.vertex_groups.get(group) is None:
        have = ", ".join(f"'{g.name}'" for g in ob.vertex_groups) or "none"
        raise RenderError(f"{name('focus')}: '{ob.name}' has no vertex group '{group}' "
                          f"(its groups: {have})")
    mask = vertex_groups.read_weights(ob, group) > 0.5
    if not mask.any():
        raise RenderError(f"{name('focus')}: vertex group '{group}' of '{ob.name}' is empty "
                          "(no vertex weighs more than 0.5)")
    return ob, mask


def _frame_subject(scene, options, frames, name):
    """Place a camera (and a ground) for ``options``; both are the caller's to remove."""
    if options.focus:
        ob, mask = _focus_mask(scene, options.focus, name)
        objects, masks, what = [ob], {ob.name: mask}, f"vertex group {options.focus!r}"
    else:
        objects, masks = subject_objects(scene), None
        what = ", ".join(f"'{ob.name}'" for ob in objects)
    old = scene.camera
    if options.view is not None:
        rotation = framing.view_rotation(*framing.VIEWS[options.view])
    elif old is None:
        raise RenderError(f"scene '{scene.name}' has no camera to keep the direction of: give "
                          f"{name('view')}")
    else:
        M = np.array(old.matrix_world, dtype=np.float64)[:3, :3]
        rotation = M / np.linalg.norm(M, axis=0)
    like = old.data if old is not None and old.type == 'CAMERA' else None
    try:
        P = framing_io.subject_points(scene, objects, frames, masks)
    except ValueError as error:
        raise RenderError(f"{name('focus')}: {error}") from None
    fill = DEFAULT_FILL if options.fill is None else options.fill
    try:
        framing_io.add_camera(scene, P, rotation, fill, like=like, name="dmorph camera",
                              what=what)
    except framing.FramingError as error:
        raise RenderError(str(error)) from None
    if options.ground:
        whole = P if masks is None else framing_io.subject_points(scene, objects, frames)
        framing_io.add_ground(scene, whole, shadow_catcher=options.transparent)


def render_animation(scene, directory, options, progress=None, name=str):
    """Render ``scene`` to PNG frames and/or an MP4; the scene is left as it was.

    Parameters
    ----------
    scene : bpy.types.Scene
    directory : str
        Output folder (``//`` is relative to the .blend); made if missing.
    options : RenderOptions
    progress : callable, optional
        ``progress(message)`` after each frame and after the video.
    name : callable
        ``name(field)`` is what messages call an option (``--view`` on the
        command line).

    Returns
    -------
    frames : list of str
        The PNG files, in frame order (empty without ``options.frames``).
    video : str or None
        The MP4.
    """
    options = options.check(name)
    out = blend_relative_path(directory, "folder")
    with scene_state.kept(scene):
        size, first, last = prepare_scene(scene, options, name)
        return _render(scene, out, options, size, first, last, progress)


def prepare_scene(scene, options, name=str):
    """Set ``scene`` up to render ``options``: the output size, the frame
    range's checks, and the camera and ground a framed render places (left
    in the scene: :func:`render_animation` gives it back afterwards, a farm
    job saves it, ``services.farm_job``).

    Returns
    -------
    size : (int, int)
    first, last : int
        The frame range.

    Raises
    ------
    RenderError
        An empty range, no camera and no view, a framing that cannot be made.
    """
    r = scene.render
    size = options.size or (r.resolution_x * r.resolution_percentage // 100,
                            r.resolution_y * r.resolution_percentage // 100)
    first = scene.frame_start if options.frame_start is None else options.frame_start
    last = scene.frame_end if options.frame_end is None else options.frame_end
    if last < first:
        raise RenderError(f"scene '{scene.name}': frame range {first}..{last} is empty")
    if scene.camera is None and options.view is None:
        raise RenderError(f"scene '{scene.name}' has no camera to render from (or give a view "
                          "to place one)")
    # The output size first: the framing depends on the frame's proportions.
    r.resolution_x, r.resolution_y, r.resolution_percentage = size[0], size[1], 100
    if options.frames_subject:
        _frame_subject(scene, options, range(first, last + 1), name)
    elif options.ground:
        framing_io.add_ground(scene, framing_io.subject_points(
            scene, subject_objects(scene), range(first, last + 1)),
            shadow_catcher=options.transparent)
    return size, first, last


def _render(scene, out, options, size, first, last, progress):
    engine = dict(samples=options.samples, resolution=size)
    pngs = []
    if options.frames:
        for frame in range(first, last + 1):
            # One frame a call, so a caller can follow them as they are done.
            pngs += render.render_frames(scene, out, options.engine, frame_start=frame,
                                         frame_end=frame, transparent=options.transparent,
                                         **engine)
            if progress is not None:
                progress(f"frame {frame} -> {os.path.basename(pngs[-1])}")
    mp4 = None
    if options.video:
        r = scene.render
        stem = os.path.splitext(os.path.basename(bpy.data.filepath))[0] or scene.name
        fps = options.fps if options.fps is not None else max(1, round(r.fps / r.fps_base))
        mp4 = render.render_video(scene, os.path.join(out, f"{stem}.mp4"), options.engine,
                                  frame_start=first, frame_end=last, fps=fps, **engine)
        if progress is not None:
            progress(f"video -> {os.path.basename(mp4)}")
    return pngs, mp4
