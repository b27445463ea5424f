# SPDX-License-Identifier: GPL-3.0-or-later
"""Every Blender API that differs between the versions we support (4.2 to 5.0).

Nothing else in the extension checks ``bpy.app.version``.

* Animation: Blender 4.4 introduced slotted actions and 5.0 removed
  ``Action.fcurves``; F-curves of an ID now live in the channel bag of the
  action slot the ID uses.

Differences handled without a branch, noted here so nobody adds one:

* A new driver F-curve holds two keyframes, (0, 0) and (1, 1), in 5.0 and
  a Generator modifier instead in 4.2; :func:`clear_driver_curve` removes
  both kinds before a rig sets its own keyframes.
* A new ``ShapeKey`` starts at value 1.0 in 5.0 (0.0 in 4.2);
  ``shape_keys.write_key`` sets 0 on every key it creates.
* In 4.2 ``bpy.props`` data of an ID is stored among its custom
  properties (``ob.keys()`` lists ``"dmorph"``); in 5.0 it is separate. Code
  that looks at custom properties only looks at the ``dm_*`` slider values.
"""

import bpy

__all__ = ["action_fcurves", "remove_fcurves", "rename_fcurves", "clear_driver_curve",
           "node_tree", "BLEND_RELATIVE_PATH"]


def _fcurve_owner(id_data):
    """What holds the keyframe F-curves of ``id_data``: the action itself
    (4.2/4.3), the channel bag of its slot (4.4+), or None."""
    anim = id_data.animation_data
    if anim is None or anim.action is None:
        return None
    action = anim.action
    if not hasattr(action, "slots"):
        return action  # before slotted actions: one F-curve list per action
    slot = anim.action_slot
    if slot is None:
        return None
    from bpy_extras.anim_utils import action_get_channelbag_for_slot

    return action_get_channelbag_for_slot(action, slot)


def action_fcurves(id_data):
    """The keyframe F-curves animating ``id_data`` (a list, maybe empty)."""
    owner = _fcurve_owner(id_data)
    return [] if owner is None else list(owner.fcurves)


def remove_fcurves(id_data, data_path):
    """Remove the keyframe F-curves of ``id_data`` on ``data_path``.

    Returns
    -------
    int
        How many were removed.
    """
    owner = _fcurve_owner(id_data)
    if owner is None:
        return 0
    doomed = [fc for fc in owner.fcurves if fc.data_path == data_path]
    for fc in doomed:
        owner.fcurves.remove(fc)
    return len(doomed)


def rename_fcurves(id_data, old_path, new_path):
    """Point the keyframe F-curves of ``id_data`` on ``old_path`` at ``new_path``."""
    owner = _fcurve_owner(id_data)
    if owner is None:
        return 0
    moved = [fc for fc in owner.fcurves if fc.data_path == old_path]
    for fc in moved:
        fc.data_path = new_path
    return len(moved)


def clear_driver_curve(fcurve):
    """Remove every keyframe point and modifier of a driver F-curve."""
    for modifier in list(fcurve.modifiers):
        fcurve.modifiers.remove(modifier)
    points = fcurve.keyframe_points
    if hasattr(points, "clear"):
        points.clear()
    else:
        while len(points):
            points.remove(points[0], fast=True)


# Options for a path property whose default starts with "//": 5.0 warns when a
# path property without PATH_SUPPORTS_BLEND_RELATIVE is given one; 4.2 refuses
# the option at registration. (Between the two it was not checked here, so
# only 5.0 and later get it.)
BLEND_RELATIVE_PATH = (frozenset({'PATH_SUPPORTS_BLEND_RELATIVE'})
                       if tuple(bpy.app.version) >= (5, 0, 0) else frozenset())


def node_tree(id_data):
    """The node tree of a new material or world, made where the Blender has
    none yet: 4.2 makes them without nodes (``use_nodes`` switches them on),
    5.0 always gives one and deprecates ``use_nodes`` (to go in 6.0)."""
    if id_data.node_tree is None:
        id_data.use_nodes = True
    return id_data.node_tree
