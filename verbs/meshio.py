# SPDX-License-Identifier: GPL-3.0-or-later
"""Mesh arguments of the verbs: files, or ``file.blend:Object`` read through Blender."""

import os

from ..core.meshfile import MeshFileError, Polygons, read_mesh, write_mesh

ORDER_KEEPING_SUFFIXES = (".obj", ".ply", ".off")


def split_blend_spec(spec):
    """'scene.blend:Horse' -> ('scene.blend', 'Horse'); other paths -> (spec, None)."""
    head, sep, name = spec.rpartition(":")
    if sep and head.lower().endswith(".blend") and name:
        return head, name
    return spec, None


def load_mesh(spec):
    """Read a mesh argument.

    Parameters
    ----------
    spec : str
        A mesh file path, or ``path.blend:ObjectName`` for a mesh object in a
        .blend file (its base mesh, in the object's local frame).

    Returns
    -------
    core.meshfile.Polygons
    """
    path, object_name = split_blend_spec(spec)
    if object_name is None:
        return read_mesh(path)
    if not os.path.isfile(path):
        raise MeshFileError(f"{path}: no such file")
    import bpy

    from ..bridge.mesh import read_mesh as read_blender_mesh

    with bpy.data.libraries.load(path, link=False) as (data_from, data_to):
        if object_name not in data_from.objects:
            raise MeshFileError(f"{path}: has no object named {object_name!r} "
                                f"(objects: {', '.join(sorted(data_from.objects)) or 'none'})")
        data_to.objects = [object_name]
    ob = data_to.objects[0]
    try:
        if ob.type != 'MESH':
            raise MeshFileError(f"{spec}: is a {ob.type.lower()} object, not a mesh")
        arrays = read_blender_mesh(ob)
        return Polygons(arrays.V, arrays.loop_vertices, arrays.loop_starts, arrays.loop_totals)
    finally:
        data = ob.data
        bpy.data.objects.remove(ob)
        # The appended data (a mesh, or a camera's data) is ours to drop too.
        if data is not None and data.users == 0:
            bpy.data.batch_remove([data])


def save_mesh(path, V, template):
    """Write ``V`` with the template's faces; formats that keep vertex order only.

    Parameters
    ----------
    path : str
    V : (n, 3) float array
    template : core.meshfile.Polygons
    """
    suffix = os.path.splitext(path)[1].lower()
    if suffix == ".stl":
        raise MeshFileError(f"{path}: STL stores no shared vertices, so it cannot keep the "
                            "template's vertex order; write OBJ, PLY or OFF")
    if suffix not in ORDER_KEEPING_SUFFIXES:
        raise MeshFileError(f"{path}: cannot write {suffix or 'a file without suffix'!r} "
                            f"(use one of {', '.join(ORDER_KEEPING_SUFFIXES)})")
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise MeshFileError(f"{path}: folder {directory} does not exist")
    write_mesh(path, V, template)
