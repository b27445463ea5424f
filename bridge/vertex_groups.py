# SPDX-License-Identifier: GPL-3.0-or-later
"""Vertex group weights to and from numpy.

Blender has no bulk read for vertex groups: the weights live in per-vertex
lists (``MeshVertex.groups``). Measured on a 100,489-vertex grid with a
second, overlapping group (bpy 5.0.1, this machine, one run each):

=====================  ==========  ==========  ==========
group holds            1 % verts   50 % verts  all verts
=====================  ==========  ==========  ==========
one pass over groups   57 ms       66 ms       76 ms
``weight(i)`` per vert 87 ms       56 ms       26 ms
=====================  ==========  ==========  ==========

``weight(i)`` raises for vertices outside the group, so its cost depends on
the painting; the one pass is steady and is what :func:`read_weights` does.
Writes call ``VertexGroup.add`` once per distinct weight.
"""

import numpy as np

__all__ = ["read_weights", "write_weights"]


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
    from .mesh import ensure_object_mode_data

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
