# SPDX-License-Identifier: GPL-3.0-or-later
"""Adding and removing ω-sliders of a template object."""

import bpy
from bpy.props import StringProperty

from ..bridge import compat, shape_keys
from ..properties import ensure_slider_prop, slider_key_names, unique_slider_name
from ..bridge.context import active_template as _template
from .template_operator import TemplateOperator

__all__ = ["add_slider", "remove_slider", "set_slider_value", "add_merge_part",
           "DMORPH_OT_slider_add", "DMORPH_OT_slider_remove", "DMORPH_OT_merge_part_add",
           "DMORPH_OT_merge_part_remove"]


def add_slider(ob, name="", model_key="", model_object=None, kind='MORPH', mode='LINEAR'):
    """Append a slider to ``ob.dmorph.sliders`` with its value property.

    Parameters
    ----------
    ob : bpy.types.Object
        The template mesh object.
    name : str
        Wanted name; made unique (``Smile.001``). Empty: named after the model,
        else "Slider".
    model_key : str
        A shape key of ``ob`` as model (kind SHAPE_KEY).
    model_object : bpy.types.Object, optional
        A mesh object as model (kind OBJECT); wins over ``model_key``.
    kind : {'MORPH', 'SIZE', 'MERGE'}
    mode : {'LINEAR', 'POSE', 'TRIANGLE'}

    Returns
    -------
    The new slider item (a ``DMORPH_PG_slider``).
    """
    settings = ob.dmorph
    base = name or (model_object.name if model_object else model_key) or "Slider"
    slider = settings.sliders.add()
    # Sets prop_name via the rename callback only once a property exists, so
    # give the item its final name before making the property.
    slider.prop_name = ""
    slider.name = unique_slider_name(ob, base.replace('"', "'"), ignore=slider)
    if model_object is not None:
        slider.model_kind = 'OBJECT'
        slider.model_object = model_object
    else:
        slider.model_kind = 'SHAPE_KEY'
        slider.model_key = model_key
    slider.kind, slider.mode = kind, mode
    ensure_slider_prop(ob, slider)
    settings.active_slider = len(settings.sliders) - 1
    return slider


def remove_slider(ob, index):
    """Remove a slider, its value property, its keyframes and its rig keys
    (the linear key and the in-betweens).

    Returns
    -------
    str
        The removed slider's name.
    """
    settings = ob.dmorph
    if not 0 <= index < len(settings.sliders):
        raise IndexError(f"'{ob.name}' has no slider number {index}")
    slider = settings.sliders[index]
    name, prop = slider.name, slider.prop_name
    if prop:
        compat.remove_fcurves(ob, f'["{prop}"]')
        if prop in ob.keys():
            del ob[prop]
    if ob.type == 'MESH':
        own = set(slider_key_names(name, shape_keys.key_names(ob)))
        shape_keys.remove_keys(ob, lambda n: n in own)
    settings.sliders.remove(index)
    settings.active_slider = min(settings.active_slider, max(len(settings.sliders) - 1, 0))
    return name


def set_slider_value(ob, name, value):
    """Set slider ``name`` of ``ob`` to ``value`` from a script.

    The UI tags the object when a property is dragged; a plain Python
    assignment to a custom property tags nothing, so the rig's drivers would
    not re-evaluate until something else changed. This assigns and tags.
    """
    slider = ob.dmorph.sliders.get(name)
    if slider is None:
        raise KeyError(f"'{ob.name}' has no slider '{name}'")
    prop = ensure_slider_prop(ob, slider)
    ob[prop] = min(max(float(value), slider.minimum), slider.maximum)
    ob.update_tag()


def add_merge_part(slider, part, source='SHAPE_KEY', model_key="", model_object=None):
    """Append a row "part comes from model" to a merge slider.

    Parameters
    ----------
    slider : DMORPH_PG_slider
    part : str
        Vertex group of the part (``part.head``).
    source : {'TEMPLATE', 'SHAPE_KEY', 'OBJECT'}
    model_key : str
    model_object : bpy.types.Object, optional

    Returns
    -------
    The new row (a ``DMORPH_PG_merge_part``).
    """
    row = slider.merge_parts.add()
    row.part, row.source = part, source
    row.model_key = model_key
    if model_object is not None:
        row.model_object = model_object
    slider.active_merge_part = len(slider.merge_parts) - 1
    return row


class DMORPH_OT_slider_add(TemplateOperator, bpy.types.Operator):
    """Add an ω-slider to the template; its value is a keyframable custom property"""

    bl_idname = "dmorph.slider_add"
    bl_label = "Add Slider"

    name: StringProperty(name="Name", default="")
    model_key: StringProperty(name="Shape Key", default="")

    def execute(self, context):
        ob = _template(context)
        model_key = self.model_key
        if not model_key:
            # A sensible default: the active shape key when it is a user key.
            active = ob.active_shape_key
            basis = shape_keys.reference_key(ob)
            if active is not None and active != basis and not active.name.startswith("dmorph:"):
                model_key = active.name
        slider = add_slider(ob, self.name, model_key=model_key)
        self.report({'INFO'}, f"Added slider '{slider.name}' to '{ob.name}'")
        return {'FINISHED'}


class DMORPH_OT_slider_remove(bpy.types.Operator):
    """Remove the active slider, its value property, keyframes and rig key"""

    bl_idname = "dmorph.slider_remove"
    bl_label = "Remove Slider"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        ob = _template(context)
        return ob is not None and len(ob.dmorph.sliders) > 0

    def execute(self, context):
        ob = _template(context)
        name = remove_slider(ob, ob.dmorph.active_slider)
        self.report({'INFO'}, f"Removed slider '{name}' from '{ob.name}'")
        return {'FINISHED'}


def _active_slider(context):
    ob = _template(context)
    if ob is None:
        return None
    settings = ob.dmorph
    if 0 <= settings.active_slider < len(settings.sliders):
        return settings.sliders[settings.active_slider]
    return None


class DMORPH_OT_merge_part_add(bpy.types.Operator):
    """Add a row to the active merge slider: the active part.* group, from a model"""

    bl_idname = "dmorph.merge_part_add"
    bl_label = "Add Merge Part"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        slider = _active_slider(context)
        return slider is not None and slider.kind == 'MERGE'

    def execute(self, context):
        ob = _template(context)
        slider = _active_slider(context)
        group = ob.vertex_groups.active
        part = group.name if group is not None and group.name.startswith("part.") else ""
        add_merge_part(slider, part)
        return {'FINISHED'}


class DMORPH_OT_merge_part_remove(bpy.types.Operator):
    """Remove the active row of the active merge slider"""

    bl_idname = "dmorph.merge_part_remove"
    bl_label = "Remove Merge Part"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        slider = _active_slider(context)
        return slider is not None and len(slider.merge_parts) > 0

    def execute(self, context):
        slider = _active_slider(context)
        index = min(slider.active_merge_part, len(slider.merge_parts) - 1)
        slider.merge_parts.remove(index)
        slider.active_merge_part = max(0, min(index, len(slider.merge_parts) - 1))
        return {'FINISHED'}


classes = (DMORPH_OT_slider_add, DMORPH_OT_slider_remove, DMORPH_OT_merge_part_add,
           DMORPH_OT_merge_part_remove)
