# SPDX-License-Identifier: GPL-3.0-or-later
"""Adding and removing ω-sliders of a template object, and setting their values.

A slider's value is the custom property ``ob["dm_<name>"]``
(:mod:`properties.template` keeps it in step with the slider item); its rig
keys are ``dmorph:<name>`` and the in-betweens ``dmorph:<name>@<k>``.
"""

from ..bridge import compat, shape_keys
from ..core.errors import InputError
from ..properties.template import (PART_PREFIX, ensure_slider_prop, slider_key_names,
                                   unique_slider_name)
from .template import is_rig_key

__all__ = ["add_slider", "remove_slider", "set_slider_value", "default_model_key",
           "active_slider", "active_part_group", "add_merge_part", "remove_merge_part"]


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
    (the linear key and the in-betweens). Not in Edit Mode (InputError).

    Returns
    -------
    str
        The removed slider's name.
    """
    settings = ob.dmorph
    if not 0 <= index < len(settings.sliders):
        raise InputError(f"'{ob.name}' has no slider number {index}")
    if ob.mode == 'EDIT':
        # Leaving Edit Mode writes the edited mesh's keys back: removed ones return.
        raise InputError(f"'{ob.name}' is in Edit Mode: leave it to remove a slider (its rig "
                         "keys would come back when Edit Mode is left)")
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
        raise InputError(f"'{ob.name}' has no slider '{name}'")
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


def default_model_key(ob):
    """The model a new slider starts with: the active shape key when it is a
    user's key (not the Basis, not one of the rig's), else none ("")."""
    active = ob.active_shape_key
    basis = shape_keys.reference_key(ob)
    if active is not None and active != basis and not is_rig_key(active.name):
        return active.name
    return ""


def active_slider(ob):
    """The template's active slider item, or None."""
    if ob is None:
        return None
    settings = ob.dmorph
    if 0 <= settings.active_slider < len(settings.sliders):
        return settings.sliders[settings.active_slider]
    return None


def active_part_group(ob):
    """The active vertex group of ``ob`` when it is a part (``part.*``), else ""."""
    group = ob.vertex_groups.active
    return group.name if group is not None and group.name.startswith(PART_PREFIX) else ""


def remove_merge_part(slider, index=None):
    """Remove row ``index`` (default the active one) of a merge slider; the
    next row becomes the active one."""
    index = min(slider.active_merge_part if index is None else index, len(slider.merge_parts) - 1)
    slider.merge_parts.remove(index)
    slider.active_merge_part = max(0, min(index, len(slider.merge_parts) - 1))
