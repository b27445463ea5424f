# SPDX-License-Identifier: GPL-3.0-or-later
"""Drivers to and from plain data, so they can be copied from one ID to another.

:func:`read_drivers` describes the driver F-curves of an ID under a data-path
prefix (``key_blocks["Smile"].``) as dicts of plain values: the driver (type,
expression, ``use_self``), its variables and their targets, the F-curve's
keyframes (the driver's mapping curve) and modifiers. A target's ID is held
by ``(id_type, name)``, not as a Blender reference, so a description stays
safe while other code runs; :func:`write_driver` resolves it again (through
a caller's ``remap``) and rebuilds the driver on another ID and path.

Settings are copied through the RNA of each object (every writable plain
property: numbers, enums, booleans, strings, number arrays), so what a
Blender version adds (a target's ``context_property``, fallback values) comes
along without a version check.
"""

import bpy

from .compat import clear_driver_curve

__all__ = ["read_drivers", "write_driver", "remove_drivers", "resolve_id", "DriverCopyError"]

# ``DriverTarget.id_type`` -> the ``bpy.data`` collection holding such IDs.
ID_COLLECTIONS = {
    'OBJECT': "objects", 'MESH': "meshes", 'KEY': "shape_keys", 'ARMATURE': "armatures",
    'SCENE': "scenes", 'MATERIAL': "materials", 'CAMERA': "cameras", 'LIGHT': "lights",
    'WORLD': "worlds", 'TEXT': "texts", 'ACTION': "actions", 'IMAGE': "images",
    'NODETREE': "node_groups", 'COLLECTION': "collections", 'CURVE': "curves",
    'TEXTURE': "textures", 'LATTICE': "lattices", 'GREASEPENCIL': "grease_pencils",
    'SPEAKER': "speakers", 'PARTICLE': "particles", 'LIGHT_PROBE': "lightprobes",
    'CURVES': "hair_curves", 'POINTCLOUD': "pointclouds", 'VOLUME': "volumes",
    'MOVIECLIP': "movieclips", 'MASK': "masks", 'SOUND': "sounds", 'FONT': "fonts",
    'LINESTYLE': "linestyles", 'PALETTE': "palettes", 'CACHEFILE': "cache_files",
    'WINDOWMANAGER': "window_managers", 'WORKSPACE': "workspaces", 'SCREEN': "screens",
    'LIBRARY': "libraries", 'PAINTCURVE': "paint_curves", 'BRUSH': "brushes",
}

# Properties that are state, not settings (or set through their own path).
_SKIP = {"rna_type", "id", "id_type", "type", "is_valid", "is_fallback_used",
         "select_control_point", "select_left_handle", "select_right_handle", "show_expanded",
         "active", "co_ui"}
# A keyframe's handle types before its handles (setting a type may move them).
_POINT_ORDER = ("interpolation", "handle_left_type", "handle_right_type", "co", "handle_left",
                "handle_right")


class DriverCopyError(Exception):
    """A driver that cannot be rebuilt (an F-curve modifier with control points, say)."""


def _values(rna_object):
    """Every writable plain property of ``rna_object``: {identifier: value}."""
    out = {}
    for prop in rna_object.bl_rna.properties:
        if prop.identifier in _SKIP or prop.is_readonly or prop.type in ('POINTER', 'COLLECTION'):
            continue
        value = getattr(rna_object, prop.identifier)
        out[prop.identifier] = tuple(value) if getattr(prop, "is_array", False) else value
    return out


def _apply(rna_object, values, first=()):
    """Set ``values`` on ``rna_object``, the names in ``first`` before the rest
    (a modifier's ``poly_order`` before its ``coefficients``)."""
    for name in [*first, *(n for n in values if n not in first)]:
        if name in values and hasattr(rna_object, name):
            setattr(rna_object, name, values[name])


def _target(target):
    values = _values(target)
    values["id_type"] = target.id_type
    values["id"] = None if target.id is None else target.id.name
    return values


def _describe(fcurve, prefix):
    driver = fcurve.driver
    modifiers = []
    for modifier in fcurve.modifiers:
        if any(p.type == 'COLLECTION' and p.identifier != "rna_type"
               for p in modifier.bl_rna.properties):
            raise DriverCopyError(f"driver on {fcurve.data_path}: its {modifier.type.lower()} "
                                  "modifier has control points, which are not copied")
        modifiers.append({"type": modifier.type, "values": _values(modifier)})
    curve = _values(fcurve)
    del curve["data_path"], curve["array_index"]  # the copy's own, set by driver_add
    return {
        "path": fcurve.data_path[len(prefix):], "index": fcurve.array_index,
        "curve": curve, "driver": dict(_values(driver), type=driver.type),
        "variables": [{"name": v.name, "type": v.type,
                       "targets": [_target(t) for t in v.targets]} for v in driver.variables],
        "keyframes": [_values(k) for k in fcurve.keyframe_points],
        "modifiers": modifiers,
    }


def read_drivers(id_data, prefix):
    """The drivers of ``id_data`` whose data path starts with ``prefix``.

    Parameters
    ----------
    id_data : bpy.types.ID
    prefix : str
        E.g. ``'key_blocks["Smile"].'``; each description's ``path`` is the rest.

    Returns
    -------
    list of dict
        Plain values only (see the module notes).

    Raises
    ------
    DriverCopyError
    """
    anim = id_data.animation_data
    if anim is None:
        return []
    return [_describe(fc, prefix) for fc in anim.drivers if fc.data_path.startswith(prefix)]


def resolve_id(id_type, name):
    """The ID of type ``id_type`` called ``name`` in this file, or None."""
    collection = getattr(bpy.data, ID_COLLECTIONS.get(id_type, ""), None)
    return None if collection is None or name is None else collection.get(name)


def remove_drivers(id_data, prefix):
    """Remove the drivers of ``id_data`` whose data path starts with ``prefix``.

    Returns
    -------
    int
        How many were removed.
    """
    anim = id_data.animation_data
    if anim is None:
        return 0
    doomed = [fc for fc in anim.drivers if fc.data_path.startswith(prefix)]
    for fc in doomed:
        anim.drivers.remove(fc)
    return len(doomed)


def write_driver(id_data, prefix, description, remap=None):
    """Rebuild a described driver on ``id_data`` at ``prefix + description["path"]``.

    Parameters
    ----------
    id_data : bpy.types.ID
    prefix : str
    description : dict
        One item of :func:`read_drivers`.
    remap : callable, optional
        ``remap(id_type, name) -> (id_type, name)``: where a variable's
        target points now (a self-reference of the source turned into the
        target, say); identity by default.

    Returns
    -------
    bpy.types.FCurve
    """
    path = prefix + description["path"]
    try:
        fcurve = id_data.driver_add(path, description["index"])
    except TypeError:  # a property that is not an array takes no index
        fcurve = id_data.driver_add(path)
    clear_driver_curve(fcurve)
    driver = fcurve.driver
    for variable in list(driver.variables):
        driver.variables.remove(variable)
    for var in description["variables"]:
        new = driver.variables.new()
        new.name, new.type = var["name"], var["type"]
        for target, values in zip(new.targets, var["targets"]):
            id_type, name = values["id_type"], values["id"]
            if remap is not None and name is not None:
                id_type, name = remap(id_type, name)
            if var["type"] == 'SINGLE_PROP':
                target.id_type = id_type
            target.id = resolve_id(id_type, name)
            _apply(target, {k: v for k, v in values.items() if k not in ("id", "id_type")})
    _apply(driver, description["driver"])
    points = fcurve.keyframe_points
    points.add(len(description["keyframes"]))
    for point, values in zip(points, description["keyframes"]):
        _apply(point, values, first=_POINT_ORDER)
    for modifier in description["modifiers"]:
        _apply(fcurve.modifiers.new(modifier["type"]), modifier["values"], first=("poly_order",))
    _apply(fcurve, description["curve"])
    fcurve.update()
    return fcurve
