# SPDX-License-Identifier: GPL-3.0-or-later
"""Vertex group weights to and from numpy.

Blender has no bulk read for vertex groups: the weights live in per-vertex
lists (``MeshVertex.groups``). ``VertexGroup.weight(i)`` raises for vertices
outside the group, so its cost depends on the painting (it is fastest on a
group that holds every vertex, slowest on a small part); one pass over the
vertices' groups costs about the same whatever the painting, and is what
:func:`read_weights` does (``benchmarks/bench_bridge.py`` times both).
Writes call ``VertexGroup.add`` once per distinct weight.
"""

import bmesh
import bpy
import numpy as np

from .mesh import ensure_object_mode_data

__all__ = ["read_weights", "read_group_weights", "write_weights", "selected_vertices",
           "assign_weight", "remove_from_group"]


def _group(ob, name):
    group = ob.vertex_groups.get(name)
    if group is None:
        raise KeyError(f"'{ob.name}' has no vertex group '{name}'")
    return group


def read_weights(ob, name):
    """Weight of every vertex in a vertex group, 0 where a vertex is not in it.

    Returns
    -------
    (n,) float64 array
    """
    ensure_object_mode_data(ob)
    index = _group(ob, name).index
    vertices = ob.data.vertices
    w = np.zeros(len(vertices))
    for v in vertices:
        for g in v.groups:
            if g.group == index:
                w[v.index] = g.weight
                break
    return w


def read_group_weights(ob, names):
    """Weights of several vertex groups in one pass over the vertices.

    Parameters
    ----------
    ob : bpy.types.Object
    names : sequence of str
        Existing vertex groups.

    Returns
    -------
    (k, n) float64 array
        Row i holds group ``names[i]``, 0 where a vertex is not in it.
    """
    ensure_object_mode_data(ob)
    row = {_group(ob, name).index: i for i, name in enumerate(names)}
    vertices = ob.data.vertices
    W = np.zeros((len(names), len(vertices)))
    if not row:
        return W
    for v in vertices:
        for g in v.groups:
            i = row.get(g.group)
            if i is not None:
                W[i, v.index] = g.weight
    return W


def selected_vertices(ob):
    """Indices of the selected vertices of a mesh object (the Edit-Mode
    selection is flushed first), (k,) int64."""
    ensure_object_mode_data(ob)
    vertices = ob.data.vertices
    select = np.zeros(len(vertices), dtype=bool)
    vertices.foreach_get("select", select)
    return np.flatnonzero(select)


def select_vertices(ob, mask):
    """Select exactly the vertices of ``mask`` in Edit Mode (and the edges
    and faces they close), as a user's selection; ``ob`` is left in Edit Mode.

    The vertices are written in one bulk write to the mesh, which Edit Mode
    reads on entering; the edges' and faces' old selection is dropped first
    (Edit Mode would select their vertices again), and the flush to edges and
    faces is BMesh's.

    Parameters
    ----------
    ob : bpy.types.Object
        The active mesh object.
    mask : (n,) bool array
    """
    if ob.mode == 'EDIT':
        bpy.ops.object.mode_set(mode='OBJECT')
    me = ob.data
    me.vertices.foreach_set("select", np.asarray(mask, dtype=bool))
    for name in (".select_edge", ".select_poly"):
        stale = me.attributes.get(name)
        if stale is not None:
            me.attributes.remove(stale)
    me.update()
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_mode(type='VERT')
    bm = bmesh.from_edit_mesh(me)
    bm.select_flush_mode()
    bmesh.update_edit_mesh(me)


def assign_weight(ob, name, indices, weight=1.0):
    """Give the vertices ``indices`` the weight ``weight`` in group ``name``
    (made if missing); other vertices keep theirs. Object Mode only: Blender
    refuses ``VertexGroup.add`` in Edit Mode.

    Returns
    -------
    bpy.types.VertexGroup
    """
    group = ob.vertex_groups.get(name) or ob.vertex_groups.new(name=name)
    indices = np.asarray(indices, dtype=np.int64)
    if len(indices):
        group.add(indices.tolist(), float(weight), 'REPLACE')
    return group


def remove_from_group(ob, name, indices):
    """Take the vertices ``indices`` out of group ``name`` (Object Mode only)."""
    group = _group(ob, name)
    indices = np.asarray(indices, dtype=np.int64)
    if len(indices):
        group.remove(indices.tolist())
    return group


def write_weights(ob, name, w):
    """Set a vertex group to the weights ``w`` (n,), creating it if needed.

    Vertices of weight 0 are left out of the group, which reads back as 0.

    Returns
    -------
    bpy.types.VertexGroup
    """
    w = np.asarray(w, dtype=np.float64)
    n = len(ob.data.vertices)
    if w.shape != (n,):
        raise ValueError(f"'{ob.name}' has {n} vertices, got weights of shape {w.shape}")
    if not np.isfinite(w).all():
        raise ValueError(f"weights for '{ob.name}' group '{name}' are not finite")
    group = ob.vertex_groups.get(name) or ob.vertex_groups.new(name=name)
    group.remove(list(range(n)))
    # Blender stores float32 weights; group equal ones so add() runs once each.
    w32 = np.clip(w, 0.0, 1.0).astype(np.float32)
    values, inverse = np.unique(w32, return_inverse=True)
    for k, value in enumerate(values):
        if value == 0.0:
            continue
        group.add(np.flatnonzero(inverse == k).tolist(), float(value), 'REPLACE')
    return group
