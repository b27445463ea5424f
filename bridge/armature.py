# SPDX-License-Identifier: GPL-3.0-or-later
"""Armatures to and from numpy: the bone tree, pose rotations, binding a mesh.

Shared by the photo-pose and the depth-driving features, so it stays
generic: :func:`read_skeleton` gives the rest bone tree in armature space,
:func:`apply_pose` writes pose-bone rotations (never moves bones in Edit
Mode, so the rest pose and the bind stay intact), :func:`read_pose` and
:func:`posed_joints` read them back. :func:`new_armature` builds an
armature from arrays (tests, made subjects) and :func:`bind_mesh` binds a
mesh to an armature with Blender's automatic (heat) weights, falling back
to distance-to-bone weights in numpy when Blender's solver leaves vertices
unweighted.

Conventions: local rotations are (3, 3) matrices relative to each bone's
rest frame, expressed in that frame: exactly the rotation part of
``PoseBone.matrix_basis``; rest frames are the rotation of
``Bone.matrix_local`` (columns x, y, z; y along the bone).
"""

import bpy
import numpy as np
from mathutils import Matrix

from ..core import humanoid
from ..core.errors import InputError
from ..core.skeleton import Skeleton
from . import vertex_groups
from .mesh import new_mesh_object, read_vertices

__all__ = ["ArmatureError", "read_skeleton", "apply_pose", "read_pose",
           "posed_joints", "reset_pose", "new_armature", "new_humanoid_rig", "bind_mesh",
           "bind_rigid", "distance_weights"]


class ArmatureError(InputError):
    """The object is not an armature or cannot be bound/posed; names the object."""


def _armature(ob):
    if ob is None or ob.type != 'ARMATURE':
        what = "nothing" if ob is None else f"'{ob.name}' ({ob.type.lower()})"
        raise ArmatureError(f"an armature object is needed, got {what}")
    return ob


def read_skeleton(arm_ob):
    """The rest bone tree of ``arm_ob`` (armature space), bones in Blender's
    order (parents before children).

    Returns
    -------
    core.skeleton.Skeleton
    """
    bones = _armature(arm_ob).data.bones
    names = tuple(b.name for b in bones)
    index = {n: i for i, n in enumerate(names)}
    parents = np.array([index[b.parent.name] if b.parent else -1 for b in bones], dtype=np.int64)
    heads = np.array([b.head_local for b in bones], dtype=np.float64).reshape(-1, 3)
    tails = np.array([b.tail_local for b in bones], dtype=np.float64).reshape(-1, 3)
    rest = np.array([np.array(b.matrix_local, dtype=np.float64)[:3, :3] for b in bones])
    return Skeleton(names, parents, heads, tails, rest.reshape(-1, 3, 3))


def apply_pose(arm_ob, rotations, root_translation=None, names=None):
    """Write pose-bone rotations (and a root offset) to ``arm_ob``.

    Parameters
    ----------
    arm_ob : bpy.types.Object
    rotations : (b, 3, 3) float array
        Local rotations (``matrix_basis`` rotation) in the order of
        ``names``, default the armature's bone order.
    root_translation : (3,) float array, optional
        Where the root head moves, armature space, relative to its rest
        position; applied to every root bone.
    names : sequence of str, optional

    Notes
    -----
    Rotation mode becomes QUATERNION and scale 1 for the posed bones; the
    depsgraph is updated so evaluated meshes follow at once.
    """
    pose = _armature(arm_ob).pose
    bones = arm_ob.data.bones
    names = [b.name for b in bones] if names is None else list(names)
    rotations = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    if len(rotations) != len(names):
        raise ArmatureError(f"'{arm_ob.name}': {len(names)} bones but {len(rotations)} rotations")
    shift = np.zeros(3) if root_translation is None else np.asarray(root_translation, float)
    for name, R in zip(names, rotations):
        pb = pose.bones.get(name)
        if pb is None:
            raise ArmatureError(f"'{arm_ob.name}' has no bone '{name}'")
        pb.rotation_mode = 'QUATERNION'
        pb.rotation_quaternion = Matrix(R.tolist()).to_quaternion()
        pb.scale = (1.0, 1.0, 1.0)
        if pb.bone.parent is None:
            rest = np.array(pb.bone.matrix_local, dtype=np.float64)[:3, :3]
            # Pose location is in the bone's rest frame.
            pb.location = (rest.T @ shift).tolist()
        else:
            pb.location = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()


def reset_pose(arm_ob):
    """Every pose bone back to its rest transform."""
    for pb in _armature(arm_ob).pose.bones:
        pb.location = (0.0, 0.0, 0.0)
        pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
        pb.rotation_euler = (0.0, 0.0, 0.0)
        pb.scale = (1.0, 1.0, 1.0)
    bpy.context.view_layer.update()


def read_pose(arm_ob):
    """Local rotations (b, 3, 3) of every pose bone, armature bone order."""
    pose = _armature(arm_ob).pose
    return np.array([np.array(pose.bones[b.name].matrix_basis, dtype=np.float64)[:3, :3]
                     for b in arm_ob.data.bones])


def posed_joints(arm_ob):
    """Posed heads and tails ((b, 3), (b, 3)) in armature space, bone order."""
    bpy.context.view_layer.update()
    pose = _armature(arm_ob).pose
    pbs = [pose.bones[b.name] for b in arm_ob.data.bones]
    heads = np.array([pb.head for pb in pbs], dtype=np.float64).reshape(-1, 3)
    tails = np.array([pb.tail for pb in pbs], dtype=np.float64).reshape(-1, 3)
    return heads, tails


def new_armature(name, names, parents, heads, tails, collection=None, connect=True):
    """Make an armature object from arrays (armature space = object space).

    Parameters
    ----------
    name : str
    names : sequence of str, (b,)
    parents : (b,) int array
        -1 for roots; a parent must come before its children.
    heads, tails : (b, 3) float arrays
    collection : bpy.types.Collection, optional
    connect : bool
        Connect a child whose head lies on its parent's tail.

    Returns
    -------
    bpy.types.Object
    """
    heads = np.asarray(heads, dtype=np.float64)
    tails = np.asarray(tails, dtype=np.float64)
    arm = bpy.data.armatures.new(name)
    ob = bpy.data.objects.new(name, arm)
    (collection or bpy.context.scene.collection).objects.link(ob)
    view_layer = bpy.context.view_layer
    previous = view_layer.objects.active
    view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        edit = []
        for i, n in enumerate(names):
            eb = arm.edit_bones.new(n)
            eb.head = heads[i].tolist()
            eb.tail = tails[i].tolist()
            p = int(parents[i])
            if p >= 0:
                if p >= i:
                    raise ArmatureError(f"'{name}': bone '{n}' comes before its parent")
                eb.parent = edit[p]
                eb.use_connect = connect and bool(np.allclose(heads[i], tails[p], atol=1e-9))
            edit.append(eb)
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')
        view_layer.objects.active = previous
    return ob


def _armature_modifier(mesh_ob, arm_ob):
    mod = next((m for m in mesh_ob.modifiers if m.type == 'ARMATURE' and m.object == arm_ob), None)
    if mod is None:
        mod = mesh_ob.modifiers.new("Armature", 'ARMATURE')
        mod.object = arm_ob
    mod.use_vertex_groups = True
    mod.use_bone_envelopes = False
    return mod


def _segment_distances(P, heads, tails):
    """Distance (n, b) of points P (n, 3) to bone segments."""
    ab = tails - heads                                     # (b, 3)
    t = np.einsum("nbk,bk->nb", P[:, None, :] - heads[None], ab) / np.einsum("bk,bk->b", ab, ab)
    t = np.clip(t, 0.0, 1.0)
    closest = heads[None] + t[..., None] * ab[None]
    return np.linalg.norm(P[:, None, :] - closest, axis=2)


def distance_weights(V, heads, tails, falloff=8.0, cutoff=0.01, chunk=20000):
    """Skinning weights by distance to the bone segments (an envelope-like fallback).

    ``w_ib ∝ (d_min,i / d_ib)^falloff``, dropped below ``cutoff``: the
    nearest bone dominates, bones about as near (at a joint) blend in, and
    a limb across a gap (the other leg at 2.6 times the distance) gets
    nothing; rows sum to 1.

    Parameters
    ----------
    V : (n, 3) float array
        Vertices, armature space.
    heads, tails : (b, 3) float arrays
    falloff : float
    cutoff : float
        Relative weights below this are dropped before normalising.
    chunk : int
        Vertices per block (bounds the (chunk, b) work arrays).

    Returns
    -------
    (n, b) float64 array
    """
    V = np.asarray(V, dtype=np.float64)
    W = np.empty((len(V), len(heads)))
    for s in range(0, len(V), chunk):
        d = _segment_distances(V[s:s + chunk], heads, tails)
        dmin = d.min(axis=1, keepdims=True)
        w = (np.maximum(dmin, 1e-9) / np.maximum(d, 1e-9)) ** falloff
        w[w < cutoff] = 0.0
        W[s:s + chunk] = w / w.sum(axis=1, keepdims=True)
    return W


def _write_weight_matrix(mesh_ob, names, W, levels=1000.0):
    # Quantised to 1/levels so VertexGroup.add runs once per distinct value.
    W = np.round(W * levels) / levels
    for b, name in enumerate(names):
        vertex_groups.write_weights(mesh_ob, name, W[:, b])


def new_humanoid_rig(made, armature_name="Body", mesh_name="BodyMesh", weight_levels=200.0):
    """A :func:`core.humanoid.humanoid` model as a Blender rig, as a user's would be.

    The armature of :data:`core.humanoid.BONES`, a Limit Rotation constraint
    (local space) on every hinge of :data:`core.humanoid.HINGES`, and the
    model's rest mesh with its weights as vertex groups (quantised to
    ``1/weight_levels``) and an Armature modifier.

    Returns
    -------
    arm_ob, mesh_ob : bpy.types.Object
    """
    names = made.skeleton.names
    heads = np.array([b[2] for b in humanoid.BONES])
    tails = np.array([b[3] for b in humanoid.BONES])
    arm_ob = new_armature(armature_name, names, made.skeleton.parents, heads, tails)
    for name, (axis, (lo, hi)) in humanoid.HINGES.items():
        con = arm_ob.pose.bones[name].constraints.new('LIMIT_ROTATION')
        con.owner_space = 'LOCAL'
        for k, letter in enumerate("xyz"):
            setattr(con, f"use_limit_{letter}", True)
            setattr(con, f"min_{letter}", lo if k == axis else 0.0)
            setattr(con, f"max_{letter}", hi if k == axis else 0.0)
    mesh_ob = new_mesh_object(mesh_name, made.V_rest, made.F)
    _write_weight_matrix(mesh_ob, names, made.weights, weight_levels)
    mesh_ob.modifiers.new("Armature", 'ARMATURE').object = arm_ob
    return arm_ob, mesh_ob


def _mesh_in_armature_space(mesh_ob, arm_ob):
    V = read_vertices(mesh_ob)
    M = np.linalg.inv(np.array(arm_ob.matrix_world)) @ np.array(mesh_ob.matrix_world)
    return V @ M[:3, :3].T + M[:3, 3]


def bind_rigid(mesh_ob, arm_ob, bone_of_vertex):
    """Bind each vertex wholly to one bone (vertex groups + Armature modifier).

    Parameters
    ----------
    bone_of_vertex : (n,) int array
        Index into the armature's bone order.
    """
    names = [b.name for b in _armature(arm_ob).data.bones]
    bone_of_vertex = np.asarray(bone_of_vertex, dtype=np.int64)
    W = np.zeros((len(bone_of_vertex), len(names)))
    W[np.arange(len(bone_of_vertex)), bone_of_vertex] = 1.0
    _write_weight_matrix(mesh_ob, names, W)
    return _armature_modifier(mesh_ob, arm_ob)


def _unweighted(mesh_ob, names):
    """Vertices that no bone's vertex group weights."""
    present = [n for n in names if n in mesh_ob.vertex_groups]
    if not present:
        return np.arange(len(mesh_ob.data.vertices))
    W = vertex_groups.read_group_weights(mesh_ob, present)
    return np.flatnonzero(W.sum(axis=0) <= 0.0)


def bind_mesh(mesh_ob, arm_ob, method='AUTO'):
    """Bind a mesh (a merged model, say) to an armature.

    Parameters
    ----------
    mesh_ob, arm_ob : bpy.types.Object
    method : {'AUTO', 'DISTANCE'}
        'AUTO' runs Blender's automatic weights
        (``object.parent_set(type='ARMATURE_AUTO')``, bone heat) and, if
        that fails or leaves vertices without any weight (heat fails on
        meshes that are not watertight or have several shells that
        intersect), writes :func:`distance_weights` instead. 'DISTANCE'
        goes straight to those.

    Returns
    -------
    str
        The method used: 'AUTO' or 'DISTANCE'.
    """
    _armature(arm_ob)
    if mesh_ob is None or mesh_ob.type != 'MESH':
        raise ArmatureError(f"a mesh object is needed to bind to '{arm_ob.name}'")
    names = [b.name for b in arm_ob.data.bones]
    used = 'DISTANCE'
    if method == 'AUTO':
        view_layer = bpy.context.view_layer
        for o in view_layer.objects:
            o.select_set(False)
        mesh_ob.select_set(True)
        arm_ob.select_set(True)
        try:
            with bpy.context.temp_override(active_object=arm_ob, object=arm_ob,
                                           selected_objects=[mesh_ob, arm_ob],
                                           selected_editable_objects=[mesh_ob, arm_ob]):
                view_layer.objects.active = arm_ob
                bpy.ops.object.parent_set(type='ARMATURE_AUTO', keep_transform=True)
            if len(_unweighted(mesh_ob, names)) == 0:
                used = 'AUTO'
        except RuntimeError:
            pass
    elif method != 'DISTANCE':
        raise ValueError(f"unknown binding method {method!r}; use 'AUTO' or 'DISTANCE'")
    if used == 'DISTANCE':
        skel = read_skeleton(arm_ob)
        W = distance_weights(_mesh_in_armature_space(mesh_ob, arm_ob), skel.heads, skel.tails)
        _write_weight_matrix(mesh_ob, names, W)
        _armature_modifier(mesh_ob, arm_ob)
    bpy.context.view_layer.update()
    return used
