# SPDX-License-Identifier: GPL-3.0-or-later
"""The Transfer Shape Keys settings of a target object: ``Object.dmorph_transfer``
(the source, which keys, the wrap, the mirror split, a marker file, the
point cache of Transfer Animation) and the last status line."""

import bpy
from bpy.props import EnumProperty, FloatProperty, PointerProperty, StringProperty

from ..bridge.compat import BLEND_RELATIVE_PATH
from bpy.types import PropertyGroup

from .correspond import min_matched_property


def _is_mesh_with_keys(settings, ob):
    return ob.type == 'MESH' and ob.data.shape_keys is not None and ob != settings.id_data


class DMORPH_PG_transfer(PropertyGroup):
    """Transfer settings of a target object (the one that receives the keys)."""

    source: PointerProperty(
        name="Source", type=bpy.types.Object, poll=_is_mesh_with_keys,
        description="Mesh whose shape keys are transferred (empty: the other selected mesh)")
    keys: StringProperty(
        name="Keys", default="",
        description="Source keys to transfer, comma-separated names or patterns (brow*, "
                    "*smile*); empty: every key but the Basis")
    markers_file: StringProperty(
        name="Marker File", subtype='FILE_PATH', default="",
        description="Pair file of 0-based 'source target' vertex indices (empty: the "
                    "'marker.*' vertex groups both objects share)")
    quality: EnumProperty(
        name="Wrap",
        items=[('ACCURATE', "Accurate", "Rigidity 1 with 8 iterations: parts keep their "
                                        "proportions between the markers (closer to Sumner's "
                                        "own transfers)"),
               ('FAST', "Fast", "One iteration per level, no rigidity: 4-5 times less time")],
        default='ACCURATE',
        description="How carefully the source is wrapped onto the target before the keys are "
                    "transferred")
    frame: EnumProperty(
        name="Frame",
        items=[('WORLD', "World", "Source and target stand in one frame (same up and forward)"),
               ('MARKERS', "Markers", "Turn the deformations by the markers' rotation, for "
                                      "meshes posed in different frames")],
        default='WORLD',
        description="The frame the source's deformations are applied in on the target")
    min_matched: min_matched_property(
        "Refuse a transfer whose wrap matched less than this share of the source's vertices "
        "to the target (the transfers measured matched 0.986-1.0; markers shifted by one "
        "pair 0.39); lower it for a target that covers only part of the source")
    mirror: EnumProperty(
        name="Mirror Split",
        items=[('NONE', "None", "One key per source key"),
               ('PLANE', "Plane", "Each key becomes .L and .R halves across the target's "
                                  "plane normal to the axis, through its origin (+ side: .L)"),
               ('GROUP', "Vertex Group", "Each key becomes .L (the group's weight) and .R "
                                         "(the rest) halves")],
        default='NONE',
        description="Split each transferred key into .L and .R halves")
    mirror_axis: EnumProperty(
        name="Axis", items=[('X', "X", ""), ('Y', "Y", ""), ('Z', "Z", "")], default='X',
        description="Normal of the splitting plane in the target's local frame")
    seam: FloatProperty(
        name="Seam", default=0.05, min=0.0, max=0.99, precision=3,
        description="Width of the smooth blend across the plane, a share of the target's "
                    "bounding-box diagonal (0: a step)")
    mirror_group: StringProperty(
        name="Group", default="",
        description="Vertex group of the target whose weight goes to the .L half")
    cache_path: StringProperty(
        name="Cache", subtype='FILE_PATH', default="//transfer.pc2",
        options=set(BLEND_RELATIVE_PATH),
        description="PC2 file Transfer Animation writes (the scene's frame range, one sample a "
                    "frame), played by a Mesh Cache modifier on the target")
    status: StringProperty(name="Status",
                           description="Outcome of the last Transfer Shape Keys or Transfer "
                                       "Animation")
