# SPDX-License-Identifier: GPL-3.0-or-later
"""Mesh objects to and from numpy arrays.

Reads go through the attribute layers (``position``, ``.corner_vert``) and
``polygons.foreach_get`` which Blender copies at memory speed; the triangles
come from :func:`core.mesh.triangulate_polygons`, so Blender and the
command line triangulate one mesh the same way. This module is also the one
place where object transforms are handled (:func:`vertices_in_space_of`).
"""

import contextlib
from dataclasses import dataclass

import bpy
import numpy as np

from ..core.mesh import triangulate_polygons
from ..core.meshfile import MeshFileError

__all__ = [
    "MeshArrays",
    "read_vertices",
    "read_polygons",
    "read_mesh",
    "append_object",
    "appended_object",
    "read_object_from_file",
    "evaluated_vertices",
    "write_vertices",
    "new_mesh_object",
    "decimated",
    "unseen_changes",
    "not_kept",
    "object_by_uid",
    "matrix_world",
    "space_of",
    "triangles_in_space_of",
    "vertices_in_space_of",
    "ensure_object_mode_data",
]


@dataclass
class MeshArrays:
    """A Blender mesh as arrays.

    Attributes
    ----------
    V : (n, 3) float64 array
        Vertex positions in the object's local frame.
    F : (m, 3) int64 array
        Fan triangles of the polygons.
    face_polygon : (m,) int64 array
        The polygon each triangle came from.
    loop_vertices : (L,) int64 array
        Vertex of every polygon corner.
    loop_starts, loop_totals : (P,) int64 arrays
        First corner and corner count of each polygon.
    """

    V: np.ndarray
    F: np.ndarray
    face_polygon: np.ndarray
    loop_vertices: np.ndarray
    loop_starts: np.ndarray
    loop_totals: np.ndarray


def _mesh_of(ob):
    if ob is None or ob.type != 'MESH':
        kind = "nothing" if ob is None else f"a {ob.type.lower()} object"
        name = "" if ob is None else f"'{ob.name}' "
        raise TypeError(f"{name}is {kind}, not a mesh object")
    return ob.data


def ensure_object_mode_data(ob):
    """Flush Edit Mode changes of ``ob`` into its mesh, so reads see what the
    user sees. A no-op outside Edit Mode."""
    if ob is not None and ob.mode == 'EDIT':
        ob.update_from_editmode()


def _layer(me, name, domain):
    """An attribute layer by name, or None (names like ``.corner_vert`` are
    internal and always present on a mesh with corners)."""
    layer = me.attributes.get(name)
    if layer is not None and layer.domain == domain:
        return layer
    return None


def read_vertices(ob):
    """Local vertex positions of a mesh object.

    Returns
    -------
    V : (n, 3) float64 array
    """
    me = _mesh_of(ob)
    ensure_object_mode_data(ob)
    n = len(me.vertices)
    co = np.empty(3 * n, dtype=np.float32)
    position = _layer(me, "position", 'POINT')
    if position is not None:
        position.data.foreach_get("vector", co)
    else:
        me.vertices.foreach_get("co", co)
    return co.reshape(n, 3).astype(np.float64)


def read_polygons(me):
    """Polygon corners of a mesh datablock.

    Returns
    -------
    loop_vertices : (L,) int64 array
    loop_starts, loop_totals : (P,) int64 arrays
    """
    n_loops, n_polys = len(me.loops), len(me.polygons)
    loop_vertices = np.empty(n_loops, dtype=np.int32)
    corner_vert = _layer(me, ".corner_vert", 'CORNER')
    if corner_vert is not None:
        corner_vert.data.foreach_get("value", loop_vertices)
    else:
        me.loops.foreach_get("vertex_index", loop_vertices)
    loop_starts = np.empty(n_polys, dtype=np.int32)
    loop_totals = np.empty(n_polys, dtype=np.int32)
    me.polygons.foreach_get("loop_start", loop_starts)
    me.polygons.foreach_get("loop_total", loop_totals)
    return (loop_vertices.astype(np.int64), loop_starts.astype(np.int64),
            loop_totals.astype(np.int64))


def read_mesh(ob):
    """A mesh object's vertices and triangles, as it is now (also in Edit Mode).

    Parameters
    ----------
    ob : bpy.types.Object
        A mesh object.

    Returns
    -------
    MeshArrays
        ``V`` in the object's local frame; ``F`` the fan triangulation of its
        polygons (vertex order kept) with ``face_polygon``.
    """
    V = read_vertices(ob)
    loop_vertices, loop_starts, loop_totals = read_polygons(ob.data)
    if len(loop_totals):
        F, face_polygon = triangulate_polygons(loop_vertices, loop_starts, loop_totals)
    else:
        F = np.zeros((0, 3), dtype=np.int64)
        face_polygon = np.zeros(0, dtype=np.int64)
    return MeshArrays(V, F, face_polygon, loop_vertices, loop_starts, loop_totals)


def append_object(path, object_name):
    """Append object ``object_name`` of the .blend file ``path`` into this one
    (with what it uses: its data, the objects its drivers read).

    Returns
    -------
    bpy.types.Object

    Raises
    ------
    core.meshfile.MeshFileError
        The file has no such object; names the file and the objects it has.
    """
    with bpy.data.libraries.load(path, link=False) as (data_from, data_to):
        if object_name not in data_from.objects:
            raise MeshFileError(f"{path}: has no object named {object_name!r} "
                                f"(objects: {', '.join(sorted(data_from.objects)) or 'none'})")
        data_to.objects = [object_name]
    return data_to.objects[0]


@contextlib.contextmanager
def appended_object(path, object_name):
    """Object ``object_name`` of the .blend file ``path``, appended for the
    block (:func:`append_object`) and removed, with its data, after it."""
    ob = append_object(path, object_name)
    try:
        yield ob
    finally:
        data = ob.data
        bpy.data.objects.remove(ob)
        # The appended data (a mesh, or a camera's data) is ours to drop too.
        if data is not None and data.users == 0:
            bpy.data.batch_remove([data])


def read_object_from_file(path, object_name):
    """The mesh of object ``object_name`` in the .blend file ``path`` (its base
    mesh, local frame), appended for the read and removed again.

    Returns
    -------
    MeshArrays

    Raises
    ------
    core.meshfile.MeshFileError
        The file has no such object, or it is not a mesh; names both.
    """
    spec = f"{path}:{object_name}"
    with appended_object(path, object_name) as ob:
        if ob.type != 'MESH':
            raise MeshFileError(f"{spec}: is a {ob.type.lower()} object, not a mesh")
        return read_mesh(ob)


def evaluated_vertices(ob, frame=None):
    """Vertices of ``ob`` as Blender evaluates them (shape keys, drivers,
    modifiers), at ``frame`` when given.

    Returns
    -------
    (n, 3) float64 array
        Local frame; the float32 values Blender holds.
    """
    if frame is not None:
        bpy.context.scene.frame_set(frame)
    bpy.context.view_layer.update()
    evaluated = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = evaluated.to_mesh()
    try:
        co = np.empty(3 * len(me.vertices), dtype=np.float32)
        me.vertices.foreach_get("co", co)
    finally:
        evaluated.to_mesh_clear()
    return co.reshape(-1, 3).astype(np.float64)


def write_vertices(me, V):
    """Overwrite the vertex positions of a mesh datablock, (n, 3)."""
    V = np.asarray(V, dtype=np.float32)
    if V.shape != (len(me.vertices), 3):
        raise ValueError(f"mesh '{me.name}' has {len(me.vertices)} vertices, got positions of "
                         f"shape {V.shape}")
    position = _layer(me, "position", 'POINT')
    if position is not None:
        position.data.foreach_set("vector", V.ravel())
    else:
        me.vertices.foreach_set("co", V.ravel())
    me.update()


def _as_polygons(polygons_or_F):
    """(loop_vertices, loop_starts, loop_totals) from an (m, 3) array or a
    list of vertex-index sequences."""
    if isinstance(polygons_or_F, np.ndarray) and polygons_or_F.ndim == 2:
        F = polygons_or_F.astype(np.int64)
        k = F.shape[1]
        return F.ravel(), k * np.arange(len(F), dtype=np.int64), np.full(len(F), k, np.int64)
    totals = np.array([len(p) for p in polygons_or_F], dtype=np.int64)
    loops = np.fromiter((int(i) for p in polygons_or_F for i in p), dtype=np.int64,
                        count=int(totals.sum()))
    return loops, np.cumsum(totals) - totals, totals


def new_mesh_object(name, V, polygons_or_F, collection=None):
    """Make a mesh object from arrays, linked into a collection.

    Parameters
    ----------
    name : str
        Name of the object and of its mesh.
    V : (n, 3) float array
    polygons_or_F : (m, k) int array or sequence of int sequences
        Triangles / quads as an array, or polygons of any sizes.
    collection : bpy.types.Collection, optional
        Defaults to the scene's master collection.

    Returns
    -------
    bpy.types.Object
    """
    V = np.asarray(V, dtype=np.float32).reshape(-1, 3)
    loop_vertices, loop_starts, loop_totals = _as_polygons(polygons_or_F)
    if len(loop_vertices) and (loop_vertices.min() < 0 or loop_vertices.max() >= len(V)):
        raise ValueError(f"'{name}': polygon corners use vertex indices outside 0..{len(V) - 1}")
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(V))
    me.loops.add(len(loop_vertices))
    me.polygons.add(len(loop_totals))
    if len(V):
        me.attributes["position"].data.foreach_set("vector", V.ravel())
    if len(loop_vertices):
        me.attributes[".corner_vert"].data.foreach_set(
            "value", loop_vertices.astype(np.int32))
        me.polygons.foreach_set("loop_start", loop_starts.astype(np.int32))
    # Edges are derived from the polygons; update() without them would leave
    # the mesh edgeless, which modifiers and Edit Mode do not expect.
    me.update(calc_edges=True)
    ob = bpy.data.objects.new(name, me)
    (collection or bpy.context.scene.collection).objects.link(ob)
    return ob


# Modifiers that change no vertex position (normals, UVs, weights, particles).
_SHAPE_KEEPING_MODIFIERS = frozenset((
    'UV_PROJECT', 'UV_WARP', 'WEIGHTED_NORMAL', 'NORMAL_EDIT', 'VERTEX_WEIGHT_EDIT',
    'VERTEX_WEIGHT_MIX', 'VERTEX_WEIGHT_PROXIMITY', 'DATA_TRANSFER', 'PARTICLE_SYSTEM',
    'COLLISION', 'SURFACE'))


def unseen_changes(ob):
    """What makes the shape Blender shows of ``ob`` differ from its mesh as
    :func:`read_mesh` reads it: its modifiers shown in the viewport that can
    move or add vertices, and its shape keys in effect (relative keys,
    neither muted nor at 0).

    Returns
    -------
    list of str
        ``"modifier 'Subdivision'"``, ``"shape key 'Open' at 0.50"``; empty
        when the viewport shows the mesh as it is.
    """
    found = [f"modifier '{mod.name}'" for mod in ob.modifiers
             if mod.show_viewport and mod.type not in _SHAPE_KEEPING_MODIFIERS]
    keys = ob.data.shape_keys if ob.type == 'MESH' else None
    if keys is not None:
        if not keys.use_relative:
            found.append("absolute shape keys")
        else:
            found += [f"shape key '{kb.name}' at {kb.value:.2f}" for kb in keys.key_blocks
                      if kb != keys.reference_key and not kb.mute and kb.value != 0.0
                      and kb.relative_key != kb]
    return found


def not_kept(id_data):
    """Why changes to the data-block ``id_data`` are not saved with this file,
    or "": linked from a library, or a library override (both are read
    again from the library when the file opens; a shape key added to an
    overridden mesh is gone then too).

    Returns
    -------
    str
        ``"linked from the library '//lib.blend'"``, ``"a library override"`` or "".
    """
    if id_data is None:
        return ""
    if id_data.library is not None:
        return f"linked from the library '{id_data.library.filepath}'"
    if id_data.override_library is not None:
        return "a library override"
    return ""


def object_by_uid(uid):
    """The object whose ``session_uid`` is ``uid``, or None: found by identity,
    so a rename does not lose it and another object that took its name is
    not it."""
    return next((ob for ob in bpy.data.objects if ob.session_uid == uid), None)


def matrix_world(ob):
    """Object-to-world transform of ``ob`` as a (4, 4) float64 array."""
    return np.array(ob.matrix_world, dtype=np.float64)


def space_of(source_ob, target_ob):
    """The map of local coordinates of ``source_ob`` into the local frame of
    ``target_ob``, and whether it mirrors.

    Returns
    -------
    to_target : callable
        ``(n, 3) array -> (n, 3) float64 array``; non-finite input stays
        non-finite (callers check and name the object).
    mirrors : bool
        The map turns the source inside out (a negative scale on one of the
        two objects): Blender draws a mirrored object with its winding
        reversed, so its triangles wound the other way round are what the
        user sees there (:func:`triangles_in_space_of`).
    """
    M = np.linalg.inv(matrix_world(target_ob)) @ matrix_world(source_ob)

    def to_target(V):
        with np.errstate(invalid="ignore", over="ignore"):
            return np.asarray(V, dtype=np.float64) @ M[:3, :3].T + M[:3, 3]

    return to_target, bool(np.linalg.det(M[:3, :3]) < 0)


def triangles_in_space_of(source_ob, target_ob, F):
    """The triangles ``F`` (m, 3) of ``source_ob`` as they face in the local
    frame of ``target_ob``: wound the other way round when the map between
    the two mirrors (:func:`space_of`), so their normals point where Blender
    draws them."""
    return F[:, ::-1] if space_of(source_ob, target_ob)[1] else F


def vertices_in_space_of(source_ob, target_ob):
    """The vertices of ``source_ob`` expressed in the local frame of ``target_ob``.

    This is the one place object transforms enter: a model object placed
    anywhere in the scene is compared with the template in the template's
    own coordinates.

    Returns
    -------
    (n, 3) float64 array
    """
    return space_of(source_ob, target_ob)[0](read_vertices(source_ob))


def decimated(V, F, ratio=0.5):
    """A surface remeshed by Blender's Decimate modifier (collapse): another
    topology for the same shape, as correspondence tests and benchmarks need.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    ratio : float
        Share of the faces to keep.

    Returns
    -------
    Vd : (p, 3) float64 array
    Fd : (q, 3) int64 array
        Read from the evaluated mesh; the temporary object and mesh are removed.
    """
    ob = new_mesh_object("dmorph_decimate", V, F)
    mesh = ob.data
    try:
        modifier = ob.modifiers.new("decimate", 'DECIMATE')
        modifier.ratio = ratio
        evaluated = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
        me = evaluated.to_mesh()
        try:
            Vd = np.empty(3 * len(me.vertices))
            me.vertices.foreach_get("co", Vd)
            me.calc_loop_triangles()
            Fd = np.empty(3 * len(me.loop_triangles), dtype=np.int32)
            me.loop_triangles.foreach_get("vertices", Fd)
        finally:
            evaluated.to_mesh_clear()
    finally:
        bpy.data.objects.remove(ob)
        bpy.data.meshes.remove(mesh)
    return Vd.reshape(-1, 3), Fd.reshape(-1, 3).astype(np.int64)
