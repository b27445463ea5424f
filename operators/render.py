# SPDX-License-Identifier: GPL-3.0-or-later
"""Render Animation: the scene's frame range to PNG frames and an MP4
(:mod:`services.render`, as the ``render`` verb does it), at the scene's
own output size."""

import os

import bpy
from bpy.props import BoolProperty, EnumProperty, IntProperty, StringProperty

from ..bridge import compat
from .base import DmorphOperator

__all__ = ["DMORPH_OT_render_animation"]


class DMORPH_OT_render_animation(DmorphOperator, bpy.types.Operator):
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
        default='WORKBENCH',
        description="Render engine: Workbench is fast, Cycles path traces on the CPU")
    samples: IntProperty(name="Samples", min=1, max=4096, default=16,
                         description="Cycles samples per pixel")
    frames: BoolProperty(name="PNG Frames", default=True, description="Write frame_####.png")
    video: BoolProperty(name="MP4 Video", default=True,
                        description="Write an H.264 MP4 with Blender's FFmpeg")

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def run(self, context):
        from ..services import render

        options = render.RenderOptions(engine=self.engine, samples=self.samples,
                                       frames=self.frames, video=self.video)
        pngs, mp4 = render.render_animation(context.scene, self.directory, options)
        written = ([f"{len(pngs)} frame(s) in {os.path.dirname(pngs[0])}"] if pngs else []) + \
            ([mp4] if mp4 else [])
        return self.done(context, "Rendered " + ", ".join(written))


classes = (DMORPH_OT_render_animation,)
