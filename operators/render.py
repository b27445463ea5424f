# SPDX-License-Identifier: GPL-3.0-or-later
"""Render Animation: the scene's frame range to PNG frames and an MP4.

A thin operator over :mod:`bridge.render` (the ``render`` verb uses the same
functions): Workbench, or Cycles on the CPU, at the scene's own output size.
Frames go to ``<folder>/frame_####.png``, the video to ``<folder>/<file
name>.mp4`` made by Blender's own FFmpeg.
"""

import os

import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty, StringProperty

from ..core.errors import InputError
from ..bridge import compat, render

__all__ = ["RenderError", "render_animation", "DMORPH_OT_render_animation"]


class RenderError(InputError):
    """A render that cannot start; the message says why."""


def output_folder(directory):
    """An absolute folder from a path that may be relative to the .blend (``//``)."""
    if directory.startswith("//") and not bpy.data.filepath:
        raise RenderError(f"'{directory}' is relative to the .blend, which is not saved yet: "
                          "save it or choose an absolute folder")
    return os.path.abspath(bpy.path.abspath(directory))


def render_animation(scene, directory, engine="WORKBENCH", frames=True, video=True,
                     samples=16, frame_start=None, frame_end=None):
    """Render ``scene`` to PNG frames and/or an MP4.

    Parameters
    ----------
    scene : bpy.types.Scene
    directory : str
        Output folder (``//`` is relative to the .blend); made if missing.
    engine : {"WORKBENCH", "CYCLES"}
    frames, video : bool
        Which outputs to write.
    samples : int
        Cycles samples per pixel.
    frame_start, frame_end : int, optional
        Default: the scene's range.

    Returns
    -------
    frames : list of str
        The PNG files, in frame order (empty without ``frames``).
    video : str or None
        The MP4.
    """
    if not (frames or video):
        raise RenderError("nothing to render: choose frames, video or both")
    if scene.camera is None:
        raise RenderError(f"scene '{scene.name}' has no camera to render from")
    out = output_folder(directory)
    r = scene.render
    options = dict(samples=samples, resolution=(r.resolution_x * r.resolution_percentage // 100,
                                                r.resolution_y * r.resolution_percentage // 100))
    range_ = dict(frame_start=frame_start, frame_end=frame_end)
    pngs = render.render_frames(scene, out, engine, **range_, **options) if frames else []
    mp4 = None
    if video:
        stem = os.path.splitext(os.path.basename(bpy.data.filepath))[0] or scene.name
        fps = max(1, round(r.fps / r.fps_base))
        mp4 = render.render_video(scene, os.path.join(out, f"{stem}.mp4"), engine, fps=fps,
                                  **range_, **options)
    return pngs, mp4


class DMORPH_OT_render_animation(bpy.types.Operator):
    """Render the scene's frame range to PNG frames and an MP4 (Workbench or Cycles on the CPU)"""

    bl_idname = "dmorph.render_animation"
    bl_label = "Render Animation"
    bl_options = {'REGISTER'}

    directory: StringProperty(name="Folder", subtype='DIR_PATH', default="//render/",
                              options=set(compat.BLEND_RELATIVE_PATH),
                              description="Where the frames and the video go")
    engine: EnumProperty(
        name="Engine",
        items=[('WORKBENCH', "Workbench", "Fast solid shading"),
               ('CYCLES', "Cycles (CPU)", "Path tracing on the CPU, no denoising")],
        default='WORKBENCH')
    samples: IntProperty(name="Samples", min=1, max=4096, default=16,
                         description="Cycles samples per pixel")
    frames: BoolProperty(name="PNG Frames", default=True, description="Write frame_####.png")
    video: BoolProperty(name="MP4 Video", default=True,
                        description="Write an H.264 MP4 with Blender's FFmpeg")

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        try:
            pngs, mp4 = render_animation(context.scene, self.directory, self.engine,
                                         self.frames, self.video, self.samples)
        except (RenderError, ValueError, RuntimeError) as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        written = ([f"{len(pngs)} frame(s) in {os.path.dirname(pngs[0])}"] if pngs else []) + \
            ([mp4] if mp4 else [])
        self.report({'INFO'}, "Rendered " + ", ".join(written))
        return {'FINISHED'}


classes = (DMORPH_OT_render_animation,)
