# SPDX-License-Identifier: GPL-3.0-or-later
"""A picture of a rig description's parts: the ``parts`` verb's workflow.

The template is coloured by part, one distinct colour each, as a colour
attribute; across a conjunction (``blend.*``) the colour is the parts'
colours mixed by their ramps (:func:`services.parts.read_parts`), so the
ramp shows as a gradient. Workbench renders it, lit but without specular
highlights (they would wash the colours out), from a camera framing the
template (:func:`services.rig_file.add_camera`). Parts are the
description's ``part.*`` groups, and ``rest`` for the vertices in none.
"""

import colorsys
import os

import bpy
import numpy as np

from ..bridge import framing as framing_io
from ..bridge import mesh as mesh_io
from ..bridge import render, vertex_groups
from ..core import atomic, framing
from ..core.checks import require_finite
from ..core.errors import InputError
from ..properties.template import BLEND_PREFIX, PART_PREFIX
from . import meshfiles, rig_file
from .parts import PartsError, read_parts

__all__ = ["part_colours", "render_parts"]

ATTRIBUTE = "dmorph_parts"


def part_colours(count):
    """(count, 3) float64 RGB in [0, 1]: hues spread by the golden angle, so
    neighbours in the list differ most; saturated enough to tell apart lit."""
    hues = (np.arange(count) * 0.618033988749895) % 1.0
    return np.array([colorsys.hsv_to_rgb(h, 0.8, 0.9) for h in hues])


def render_parts(spec_path, out, template=None, size=(640, 480), view="three-quarter", fill=0.8,
                 axes=None):
    """Render the template of a description coloured by part to the PNG ``out``.

    Parameters
    ----------
    spec_path : str
        The rig description (its ``[groups]``, ``markers``, ``geodesics``).
    out : str
        The PNG to write (written whole or not at all).
    template : str, optional
        The template mesh (else the description's ``template``).
    size : (int, int)
        Width and height in pixels.
    view : str
        A view of :data:`core.framing.VIEWS`, in Blender's frame (models face -Y).
    fill : float
        The share of the frame the template takes (:func:`core.framing.place_camera`).
    axes : core.axes.FileAxes, optional
        The mesh files' frame from the command line; else the description's
        ``up``/``forward`` (:func:`services.rig_file.spec_axes`).

    Returns
    -------
    dict
        ``parts``: name, group, vertices, colour (hex) of each part;
        ``conjunctions``: group and vertices of each ``blend.*``; ``size``.
    """
    spec = rig_file.read_spec(spec_path)
    template_path = template or spec.get("template")
    if not template_path:
        raise InputError("no template: give --template or 'template' in the description")
    require_finite(fill, "--fill", low=0.0, high=1.0, low_open=True)
    if view not in framing.VIEWS:
        raise InputError(f"view {view!r} is not one of {', '.join(framing.VIEWS)}")
    axes = rig_file.spec_axes(spec_path, spec, axes)
    mesh, F = meshfiles.load_checked(template_path, axes)
    groups = rig_file.template_groups(spec, mesh.V, F, spec_path, template_path)
    if not any(name.startswith(PART_PREFIX) for name in groups):
        raise InputError(f"{spec_path}: [groups] has no part.* group: nothing to colour "
                         "(name the parts part.<name>, the conjunctions blend.<name>)")

    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    ob = mesh_io.new_mesh_object("Parts", mesh.V, mesh.polygon_list())
    for name, w in groups.items():
        vertex_groups.write_weights(ob, name, w)
    method = rig_file.GEODESICS[str(spec.get("geodesics", "dijkstra")).lower()].lower()
    try:
        setup = read_parts(ob, mesh.V, F, method)
    except PartsError as error:
        raise InputError(f"{spec_path}: {error}") from None
    palette = part_colours(len(setup.names))
    colour = np.clip(setup.vertex_weights.T @ palette, 0.0, 1.0)
    attribute = ob.data.color_attributes.new(ATTRIBUTE, 'FLOAT_COLOR', 'POINT')
    attribute.data.foreach_set("color", np.column_stack(
        [colour, np.ones(len(colour))]).astype(np.float32).ravel())
    ob.data.color_attributes.active_color = attribute
    ob.data.color_attributes.render_color_index = ob.data.color_attributes.active_color_index

    scene.render.resolution_x, scene.render.resolution_y = size
    try:
        framing_io.add_camera(scene, mesh.V, framing.view_rotation(*framing.VIEWS[view]), fill,
                              lens=40.0, what=f"the template {template_path}")
    except framing.FramingError as error:
        raise InputError(str(error)) from None
    render.configure_engine(scene, "WORKBENCH", resolution=size)
    shading = scene.display.shading
    shading.color_type = 'VERTEX'
    shading.show_specular_highlight = False
    shading.show_cavity = False
    scene.view_settings.view_transform = 'Standard'
    world = bpy.data.worlds.new("World")
    world.color = (0.9, 0.9, 0.9)
    scene.world = world
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = 'IMAGE'
    settings.file_format, settings.color_mode = 'PNG', 'RGB'
    with atomic.replacing(out) as temporary:
        scene.render.filepath = temporary
        bpy.ops.render.render(write_still=True, scene=scene.name)
    painted = setup.painted > 0
    parts = [{"name": name, "group": group or None, "vertices": int(painted[k].sum()),
              "colour": "#" + "".join(f"{round(255 * c):02x}" for c in palette[k])}
             for k, (name, group) in enumerate(zip(setup.names, setup.groups))]
    conjunctions = [{"group": name, "vertices": int((groups[name] > 0).sum())}
                    for name in groups if name.startswith(BLEND_PREFIX)]
    return {"out": os.path.abspath(out), "template": template_path, "parts": parts,
            "conjunctions": conjunctions, "size": list(size)}
