# SPDX-License-Identifier: GPL-3.0-or-later
"""Marker pairs for the correspondence: vertex groups ``marker.<name>`` on the
template and on a target, paired by name.

The template is the active object; the target is the one set in the
Correspondence panel (``ob.dmorph_correspond.target``), else the other
selected mesh object. Pairs are added (from the active vertex of each
object in Edit Mode, or from given vertex indices), renamed, removed and
selected, and imported/exported as a text file of 0-based ``template
target`` vertex indices, one pair a line (what
:func:`core.correspond.read_markers` reads; the names follow as comments).
"""

import os
import re

import bmesh
import bpy

from ..bridge import markers as bm_markers
from ..bridge.markers import MARKER_PREFIX, MarkerError
from ..bridge.mesh import ensure_object_mode_data, not_kept
from ..core.atomic import open_replacing
from ..core.correspond import check_markers, read_markers
from ..core.mesh import MeshError

__all__ = ["pair_objects", "other_objects", "target_or_none", "check_kept", "active_marker",
           "marker_named", "add_pair", "rename_pair", "remove_pair", "select_pair",
           "export_pairs", "import_pairs"]


def pair_objects(context, target_name=""):
    """The template (active object) and the target of a marker or
    correspondence operator.

    The target is, in this order: the object named ``target_name``, the
    template's ``dmorph_correspond.target``, the one other selected mesh.

    Raises
    ------
    MarkerError
        No mesh template, a target that is missing, not a mesh or the
        template itself, or no single other selected mesh.
    """
    template = context.object
    if template is None or template.type != 'MESH':
        what = "nothing" if template is None else f"'{template.name}' ({template.type.lower()})"
        raise MarkerError(f"the active object must be the template mesh, not {what}")
    target = None
    if target_name:
        target = bpy.data.objects.get(target_name)
        if target is None:
            raise MarkerError(f"no object named '{target_name}'")
    else:
        settings = getattr(template, "dmorph_correspond", None)
        target = settings.target if settings is not None else None
        if target is None:
            others = other_objects(context, template)
            if len(others) != 1:
                raise MarkerError(
                    f"choose the target of '{template.name}': set it in the Correspondence "
                    f"panel or select exactly one other object ({len(others)} are selected)")
            target = others[0]
    if target.type != 'MESH':
        raise MarkerError(f"the target '{target.name}' is a {target.type.lower()} object, "
                          "not a mesh")
    if target == template or target.data == template.data:
        raise MarkerError(f"the target '{target.name}' is the template itself (or shares its mesh)")
    return template, target


def check_kept(*objects):
    """Refuse objects whose marker groups would not be saved: the object
    (the group names) or its mesh (the weights) linked from a library or a
    library override, which Blender reads again from the library when the
    file opens.

    Raises
    ------
    MarkerError
        Naming the object, the data and why.
    """
    for ob in objects:
        for what, id_data in (("object", ob), ("mesh", ob.data)):
            reason = not_kept(id_data)
            if reason:
                raise MarkerError(f"'{ob.name}': its {what} is {reason}, where marker groups "
                                  "are not saved: make it local first (Object > Relations > "
                                  "Make Local, with its object data)")


def active_marker(ob):
    """The active vertex group of ``ob`` when it is a marker, else ""."""
    group = ob.vertex_groups.active
    return group.name if group is not None and group.name.startswith(MARKER_PREFIX) else ""


def add_pair(template, target, template_vertex, target_vertex, name=""):
    """Add the marker ``name`` (``marker.NNN`` when empty) on both objects.

    A vertex index of -1 is the object's active vertex in Edit Mode.
    Nothing is written unless both groups can be made.

    Returns
    -------
    group : str
        The group name.
    template_vertex, target_vertex : int
    """
    check_kept(template, target)
    if template_vertex < 0:
        template_vertex = bm_markers.active_vertex(template)
    if target_vertex < 0:
        target_vertex = bm_markers.active_vertex(target)
    group = bm_markers.group_name(name) if name.strip() else \
        bm_markers.next_marker_name(template, target)
    if group == MARKER_PREFIX:
        raise MarkerError("a marker needs a name after 'marker.'")
    for ob, vertex in ((template, template_vertex), (target, target_vertex)):
        if ob.vertex_groups.get(group) is not None:
            raise MarkerError(f"'{ob.name}' already has a vertex group '{group}'")
        n = len(ob.data.vertices)
        if ob.mode == 'EDIT':
            ob.update_from_editmode()
            n = len(ob.data.vertices)
        if not 0 <= vertex < n:
            raise MarkerError(f"'{ob.name}': vertex {vertex} is outside 0..{n - 1}")
    bm_markers.add_marker(template, group, template_vertex)
    try:
        bm_markers.add_marker(target, group, target_vertex)
    except Exception:
        bm_markers.remove_marker(template, group)
        raise
    return group, template_vertex, target_vertex


def export_pairs(template, target, path):
    """Write the pairs as ``template target  # name`` lines.

    Returns
    -------
    MarkerPairs
    """
    found = bm_markers.pair_markers(template, target)
    lines = [f"# marker pairs: 0-based vertex indices, template '{template.name}' first, "
             f"then target '{target.name}'"]
    lines += [f"{a} {b}  # {name}" for name, (a, b) in zip(found.names, found.pairs.tolist())]
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise MarkerError(f"{path}: its folder does not exist")
    with open_replacing(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    return found


_NAMED = re.compile(r"^\s*\d+\s*[,:\s]\s*\d+\s*#\s*(\S+)\s*$")


def import_pairs(template, target, path, replace=False):
    """Make marker groups from a pair file on both objects.

    Names come from the ``# name`` comments that :func:`export_pairs`
    writes; other files get ``marker.NNN``. Pairs already present (same two
    vertices under any marker name) are skipped. All indices are checked
    before anything is written.

    Returns
    -------
    (added names, skipped count)
    """
    check_kept(template, target)
    for ob in (template, target):
        ensure_object_mode_data(ob)   # the vertex counts add_pair will see
    try:
        pairs = read_markers(path)
        pairs = check_markers(pairs, len(template.data.vertices), len(target.data.vertices),
                              f"{path} ({template.name} -> {target.name})")
    except MeshError as exc:
        raise MarkerError(str(exc)) from exc
    names = {}
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            match = _NAMED.match(line)
            if match and bm_markers.group_name(match.group(1)) != MARKER_PREFIX:
                a, b = (int(x) for x in re.findall(r"\d+", line.split("#", 1)[0])[:2])
                names[(a, b)] = bm_markers.group_name(match.group(1))
    if replace:
        for ob in (template, target):
            for name in bm_markers.marker_group_names(ob):
                bm_markers.remove_marker(ob, name)
    existing = set()
    if not replace:
        try:
            found = bm_markers.pair_markers(template, target)
            existing = {tuple(p) for p in found.pairs.tolist()}
        except MarkerError:
            pass  # an empty marker group: nothing to compare with; it is reported at the fit
    added, skipped = [], 0
    for a, b in pairs.tolist():
        if (a, b) in existing:
            skipped += 1
            continue
        name = names.get((a, b), "")
        if name and (template.vertex_groups.get(name) or target.vertex_groups.get(name)):
            name = ""
        added.append(add_pair(template, target, a, b, name)[0])
    return added, skipped


def other_objects(context, template):
    """The selected objects other than the template."""
    return [o for o in (getattr(context, "selected_objects", None) or ()) if o != template]


def target_or_none(context, template):
    """The target as :func:`pair_objects` would find it, or None (for drawing:
    no error)."""
    settings = getattr(template, "dmorph_correspond", None)
    if settings is not None and settings.target is not None:
        return settings.target
    others = other_objects(context, template)
    return others[0] if len(others) == 1 and others[0].type == 'MESH' else None


def marker_named(template, name, doing):
    """The marker group ``name`` (``marker.`` added when missing), or the
    template's active marker when ``name`` is empty.

    Raises
    ------
    MarkerError
        No name and no active marker; ``doing`` says what for ("rename").
    """
    group = bm_markers.group_name(name) if name else active_marker(template)
    if not group:
        raise MarkerError(f"'{template.name}' has no active marker to {doing}")
    return group


def _paired_or_alone(context, template, target_name):
    """The target of the pair, or None: an unpaired marker is handled on the template alone."""
    try:
        return pair_objects(context, target_name)[1]
    except MarkerError:
        return None


def rename_pair(template, target, old, new_name):
    """Rename the marker ``old`` to ``marker.<new_name>`` on both objects.

    Returns
    -------
    new : str
    owners : list of bpy.types.Object
        The objects that had it.
    """
    new = bm_markers.group_name(new_name)
    if new == MARKER_PREFIX:
        raise MarkerError("give the marker a new name")
    owners = [ob for ob in (template, target) if ob.vertex_groups.get(old) is not None]
    if not owners:
        raise MarkerError(f"neither '{template.name}' nor '{target.name}' has '{old}'")
    check_kept(*owners)
    for ob in owners:
        if old != new and ob.vertex_groups.get(new) is not None:
            raise MarkerError(f"'{ob.name}' already has a vertex group '{new}'")
    for ob in owners:
        bm_markers.rename_marker(ob, old, new)
    return new, owners


def remove_pair(context, template, name, target_name=""):
    """Remove the marker ``name`` from the template and from the target.

    Returns
    -------
    list of str
        The objects it was removed from.
    """
    target = _paired_or_alone(context, template, target_name)
    check_kept(*(ob for ob in (template, target)
                 if ob is not None and ob.vertex_groups.get(name) is not None))
    removed = [ob.name for ob in (template, target)
               if ob is not None and bm_markers.remove_marker(ob, name)]
    if not removed:
        raise MarkerError(f"no object has the marker '{name}'")
    return removed


def select_pair(context, template, name, target_name="", frame=True):
    """Select the marker's vertex on the template and on the target in Edit
    Mode (both objects edited together), its vertex the active element, and
    frame it in the 3D View.

    Returns
    -------
    dict of bpy.types.Object -> (k,) int array
        The vertices selected on each object.
    """
    target = _paired_or_alone(context, template, target_name)
    chosen = {}
    for ob in (template, target):
        if ob is None or ob.vertex_groups.get(name) is None:
            continue
        idx, _ = bm_markers.marker_vertices(ob, [name])[name]
        if len(idx) == 0:
            raise MarkerError(f"'{ob.name}': marker group '{name}' holds no vertex")
        chosen[ob] = idx
    if not chosen:
        raise MarkerError(f"no object has the marker '{name}'")
    if context.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    view_layer = context.view_layer
    for ob in view_layer.objects:
        if ob.select_get() and ob not in chosen:
            ob.select_set(False)
    for ob in chosen:
        ob.select_set(True)
    view_layer.objects.active = template
    # Both objects in Edit Mode together (multi-object editing), only the
    # marker's vertices selected, its vertex the active element.
    with context.temp_override(active_object=template, object=template,
                               selected_objects=list(chosen),
                               selected_editable_objects=list(chosen)):
        bpy.ops.object.mode_set(mode='EDIT')
        bpy.ops.mesh.select_mode(type='VERT')
        bpy.ops.mesh.select_all(action='DESELECT')
    for ob, idx in chosen.items():
        bm = bmesh.from_edit_mesh(ob.data)
        bm.verts.ensure_lookup_table()
        for i in idx.tolist():
            bm.verts[i].select = True
        bm.select_history.clear()
        bm.select_history.add(bm.verts[int(idx[0])])
        bmesh.update_edit_mesh(ob.data, loop_triangles=False, destructive=False)
    template.vertex_groups.active_index = template.vertex_groups[name].index
    if frame and context.area is not None and context.area.type == 'VIEW_3D':
        bpy.ops.view3d.view_selected()
    return chosen
