# SPDX-License-Identifier: GPL-3.0-or-later
"""The "Replace in Image" settings on the character's armature object
(``Object.dmorph_replace``) and the per-bone depth signs the image cannot
tell (``PoseBone.dmorph_flip_depth``, ``PoseBone.dmorph_flip_head_depth``)."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, PointerProperty, StringProperty
from bpy.types import PropertyGroup

from ..bridge import compat


def _is_image_source(self, ob):
    if ob.type == 'CAMERA':
        return any(b.image is not None for b in ob.data.background_images)
    return ob.type == 'EMPTY' and ob.empty_display_type == 'IMAGE'


class DMORPH_PG_replace(PropertyGroup):
    """Settings of "Replace in Image" on the character's armature object."""

    image: PointerProperty(name="Image", type=bpy.types.Object, poll=_is_image_source,
                           description="Reference-image empty holding the photograph, or an "
                                       "orthographic camera showing it as background")
    use_scale: BoolProperty(name="Given Scale", default=False,
                            description="Use the scale below instead of the smallest feasible one")
    scale: FloatProperty(name="Scale", default=1.0, min=1e-6, soft_max=100.0,
                         description="Image-plane units per model unit")
    tolerance: FloatProperty(name="Mark Tolerance", default=0.0, min=0.0, soft_max=20.0,
                             subtype='PIXEL',
                             description="How many pixels a mark may be off: segments that "
                                         "look too long by this much lie flat instead of "
                                         "raising the scale (0: Taylor's method exactly)")
    output: StringProperty(name="Output", subtype='FILE_PATH', default="//replace.png",
                           options=set(compat.BLEND_RELATIVE_PATH),
                           description="PNG the character over the photograph is written to")
    engine: EnumProperty(name="Engine", default='WORKBENCH',
                         items=[('WORKBENCH', "Workbench", "Fast preview shading"),
                                ('CYCLES', "Cycles", "Path traced on the CPU")],
                                description="Render engine of Replace in Image")
    status: StringProperty(name="Status",
                           description="Outcome of the last Replace in Image operation")

    @classmethod
    def register(cls):
        bpy.types.PoseBone.dmorph_flip_depth = BoolProperty(
            name="Flip Depth", default=False,
            description="The bone's tail lies farther from the viewer than its head "
                        "(the image cannot tell)")
        bpy.types.PoseBone.dmorph_flip_head_depth = BoolProperty(
            name="Flip Head Depth", default=False,
            description="The bone's head lies farther from the viewer than the parent "
                        "joint it is offset from")

    @classmethod
    def unregister(cls):
        del bpy.types.PoseBone.dmorph_flip_head_depth
        del bpy.types.PoseBone.dmorph_flip_depth
