# SPDX-License-Identifier: GPL-3.0-or-later
"""Correspondence markers as vertex groups ``marker.<name>``.

A marker is a vertex group holding one vertex, on the template and on a
target; markers pair by name. A group of several vertices stands for their
(weighted) centroid; since the fit pairs vertices, the mesh vertex nearest
that centroid represents it.

Blender has no bulk read of vertex-group membership (``VertexGroup`` lists
no members and groups are not attributes), so :func:`marker_vertices` makes
one pass over the vertices' group lists for all marker groups together, in
the way :func:`bridge.vertex_groups.read_group_weights` does, keeping only
the few members instead of a dense (k, n) array. Writes go through
``VertexGroup.add`` in Object Mode and through the bmesh deform layer in
Edit Mode (where ``VertexGroup.add`` is refused), so adding a marker never
leaves the mode the user is in.
"""

import re

import numpy as np

from ..core.errors import InputError
from . import vertex_groups
from .mesh import ensure_object_mode_data, read_vertices

__all__ = ["MARKER_PREFIX", "MarkerError", "marker_group_names", "marker_names",
           "marker_vertices", "marker_positions_index", "pair_markers", "MarkerPairs",
           "next_marker_name", "add_marker", "rename_marker", "remove_marker",
           "active_vertex", "group_name"]

MARKER_PREFIX = "marker."


class MarkerError(InputError):
    """Markers that cannot be read, paired or written; the message names the object."""


def group_name(name):
    """``marker.<name>`` for a bare name; a full group name is kept."""
    name = name.strip()
    return name if name.startswith(MARKER_PREFIX) else MARKER_PREFIX + name


def marker_group_names(ob):
    """The ``marker.*`` vertex groups of ``ob``, in group order."""
    return [g.name for g in ob.vertex_groups
            if g.name.startswith(MARKER_PREFIX) and len(g.name) > len(MARKER_PREFIX)]


def marker_names(ob):
    """Bare marker names (``"001"`` for ``marker.001``), in group order."""
    return [n[len(MARKER_PREFIX):] for n in marker_group_names(ob)]


def marker_vertices(ob, names=None):
    """The member vertices and weights of marker groups, in one pass.

    Parameters
    ----------
    ob : bpy.types.Object
        A mesh object (Edit Mode changes are flushed first).
    names : sequence of str, optional
        Group names; every ``marker.*`` group by default.

    Returns
    -------
    dict
        Group name -> ((k,) int64 vertex indices, (k,) float64 weights);
        empty arrays for an empty group.
    """
    ensure_object_mode_data(ob)
    names = marker_group_names(ob) if names is None else list(names)
    slot = {}
    for name in names:
        group = ob.vertex_groups.get(name)
        if group is None:
            raise MarkerError(f"'{ob.name}' has no vertex group '{name}'")
        slot[group.index] = name
    members = {name: ([], []) for name in names}
    if slot:
        for v in ob.data.vertices:
            for g in v.groups:
                name = slot.get(g.group)
                if name is not None and g.weight > 0:
                    members[name][0].append(v.index)
                    members[name][1].append(g.weight)
    return {name: (np.array(idx, dtype=np.int64), np.array(w, dtype=np.float64))
            for name, (idx, w) in members.items()}


def marker_positions_index(V, indices, weights):
    """The vertex standing for a marker group: its only vertex, or for
    several the mesh vertex nearest their weighted centroid (a ring of
    vertices stands for the vertex in its middle).

    Parameters
    ----------
    V : (n, 3) float array
    indices : (k,) int array, k >= 1
    weights : (k,) float array

    Returns
    -------
    int
    """
    indices = np.asarray(indices, dtype=np.int64)
    if len(indices) == 1:
        return int(indices[0])
    w = np.asarray(weights, dtype=np.float64)
    centroid = (V[indices] * w[:, None]).sum(axis=0) / w.sum()
    return int(np.argmin(np.linalg.norm(V - centroid, axis=1)))


class MarkerPairs:
    """Marker pairs of a template and a target, matched by name.

    Attributes
    ----------
    names : list of str
        Group names present on both objects, in the template's group order.
    pairs : (k, 2) int64 array
        ``(template vertex, target vertex)`` per name.
    template_only, target_only : list of str
        Marker groups with no partner on the other object.
    several : list of str
        Groups holding more than one vertex (the vertex nearest their centroid is used).
    """

    def __init__(self, names, pairs, template_only, target_only, several):
        self.names = names
        self.pairs = pairs
        self.template_only = template_only
        self.target_only = target_only
        self.several = several

    @property
    def unpaired(self):
        return self.template_only + self.target_only

    def several_warning(self):
        """The warning that groups of several vertices stand for one, or ""."""
        if not self.several:
            return ""
        return ("markers of several vertices use the vertex nearest their centroid: "
                + ", ".join(self.several[:6]) + (" ..." if len(self.several) > 6 else ""))


def pair_markers(template, target, V_template=None, V_target=None):
    """Pair the marker groups of two mesh objects by name.

    Parameters
    ----------
    template, target : bpy.types.Object
    V_template, V_target : (n, 3) float arrays, optional
        Local vertex positions, for groups of several vertices (read when omitted).

    Returns
    -------
    MarkerPairs

    Raises
    ------
    MarkerError
        A paired marker group holds no vertex (the object and group are named).
    """
    t_names, s_names = marker_group_names(template), marker_group_names(target)
    s_set, t_set = set(s_names), set(t_names)
    names = [n for n in t_names if n in s_set]
    template_only = [n for n in t_names if n not in s_set]
    target_only = [n for n in s_names if n not in t_set]
    pairs = np.zeros((len(names), 2), dtype=np.int64)
    several = []
    for col, ob, V in ((0, template, V_template), (1, target, V_target)):
        members = marker_vertices(ob, names)
        for row, name in enumerate(names):
            idx, w = members[name]
            if len(idx) == 0:
                raise MarkerError(f"'{ob.name}': marker group '{name}' holds no vertex of "
                                  "weight above 0 (assign one vertex to it, or remove the "
                                  "marker)")
            if len(idx) > 1:
                if V is None:
                    V = read_vertices(ob)
                if name not in several:
                    several.append(name)
            pairs[row, col] = idx[0] if len(idx) == 1 else marker_positions_index(V, idx, w)
    return MarkerPairs(names, pairs, template_only, target_only, several)


def next_marker_name(*objects):
    """The first free ``marker.NNN`` (001, 002, ...) on all the objects."""
    used = set()
    for ob in objects:
        used.update(g.name for g in ob.vertex_groups)
    numbers = [int(m.group(1)) for n in used
               for m in [re.fullmatch(re.escape(MARKER_PREFIX) + r"(\d+)", n)] if m]
    k = max(numbers, default=0) + 1
    while f"{MARKER_PREFIX}{k:03d}" in used:
        k += 1
    return f"{MARKER_PREFIX}{k:03d}"


def add_marker(ob, name, vertex):
    """Make the vertex group ``name`` holding the one vertex ``vertex``.

    Works in Object Mode and in Edit Mode (through the bmesh deform layer).

    Raises
    ------
    MarkerError
        The group exists already, or the vertex index is out of range.
    """
    n = len(ob.data.vertices)
    if ob.mode == 'EDIT':
        import bmesh

        bm = bmesh.from_edit_mesh(ob.data)
        n = len(bm.verts)
    if not 0 <= int(vertex) < n:
        raise MarkerError(f"'{ob.name}': vertex {int(vertex)} is outside 0..{n - 1}")
    if ob.vertex_groups.get(name) is not None:
        raise MarkerError(f"'{ob.name}' already has a vertex group '{name}'")
    if ob.mode == 'EDIT':
        group = ob.vertex_groups.new(name=name)
        deform = bm.verts.layers.deform.verify()
        bm.verts.ensure_lookup_table()
        bm.verts[int(vertex)][deform][group.index] = 1.0
        bmesh.update_edit_mesh(ob.data, loop_triangles=False, destructive=False)
        return group
    return vertex_groups.assign_weight(ob, name, [int(vertex)], 1.0)


def rename_marker(ob, old, new):
    """Rename a marker group; raises MarkerError when ``new`` is taken."""
    group = ob.vertex_groups.get(old)
    if group is None:
        raise MarkerError(f"'{ob.name}' has no marker '{old}'")
    if old != new and ob.vertex_groups.get(new) is not None:
        raise MarkerError(f"'{ob.name}' already has a vertex group '{new}'")
    group.name = new
    return group


def remove_marker(ob, name):
    """Remove a marker group if the object has it; True when removed."""
    group = ob.vertex_groups.get(name)
    if group is None:
        return False
    ob.vertex_groups.remove(group)
    return True


def active_vertex(ob):
    """The vertex a user picked on ``ob`` in Edit Mode: the active vertex of
    the selection history, else the only selected vertex.

    Returns
    -------
    int

    Raises
    ------
    MarkerError
        No active vertex and not exactly one selected vertex.
    """
    if ob.mode == 'EDIT':
        import bmesh

        bm = bmesh.from_edit_mesh(ob.data)
        bm.verts.index_update()
        active = bm.select_history.active
        if isinstance(active, bmesh.types.BMVert) and active.select:
            return active.index
    selected = vertex_groups.selected_vertices(ob)
    if len(selected) == 1:
        return int(selected[0])
    raise MarkerError(f"'{ob.name}': select one vertex in Edit Mode (or make one vertex "
                      f"active); {len(selected)} are selected")
