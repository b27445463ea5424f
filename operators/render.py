# SPDX-License-Identifier: GPL-3.0-or-later
"""Render Animation: the scene's frame range to PNG frames and an MP4
(:mod:`services.render`, as the ``render`` verb does it), at the scene's
own output size; optionally from a view it places a camera for, framing
the subject (or one vertex group), over a ground, on a transparent film.
The scene is left as it was."""

import os

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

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
    view: EnumProperty(
        name="View",
        items=[('CAMERA', "Scene Camera", "Render from the scene's camera as it is"),
               ('front', "Front", "A camera on -Y looking +Y (numpad 1; models face -Y)"),
               ('side', "Side", "A camera on +X looking -X (numpad 3)"),
               ('back', "Back", "A camera on +Y looking -Y"),
               ('top', "Top", "A camera above looking down, +Y up (numpad 7)"),
               ('three-quarter', "Three-Quarter", "Between front and side, a little above")],
        default='CAMERA',
        description="Where the camera is for this render; a placed camera is removed after")
    fill: FloatProperty(name="Fill", min=0.01, max=1.0, default=0.8, subtype='FACTOR',
                        description="Share of the frame's width or height (whichever binds) "
                                    "the subject takes over the whole range, for a placed view")
    focus: StringProperty(name="Focus Group", default="",
                          description="Frame only this vertex group (GROUP or OBJECT:GROUP) of "
                                      "the rigged mesh; empty: the whole subject")
    ground: BoolProperty(name="Ground", default=False,
                         description="A ground plane with a shadow under the lowest point")
    transparent: BoolProperty(name="Transparent", default=False,
                              description="Transparent film: RGBA PNG frames")

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def invoke(self, context, event):
        # The panel's buttons open the options (view, fill, focus, ground,
        # transparency) first; headless there is no dialog to show.
        if bpy.app.background or context.window is None:
            return self.execute(context)
        return context.window_manager.invoke_props_dialog(self)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        for name in ("directory", "engine", "samples", "frames", "video", "view"):
            layout.prop(self, name)
        col = layout.column()
        col.active = self.view != 'CAMERA' or bool(self.focus)
        col.prop(self, "fill")
        ob = context.active_object
        if ob is not None and ob.type == 'MESH':
            layout.prop_search(self, "focus", ob, "vertex_groups")
        else:
            layout.prop(self, "focus")
        layout.prop(self, "ground")
        layout.prop(self, "transparent")

    def run(self, context):
        from ..services import render

        placed = self.view != 'CAMERA'
        options = render.RenderOptions(
            engine=self.engine, samples=self.samples, frames=self.frames, video=self.video,
            view=self.view if placed else None,
            # With the scene camera, a focus still frames (keeping its direction).
            fill=self.fill if placed or self.focus else None, focus=self.focus or None,
            ground=self.ground, transparent=self.transparent)
        scene = context.scene
        steps = (scene.frame_end - scene.frame_start + 1) * self.frames + self.video
        done = [0]
        with self.reporting(context, f"Rendering '{scene.name}'") as progress:
            def step(message):
                done[0] += 1
                progress(done[0] / max(steps, 1), message)

            pngs, mp4 = render.render_animation(scene, self.directory, options, progress=step)
        written = ([f"{len(pngs)} frame(s) in {os.path.dirname(pngs[0])}"] if pngs else []) + \
            ([mp4] if mp4 else [])
        return self.done(context, "Rendered " + ", ".join(written))


classes = (DMORPH_OT_render_animation,)
