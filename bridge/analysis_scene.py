# SPDX-License-Identifier: GPL-3.0-or-later
"""The analysis in the scene: a 3D scatter of the first three β (Fig. 3b).

One small sphere and one text object per model, three axes with labels,
all in the collection "DM Analysis", with materials coloured by group so
the scatter renders in Workbench, EEVEE and Cycles alike. A camera and a sun
are added to the collection when the scene has no camera, so a headless
render shows the scatter at once.

Everything made here carries the custom property ``dm_analysis`` so a rerun
replaces exactly what the previous run made and nothing else.
"""

import math

import bmesh
import bpy
import numpy as np
from mathutils import Vector

from ..core.chart import PALETTE
from . import compat

__all__ = ["COLLECTION_NAME", "TAG", "build_scatter", "clear_scatter", "scatter_objects"]

COLLECTION_NAME = "DM Analysis"
TAG = "dm_analysis"
# Text stands upright facing -Y, towards the default front view and camera.
_UPRIGHT = (math.pi / 2, 0.0, 0.0)


def _collection(scene, create=True):
    coll = bpy.data.collections.get(COLLECTION_NAME)
    if coll is None and create:
        coll = bpy.data.collections.new(COLLECTION_NAME)
    if coll is not None and create and coll.name not in scene.collection.children:
        scene.collection.children.link(coll)
    return coll


def scatter_objects():
    """Objects a previous :func:`build_scatter` made, by role."""
    coll = bpy.data.collections.get(COLLECTION_NAME)
    if coll is None:
        return []
    return [ob for ob in coll.objects if TAG in ob.keys()]


def clear_scatter():
    """Remove what :func:`build_scatter` made (its objects, meshes, curves and
    materials); other objects a user put into the collection stay."""
    datas = {}
    for ob in scatter_objects():
        if ob.data is not None:
            datas[ob.data.as_pointer()] = ob.data   # the points share one mesh
        bpy.data.objects.remove(ob)
    for data in datas.values():
        if data.users == 0:
            if isinstance(data, bpy.types.Mesh):
                bpy.data.meshes.remove(data)
            elif isinstance(data, bpy.types.Curve):
                bpy.data.curves.remove(data)
            elif isinstance(data, bpy.types.Camera):
                bpy.data.cameras.remove(data)
            elif isinstance(data, bpy.types.Light):
                bpy.data.lights.remove(data)
    for mat in [m for m in bpy.data.materials if TAG in m.keys() and m.users == 0]:
        bpy.data.materials.remove(mat)


def _material(name, rgb):
    mat = bpy.data.materials.get(name)
    if mat is None:
        mat = bpy.data.materials.new(name)
    mat[TAG] = True
    rgba = (*[float(c) for c in rgb], 1.0)
    mat.diffuse_color = rgba          # Workbench (color_type MATERIAL) and the viewport
    tree = compat.node_tree(mat)
    if tree is not None:
        for node in tree.nodes:
            if node.type == 'BSDF_PRINCIPLED':
                node.inputs["Base Color"].default_value = rgba
    return mat


def _srgb_to_linear(c):
    c = np.asarray(c, dtype=np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _sphere_mesh(name, radius):
    me = bpy.data.meshes.new(name)
    bm = bmesh.new()
    try:
        bmesh.ops.create_uvsphere(bm, u_segments=16, v_segments=8, radius=radius)
        bm.to_mesh(me)
    finally:
        bm.free()
    for poly in me.polygons:
        poly.use_smooth = True
    return me


def _box_mesh(name, half_extents):
    me = bpy.data.meshes.new(name)
    bm = bmesh.new()
    try:
        bmesh.ops.create_cube(bm, size=2.0)
        for v in bm.verts:  # the cube spans -1..1 on every axis
            v.co = Vector((v.co.x * half_extents[0], v.co.y * half_extents[1],
                           v.co.z * half_extents[2]))
        bm.to_mesh(me)
    finally:
        bm.free()
    return me


def _link(coll, ob, role, **props):
    coll.objects.link(ob)
    ob[TAG] = role
    for key, value in props.items():
        ob[key] = value
    return ob


def _text(coll, name, body, location, size, material, role="label"):
    curve = bpy.data.curves.new(name, type='FONT')
    curve.body = body
    curve.size = size
    curve.align_x = 'LEFT'
    curve.align_y = 'CENTER'
    curve.materials.append(material)
    ob = bpy.data.objects.new(name, curve)
    ob.location = location
    ob.rotation_euler = _UPRIGHT
    return _link(coll, ob, role)


def build_scatter(scene, names, beta, groups, explained_ratio=None, extent=4.0,
                  add_camera=None):
    """Make (or remake) the 3D scatter of the first three β.

    Parameters
    ----------
    scene : bpy.types.Scene
    names : list of str
    beta : (s, n) float array
        Only the first three columns are drawn; missing ones are 0.
    groups : (s,) int array
        1-based group numbers; they pick the colours (core.chart.PALETTE).
    explained_ratio : (n,) float array, optional
        Shown in the axis labels.
    extent : float
        The farthest model is put this far (Blender units) from the origin;
        the same factor scales all three axes, so the picture is not distorted.
    add_camera : bool, optional
        Add a camera and a sun aimed at the scatter; by default only when the
        scene has no camera.

    Returns
    -------
    dict
        ``{"collection", "points": [objects], "labels": [objects], "scale": float}``;
        a point's position is ``scale * beta[:3]``.
    """
    clear_scatter()
    coll = _collection(scene)
    beta = np.asarray(beta, dtype=np.float64)
    xyz = np.zeros((len(beta), 3))
    xyz[:, :min(3, beta.shape[1])] = beta[:, :3]
    reach = float(np.max(np.linalg.norm(xyz, axis=1))) if len(xyz) else 0.0
    scale = extent / reach if reach > 0 else 1.0
    P = xyz * scale
    radius = 0.06 * extent
    sphere = _sphere_mesh("DM Analysis point", radius)
    # One material slot on the shared mesh, linked per object, so each point
    # takes its group's colour while all points share one sphere mesh.
    sphere.materials.append(None)
    text_mat = _material("DM Analysis text", (0.02, 0.02, 0.02))
    axis_mat = _material("DM Analysis axis", (0.35, 0.35, 0.35))
    points, labels = [], []
    for i, name in enumerate(names):
        g = int(groups[i])
        mat = _material(f"DM Analysis group {g}",
                        _srgb_to_linear(PALETTE[(g - 1) % len(PALETTE)]))
        ob = bpy.data.objects.new(f"DM {name}", sphere)
        ob.location = P[i]
        _link(coll, ob, "point", dm_model=name, dm_group=g,
              dm_beta=[float(v) for v in beta[i]])
        slot = ob.material_slots[0]
        slot.link = 'OBJECT'
        slot.material = mat
        points.append(ob)
        label = _text(coll, f"DM label {name}", name,
                      P[i] + Vector((1.6 * radius, 0.0, 0.8 * radius)), 1.8 * radius, text_mat)
        label["dm_model"] = name
        labels.append(label)
    thickness = 0.008 * extent
    for k, axis in enumerate("XYZ"):
        half = [thickness] * 3
        half[k] = extent * 1.25
        me = _box_mesh(f"DM Analysis axis {axis}", half)
        me.materials.append(axis_mat)
        ob = bpy.data.objects.new(f"DM axis beta{k + 1}", me)
        _link(coll, ob, "axis")
        end = [0.0, 0.0, 0.0]
        end[k] = extent * 1.3
        text = f"beta{k + 1}"
        if explained_ratio is not None and k < len(explained_ratio):
            text += f" ({100 * float(explained_ratio[k]):.1f}%)"
        elif k >= beta.shape[1]:
            text += " (none)"
        _text(coll, f"DM axis label beta{k + 1}", text, end, 2.0 * radius, text_mat, "axis_label")
    if add_camera is None:
        add_camera = scene.camera is None
    if add_camera:
        cam = bpy.data.objects.new("DM Analysis camera", bpy.data.cameras.new("DM Analysis camera"))
        cam.data.lens = 35
        cam.location = Vector((0.9, -2.6, 1.1)) * (2.1 * extent)
        cam.rotation_euler = (-cam.location).to_track_quat('-Z', 'Y').to_euler()
        _link(coll, cam, "camera")
        scene.camera = cam
        sun = bpy.data.objects.new("DM Analysis sun", bpy.data.lights.new("DM Analysis sun", 'SUN'))
        sun.rotation_euler = (math.radians(40), math.radians(10), math.radians(30))
        sun.data.energy = 3.0
        _link(coll, sun, "light")
    return {"collection": coll, "points": points, "labels": labels, "scale": scale}
