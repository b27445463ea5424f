# SPDX-License-Identifier: GPL-3.0-or-later
"""The Blender side of a framed render: the subject's evaluated vertices over
an animation, the camera placed by :mod:`core.framing`, and a ground plane.

Used by the Render Animation service and by the rig verb's ``--camera``.
"""

import numpy as np

import bpy
from mathutils import Matrix

from ..core import framing
from .mesh import evaluated_vertices, matrix_world, new_mesh_object

__all__ = ["camera_tangents", "subject_points", "add_camera", "add_ground"]


def camera_tangents(scene, camera_data):
    """Half-tangents (tan_x, tan_y) of the frame ``camera_data`` renders in ``scene``
    (its lens, sensor and sensor fit, the scene's output size and pixel aspect)."""
    r = scene.render
    return framing.frame_tangents(camera_data.lens, camera_data.sensor_width,
                                  camera_data.sensor_height, camera_data.sensor_fit,
                                  r.resolution_x, r.resolution_y,
                                  (r.pixel_aspect_x, r.pixel_aspect_y))


def _world_vertices(ob):
    """Evaluated vertices of ``ob`` in world space, at the scene's current frame."""
    V = evaluated_vertices(ob)
    M = matrix_world(ob)   # written back by the evaluation just run
    return V @ M[:3, :3].T + M[:3, 3]


def subject_points(scene, objects, frames, masks=None):
    """World positions the subject takes over ``frames``, reduced to their hull.

    Parameters
    ----------
    scene : bpy.types.Scene
    objects : list of bpy.types.Object
        Mesh objects, evaluated (shape keys, modifiers, animation) at each frame.
    frames : iterable of int
        The scene is left at the last of them.
    masks : dict, optional
        ``{object name: (n,) bool}`` keeps only those vertices of that object
        (its evaluated mesh must have the n vertices of its own).

    Returns
    -------
    (k, 3) float64 array
        The hull vertices of every frame's positions (:func:`core.framing.hull_points`):
        what a camera must hold for the silhouette of every frame.
    """
    kept = []
    for frame in frames:
        scene.frame_set(int(frame))
        for ob in objects:
            P = _world_vertices(ob)
            mask = None if masks is None else masks.get(ob.name)
            if mask is not None:
                if len(mask) != len(P):
                    raise ValueError(f"'{ob.name}': its modifiers change the vertex count "
                                     f"({len(mask)} -> {len(P)}), so its vertex groups do not "
                                     "name the rendered vertices")
                P = P[mask]
            kept.append(framing.hull_points(P))
    P = np.concatenate(kept) if kept else np.zeros((0, 3))
    return framing.hull_points(P)


def add_camera(scene, P, rotation, fill=0.8, like=None, lens=None, name="Camera",
               what="the subject"):
    """A perspective camera turned by ``rotation`` (3, 3) and placed so the
    points P (k, 3) fill share ``fill`` of its frame
    (:func:`core.framing.place_camera`); made the scene's camera.

    ``like`` (a camera data-block) lends its lens, sensor and clipping, else
    ``lens`` (mm) or Blender's default; shift is zero, as
    :func:`core.framing.frame_tangents` assumes. The clip distances are
    widened to hold P. The new camera has no parent or constraints that
    would move it.

    Raises
    ------
    core.framing.FramingError
        P cannot be framed (``what`` names it).
    """
    P = framing.hull_points(P)
    data = like.copy() if like is not None else bpy.data.cameras.new(name)
    data.type = 'PERSP'
    data.shift_x = data.shift_y = 0.0
    if lens is not None:
        data.lens = lens
    try:
        location = framing.place_camera(P, rotation, *camera_tangents(scene, data), fill,
                                        what=what)
    except framing.FramingError:
        bpy.data.cameras.remove(data)
        raise
    cam = bpy.data.objects.new(name, data)
    scene.collection.objects.link(cam)
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = rotation, location
    cam.matrix_world = Matrix(M.tolist())
    depth = -(P - location) @ np.asarray(rotation)[:, 2]
    data.clip_start = min(data.clip_start, 0.5 * float(depth.min()))
    data.clip_end = max(data.clip_end, 2.0 * float(depth.max()))
    scene.camera = cam
    return cam


def add_ground(scene, P, shadow_catcher=False, name="Ground"):
    """A square plane just under the lowest of the points P (k, 3), centred under
    them and ten times their widest horizontal extent across.

    ``shadow_catcher``: Cycles draws only the shadows on it (for a transparent film).
    """
    lo, hi = P.min(axis=0), P.max(axis=0)
    half = 5.0 * max(float(np.max(hi[:2] - lo[:2])), float(hi[2] - lo[2]), 1e-3)
    cx, cy = 0.5 * (lo[:2] + hi[:2])
    # A hair below the lowest point, so a foot on the ground does not z-fight it.
    z = float(lo[2]) - 1e-4 * half
    V = [[cx - half, cy - half, z], [cx + half, cy - half, z],
         [cx + half, cy + half, z], [cx - half, cy + half, z]]
    ob = new_mesh_object(name, V, [[0, 1, 2, 3]], collection=scene.collection)
    if shadow_catcher and hasattr(ob, "is_shadow_catcher"):
        ob.is_shadow_catcher = True
    return ob
