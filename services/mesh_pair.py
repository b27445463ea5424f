# SPDX-License-Identifier: GPL-3.0-or-later
"""The check every two-object workflow starts with: two different mesh
objects, the ones it writes to not in Edit Mode and, where it writes shape
keys, with a mesh whose keys are saved and play by their values (the wrap,
Transfer Shape Keys, Transfer Animation; the rig and its bake ask
:func:`check_keys_writable` too)."""

from ..bridge.mesh import not_kept

__all__ = ["check_mesh_pair", "check_keys_writable"]


def check_keys_writable(ob, role, error):
    """Refuse an object whose written shape keys would not be saved (its mesh
    or its Key linked from a library or a library override: Blender reads
    those again from the library when the file opens) or would not play as
    keys of their own (absolute keys, which play as one sequence)."""
    for what, id_data in (("mesh", ob.data), ("shape keys", ob.data.shape_keys)):
        reason = not_kept(id_data)
        if reason:
            raise error(f"the {role} '{ob.name}': its {what} '{id_data.name}' is {reason}, "
                        "where a shape key written is not saved: make it local first "
                        "(Object > Relations > Make Local, with its object data)")
    keys = ob.data.shape_keys
    if keys is not None and not keys.use_relative:
        raise error(f"the {role} '{ob.name}': its shape keys are absolute (Relative is off in "
                    "its Shape Keys panel), so a key written there would join their sequence "
                    "and not play by its value: turn Relative on, or work on a copy")


def check_mesh_pair(first, second, roles, error, not_in_edit_mode, keys_written=()):
    """Refuse a missing object, one that is not a mesh, the same mesh twice,
    or an object in Edit Mode that the workflow reads or writes.

    Parameters
    ----------
    first, second : bpy.types.Object or None
    roles : (str, str)
        What messages call them ("template", "target").
    error : type
        The :class:`core.errors.InputError` subclass raised.
    not_in_edit_mode : dict str -> str
        Role -> why it must leave Edit Mode (the end of the message).
    keys_written : tuple of str
        Roles the workflow writes shape keys on (:func:`check_keys_writable`).
    """
    pair = ((first, roles[0]), (second, roles[1]))
    for ob, role in pair:
        if ob is None:
            raise error(f"no {role} object")
        if ob.type != 'MESH':
            raise error(f"the {role} '{ob.name}' is a {ob.type.lower()} object, not a mesh")
    if first == second or first.data == second.data:
        raise error(f"the {roles[1]} '{second.name}' is the {roles[0]} itself")
    for ob, role in pair:
        if role in not_in_edit_mode and ob.mode == 'EDIT':
            raise error(f"'{ob.name}' is in Edit Mode: leave it, {not_in_edit_mode[role]}")
        if role in keys_written:
            check_keys_writable(ob, role, error)
