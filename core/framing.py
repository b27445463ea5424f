# SPDX-License-Identifier: GPL-3.0-or-later
"""Where a perspective camera goes so that a set of points fills a share of
its frame: the named views, Blender's frame size, and the exact placement.

Blender's conventions: a model faces -Y, +Z is up; a camera looks along its
local -Z with local +Y up. The views are the numpad ones (front = camera on
-Y looking +Y, side = on +X looking -X, back = on +Y, top = on +Z looking
down with +Y up in the picture), and three-quarter between front and side,
a little above.

The placement is exact for the projected points, not a bounding sphere: the
camera's orientation is fixed by the view, and its position is found where
two opposite side planes of a frustum narrowed to the share ``fill`` both
touch the points (the binding pair: the one that needs the camera furthest
back); the other direction is then centred. So the larger of the
silhouette's width share and height share is ``fill`` up to rounding.
"""

import numpy as np

from .errors import InputError

__all__ = ["VIEWS", "FramingError", "view_rotation", "frame_tangents", "hull_points",
           "place_camera", "projected_shares"]


class FramingError(InputError):
    """Points that cannot be framed (none, not finite, or all at one place)."""


# Direction from the subject to the camera, and the world direction that is
# up in the picture.
VIEWS = {
    "front": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "side": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "back": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "top": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "three-quarter": ((0.5, -1.0, 0.25), (0.0, 0.0, 1.0)),
}


def view_rotation(direction, up=(0.0, 0.0, 1.0)):
    """The camera's world rotation for a view.

    Parameters
    ----------
    direction : (3,) array_like
        From the subject towards the camera (need not be unit length).
    up : (3,) array_like
        The world direction to show upwards; must not be parallel to
        ``direction``.

    Returns
    -------
    (3, 3) float64 array
        Columns: the camera's right, up and backward (local +Z) axes in world
        space, a rotation matrix (``matrix_world``'s upper 3x3 for a camera
        of unit scale).
    """
    back = np.asarray(direction, dtype=np.float64)
    back = back / np.linalg.norm(back)
    right = np.cross(np.asarray(up, dtype=np.float64), back)
    norm = np.linalg.norm(right)
    if norm < 1e-9:
        raise ValueError(f"up {tuple(up)} is parallel to the view direction {tuple(direction)}")
    right /= norm
    return np.stack([right, np.cross(back, right), back], axis=1)


def frame_tangents(lens, sensor_width, sensor_height, sensor_fit, width, height,
                   pixel_aspect=(1.0, 1.0)):
    """Half the frame's width and height, each over the distance to the camera.

    As Blender computes the view plane (``BKE_camera_params_compute_viewplane``):
    ``AUTO`` puts ``sensor_width`` along the larger side of the picture (pixel
    aspect included), ``HORIZONTAL`` along its width, ``VERTICAL`` puts
    ``sensor_height`` along its height; the other side follows the picture's
    aspect. Camera shift is taken as zero.

    Parameters
    ----------
    lens, sensor_width, sensor_height : float
        Millimetres.
    sensor_fit : {"AUTO", "HORIZONTAL", "VERTICAL"}
    width, height : int
        The rendered picture in pixels.
    pixel_aspect : (float, float)
        ``pixel_aspect_x``, ``pixel_aspect_y``.

    Returns
    -------
    tan_x, tan_y : float
        A point at camera-space (x, y, -z) with z > 0 is in the frame when
        ``|x| <= tan_x * z`` and ``|y| <= tan_y * z``.
    """
    ax, ay = (float(v) for v in pixel_aspect)
    shown_w, shown_h = ax * width, ay * height       # the picture's true proportions
    if sensor_fit == "AUTO":
        horizontal, sensor = shown_w >= shown_h, sensor_width
    elif sensor_fit == "HORIZONTAL":
        horizontal, sensor = True, sensor_width
    elif sensor_fit == "VERTICAL":
        horizontal, sensor = False, sensor_height
    else:
        raise ValueError(f"unknown sensor fit {sensor_fit!r}")
    half = 0.5 * sensor / lens
    if horizontal:
        return half, half * shown_h / shown_w
    return half * shown_w / shown_h, half


def hull_points(P):
    """The points of P (k, 3) on its convex hull (all of them if it is flat).

    A perspective projection takes segments to segments for points in front
    of the camera, so the silhouette's extremes are always hull vertices:
    framing the hull frames the set, from far fewer points.
    """
    P = np.asarray(P, dtype=np.float64)
    if len(P) < 5:
        return P
    from scipy.spatial import ConvexHull, QhullError

    try:
        return P[ConvexHull(P).vertices]
    except QhullError:  # flat or degenerate: every point may be an extreme
        return P


def _check_points(P, what):
    P = np.asarray(P, dtype=np.float64).reshape(-1, 3)
    if len(P) == 0:
        raise FramingError(f"{what}: no vertices to frame")
    if not np.isfinite(P).all():
        raise FramingError(f"{what}: vertex positions that are NaN or infinite")
    if np.ptp(P, axis=0).max() <= 1e-9 * max(1.0, np.abs(P).max()):
        raise FramingError(f"{what}: every vertex is at one point; nothing to frame")
    return P


def _touching(a, z, t):
    """Offset along one image axis and depth at which the frustum side planes
    ``|a - c_a| = t (z - c_z)`` both touch the points (a, z), each (k,)."""
    low = np.min(a + t * z)          # left (or bottom) plane: c_a + t c_z
    high = np.max(a - t * z)         # right (or top) plane: c_a - t c_z
    return 0.5 * (low + high), 0.5 * (low - high) / t


def _centred(b, depth):
    """The offset c at which ``max((b - c) / depth) == -min((b - c) / depth)``.

    Both extremes fall as c grows and the sum changes sign between
    ``min(b)`` and ``max(b)``, so bisection to the float resolution finds it.
    """
    lo, hi = float(b.min()), float(b.max())
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        y = (b - mid) / depth
        if y.max() + y.min() > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 4 * np.finfo(float).eps * max(1.0, abs(mid)):
            break
    return 0.5 * (lo + hi)


def place_camera(P, rotation, tan_x, tan_y, fill=0.8, what="the subject"):
    """The camera position at which the points fill share ``fill`` of the frame.

    Parameters
    ----------
    P : (k, 3) array_like
        World positions to frame (all frames of an animation at once).
    rotation : (3, 3) array_like
        The camera's orientation, as :func:`view_rotation` gives it.
    tan_x, tan_y : float
        The frame's half-tangents, as :func:`frame_tangents` gives them.
    fill : float
        0 < fill <= 1: the share of the frame's width or height, whichever
        binds, that the silhouette takes.
    what : str
        Names the points in errors.

    Returns
    -------
    (3,) float64 array
        The camera's world location. The silhouette is centred in both
        directions; the larger of its width share and height share is
        ``fill``.

    Raises
    ------
    FramingError
        No points, a NaN, or all points at one place.
    """
    if not 0.0 < fill <= 1.0:
        raise ValueError(f"fill must be > 0 and <= 1, got {fill}")
    P = _check_points(P, what)
    R = np.asarray(rotation, dtype=np.float64)
    right, up, forward = R[:, 0], R[:, 1], -R[:, 2]
    a, b, z = P @ right, P @ up, P @ forward
    tx, ty = fill * tan_x, fill * tan_y
    c_right, depth_x = _touching(a, z, tx)
    c_up, depth_y = _touching(b, z, ty)
    # The camera stands at the smaller forward coordinate: further back, where
    # the other pair of planes has room to spare.
    if depth_x <= depth_y:
        depth = depth_x
        c_up = _centred(b, z - depth)
    else:
        depth = depth_y
        c_right = _centred(a, z - depth)
    return c_right * right + c_up * up + depth * forward


def projected_shares(P, location, rotation, tan_x, tan_y):
    """The share of the frame's width and height the projected points span.

    Parameters
    ----------
    P : (k, 3) array_like
        World positions, all in front of the camera.
    location : (3,) array_like
    rotation : (3, 3) array_like
        The camera's orientation (columns right, up, backward).
    tan_x, tan_y : float
        As :func:`frame_tangents` gives them.

    Returns
    -------
    share_x, share_y : float
        Extent of the silhouette over the frame's width, height.
    centre : (2,) float64 array
        The silhouette's centre in frame units (-1..1 across the frame).
    """
    R = np.asarray(rotation, dtype=np.float64)
    Q = (np.asarray(P, dtype=np.float64) - np.asarray(location, dtype=np.float64)) @ R
    depth = -Q[:, 2]
    if (depth <= 0).any():
        raise ValueError("points behind the camera have no projection")
    x, y = Q[:, 0] / depth / tan_x, Q[:, 1] / depth / tan_y
    return (0.5 * np.ptp(x), 0.5 * np.ptp(y),
            np.array([0.5 * (x.max() + x.min()), 0.5 * (y.max() + y.min())]))
