# SPDX-License-Identifier: GPL-3.0-or-later
"""Depth images to point clouds, for a character driven by a depth camera.

A depth frame is an (H, W) float64 array of depths in metres along the
camera's optical axis (not ray lengths), 0 where the sensor gave nothing.
Cameras follow the pinhole model with intrinsics ``fx, fy, cx, cy`` in
pixels and the computer-vision axes: x to the right, y down, z forward, the
pixel ``(u, v)`` = (column, row) with its centre at integer coordinates. A
point ``X = (x, y, z)`` lands on ``u = fx x / z + cx``, ``v = fy y / z + cy``.
(Blender cameras look down their -Z with +Y up; the bridge flips Y and Z.)

Frames come as 16-bit greyscale PNGs in millimetres (:mod:`core.png`; inside
Blender the bridge reads them through Blender's image loader) or float EXRs
in metres (:mod:`core.exr`, as stored, through ``bridge.depth_io``). :func:`render_depth` is an
exact z-buffer ray cast of a triangle mesh through the same intrinsics:
what a perfect sensor would see, used to make test sequences and to know
which model vertices the camera sees.
"""

import os
import re
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .png import read_png, write_png

__all__ = [
    "DepthError",
    "Intrinsics",
    "read_depth_png",
    "write_depth_png",
    "depth_frame_paths",
    "foreground_mask",
    "backproject",
    "depth_normals",
    "project",
    "render_depth",
    "vertex_visibility",
    "floor_plane",
    "View",
]

DEPTH_EXTENSIONS = (".png", ".exr")


class DepthError(InputError):
    """A depth image or its camera is unusable; the message names the file and the problem."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels (see the module docstring for the axes)."""

    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self):
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(values)):
            raise DepthError(f"intrinsics {values} must be finite numbers")
        if self.fx <= 0 or self.fy <= 0:
            raise DepthError(f"intrinsics fx={self.fx}, fy={self.fy}: focal lengths must be > 0")

    @classmethod
    def parse(cls, text):
        """``"fx,fy,cx,cy"`` -> Intrinsics."""
        try:
            values = [float(x) for x in text.split(",")]
        except ValueError:
            raise DepthError(f"intrinsics {text!r}: not four comma-separated numbers") from None
        if len(values) != 4:
            raise DepthError(f"intrinsics {text!r}: need four numbers fx,fy,cx,cy, "
                             f"got {len(values)}")
        return cls(*values)

    @classmethod
    def from_lens(cls, focal_mm, sensor_mm, width, height, sensor_fit="AUTO",
                  shift_x=0.0, shift_y=0.0, pixel_aspect=1.0):
        """Intrinsics of a perspective camera given as Blender gives it.

        Parameters
        ----------
        focal_mm, sensor_mm : float
            Focal length and the sensor size along the fitted axis (mm).
        width, height : int
            Image size in pixels.
        sensor_fit : {"AUTO", "HORIZONTAL", "VERTICAL"}
            Which image axis the sensor size spans; AUTO is the larger one.
        shift_x, shift_y : float
            Lens shift in units of the fitted image side (Blender's convention).
        pixel_aspect : float
            Pixel height over width (Blender's ``pixel_aspect_y / pixel_aspect_x``).
        """
        if focal_mm <= 0 or sensor_mm <= 0 or width <= 0 or height <= 0:
            raise DepthError(f"camera lens {focal_mm} mm, sensor {sensor_mm} mm, image "
                             f"{width}x{height}: all must be > 0")
        fit = sensor_fit.upper()
        if fit == "AUTO":
            fit = "HORIZONTAL" if width * 1.0 >= height * pixel_aspect else "VERTICAL"
        if fit == "HORIZONTAL":
            fx = focal_mm / sensor_mm * width
            fy = fx / pixel_aspect
        else:
            fy = focal_mm / sensor_mm * height
            fx = fy * pixel_aspect
        # Blender measures the shift in the fitted side (its ``viewfac``), pixels of x.
        side = width if fit == "HORIZONTAL" else height * pixel_aspect
        # Pixel centres sit at integer coordinates, so the image centre is (W-1)/2. A shift
        # moves the film the camera sees: +x to the right, so the scene lands further left.
        cx = (width - 1) / 2.0 - shift_x * side
        cy = (height - 1) / 2.0 + shift_y * side / pixel_aspect
        return cls(fx, fy, cx, cy)


# ---------------------------------------------------------------------------
# Depth frames


def read_depth_png(path, scale=0.001):
    """A 16-bit depth PNG in millimetres -> (H, W) float64 metres (0 = no reading).

    Colour PNGs give their first channel; alpha is dropped.
    """
    image = read_png(path)
    if image.ndim == 3:
        image = image[..., 0]
    if image.dtype != np.uint16:
        raise DepthError(f"{path}: an 8-bit PNG cannot hold millimetre depths; "
                         "need 16-bit greyscale")
    return image.astype(np.float64) * scale


def write_depth_png(path, depth, scale=0.001):
    """(H, W) metres -> 16-bit PNG in millimetres (rounded; 0 and non-finite stay 0)."""
    depth = np.asarray(depth, dtype=np.float64)
    mm = np.where(np.isfinite(depth) & (depth > 0), np.rint(depth / scale), 0)
    if mm.max(initial=0) > 65535:
        raise DepthError(f"{path}: depth {depth.max():.3f} m does not fit 16-bit millimetres")
    write_png(path, mm.astype(np.uint16))


def depth_frame_paths(directory):
    """Depth frames of a folder (``*.png``/``*.exr``) in natural order (frame2 before frame10)."""
    if not os.path.isdir(directory):
        raise DepthError(f"{directory}: not a folder of depth images")
    names = [n for n in os.listdir(directory) if n.lower().endswith(DEPTH_EXTENSIONS)]
    if not names:
        raise DepthError(f"{directory}: holds no .png or .exr depth images")

    def key(name):
        return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]

    return [os.path.join(directory, n) for n in sorted(names, key=key)]


# ---------------------------------------------------------------------------
# Point clouds


def foreground_mask(depth, near=0.0, far=np.inf, threshold=None):
    """Pixels that hold the subject.

    Parameters
    ----------
    depth : (H, W) float array
        Metres, 0 or non-finite where nothing was measured.
    near, far : float
        Keep depths in ``[near, far]`` (the near/far cut).
    threshold : float or None
        Foreground threshold: keep only pixels nearer than this depth (the
        background, a wall or the floor behind, is farther). None keeps all.

    Returns
    -------
    mask : (H, W) bool array
    """
    depth = np.asarray(depth, dtype=np.float64)
    mask = np.isfinite(depth) & (depth > 0) & (depth >= near) & (depth <= far)
    if threshold is not None:
        mask &= depth < threshold
    return mask


def backproject(depth, intrinsics, mask=None):
    """Back-project the pixels of a depth frame to camera-space points.

    Parameters
    ----------
    depth : (H, W) float array
        Metres along the optical axis.
    intrinsics : Intrinsics
    mask : (H, W) bool array or None
        Pixels to use (default: every valid depth).

    Returns
    -------
    points : (k, 3) float64 array
        Camera-space points, row-major pixel order.
    pixels : (k, 2) int64 array
        ``(row, column)`` of each point.
    """
    depth = np.asarray(depth, dtype=np.float64)
    if mask is None:
        mask = foreground_mask(depth)
    rows, cols = np.nonzero(mask)
    z = depth[rows, cols]
    x = (cols - intrinsics.cx) / intrinsics.fx * z
    y = (rows - intrinsics.cy) / intrinsics.fy * z
    return np.stack([x, y, z], axis=1), np.stack([rows, cols], axis=1).astype(np.int64)


def depth_normals(depth, intrinsics, mask=None, max_jump=0.05):
    """Camera-space unit normals of a depth frame from its neighbouring pixels.

    The cross product of the central differences of the back-projected
    image along rows and columns, oriented towards the camera. Where a
    neighbour is missing or lies across a depth jump larger than
    ``max_jump`` metres (a silhouette), the normal is NaN.

    Returns
    -------
    normals : (H, W, 3) float64 array
    """
    depth = np.asarray(depth, dtype=np.float64)
    if mask is None:
        mask = foreground_mask(depth)
    H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    X = np.stack([(u - intrinsics.cx) / intrinsics.fx * depth,
                  (v - intrinsics.cy) / intrinsics.fy * depth, depth], axis=2)
    X[~mask] = np.nan
    du = np.full_like(X, np.nan)
    dv = np.full_like(X, np.nan)
    du[:, 1:-1] = X[:, 2:] - X[:, :-2]
    dv[1:-1, :] = X[2:, :] - X[:-2, :]
    du[np.abs(du[..., 2]) > 2 * max_jump] = np.nan
    dv[np.abs(dv[..., 2]) > 2 * max_jump] = np.nan
    n = np.cross(du, dv)
    length = np.linalg.norm(n, axis=2, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / length
    # Towards the camera: the normal and the point (a ray from the camera) point apart.
    flip = np.einsum("ijk,ijk->ij", n, X) > 0
    n[flip] *= -1
    return n


def project(points, intrinsics):
    """Camera-space points (k, 3) -> pixel coordinates (k, 2) as (u, v) = (column, row)."""
    points = np.asarray(points, dtype=np.float64)
    z = points[:, 2]
    return np.stack([intrinsics.fx * points[:, 0] / z + intrinsics.cx,
                     intrinsics.fy * points[:, 1] / z + intrinsics.cy], axis=1)


def render_depth(V, F, intrinsics, width, height, near=1e-6):
    """Exact z-buffer ray cast of a triangle mesh: the depth frame a perfect sensor sees.

    Every pixel centre's ray is intersected with every triangle whose
    projected bounding box holds it (vectorised over all triangle/pixel
    pairs at once), and the nearest hit wins. Triangles with a vertex
    behind ``near`` are skipped.

    Parameters
    ----------
    V : (n, 3) float array
        Camera-space vertices (z forward).
    F : (m, 3) int array
    intrinsics : Intrinsics
    width, height : int

    Returns
    -------
    depth : (height, width) float64 array
        Metres along the optical axis, 0 where no triangle is hit.
    face : (height, width) int64 array
        Index of the triangle seen at each pixel, -1 for none.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    front = (A[:, 2] > near) & (B[:, 2] > near) & (C[:, 2] > near)
    tri = np.nonzero(front)[0]
    depth = np.zeros((height, width))
    face = np.full((height, width), -1, dtype=np.int64)
    if len(tri) == 0:
        return depth, face
    uv = np.stack([project(P[tri], intrinsics) for P in (A, B, C)], axis=1)  # (t, 3, 2)
    lo = np.ceil(uv.min(axis=1)).astype(np.int64)
    hi = np.floor(uv.max(axis=1)).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [width - 1, height - 1])
    nu, nv = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    keep = (nu > 0) & (nv > 0)
    tri, lo, nu, nv = tri[keep], lo[keep], nu[keep], nv[keep]
    counts = nu * nv
    # In chunks of triangle/pixel pairs so memory stays bounded on big meshes.
    best = np.full(height * width, np.inf)
    best_face = np.full(height * width, -1, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)])
    chunk_pairs = 2_000_000
    t0 = 0
    while t0 < len(tri):
        t1 = int(np.searchsorted(starts, starts[t0] + chunk_pairs, side="right")) - 1
        t1 = max(t1, t0 + 1)
        sel = slice(t0, t1)
        c = counts[sel]
        owner = np.repeat(np.arange(t0, t1), c)
        local = np.arange(c.sum()) - np.repeat(starts[t0:t1] - starts[t0], c)
        pu = lo[owner, 0] + local % nu[owner]
        pv = lo[owner, 1] + local // nu[owner]
        # Ray through the pixel centre: d = ((u - cx)/fx, (v - cy)/fy, 1); hit at t d, t = depth.
        d = np.stack([(pu - intrinsics.cx) / intrinsics.fx,
                      (pv - intrinsics.cy) / intrinsics.fy, np.ones(len(pu))], axis=1)
        t_idx = tri[owner]
        a, b, cc = A[t_idx], B[t_idx], C[t_idx]
        # Moeller-Trumbore with the ray origin at the camera centre.
        e1, e2 = b - a, cc - a
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-18
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = -a
        bu = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        bv = np.einsum("ij,ij->i", d, q) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t > near)
        pix = (pv * width + pu)[hit]
        t, t_idx = t[hit], t_idx[hit]
        # Nearest hit per pixel: sort by (pixel, depth) and take each pixel's first.
        order = np.lexsort((t, pix))
        pix, t, t_idx = pix[order], t[order], t_idx[order]
        first = np.ones(len(pix), dtype=bool)
        first[1:] = pix[1:] != pix[:-1]
        pix, t, t_idx = pix[first], t[first], t_idx[first]
        closer = t < best[pix]
        best[pix[closer]] = t[closer]
        best_face[pix[closer]] = t_idx[closer]
        t0 = t1
    seen = np.isfinite(best)
    depth.reshape(-1)[seen] = best[seen]
    face.reshape(-1)[:] = best_face
    return depth, face


def vertex_visibility(V, F, intrinsics, width, height, tolerance=0.01, depth=None):
    """Which vertices the camera sees (in the image and not hidden behind the mesh).

    Parameters
    ----------
    V : (n, 3) float array
        Camera-space vertices.
    F : (m, 3) int array
    intrinsics : Intrinsics
    width, height : int
    tolerance : float
        A vertex counts as seen when its depth is within this many metres
        of the z-buffer at its pixel.
    depth : (height, width) float array or None
        The mesh's own z-buffer when already rendered.

    Returns
    -------
    visible : (n,) bool array
    """
    V = np.asarray(V, dtype=np.float64)
    if depth is None:
        depth, _ = render_depth(V, F, intrinsics, width, height)
    visible = np.zeros(len(V), dtype=bool)
    ahead = V[:, 2] > 1e-6
    uv = np.full((len(V), 2), -1.0)
    uv[ahead] = project(V[ahead], intrinsics)
    col, row = np.rint(uv[:, 0]).astype(np.int64), np.rint(uv[:, 1]).astype(np.int64)
    inside = ahead & (col >= 0) & (col < width) & (row >= 0) & (row < height)
    # The farthest depth in the 3x3 neighbourhood (background counts as infinitely far):
    # a vertex rounds to a pixel up to half a pixel away, and on a slanted surface or a
    # silhouette that pixel's depth can be well in front of the vertex's own.
    padded = np.pad(np.where(depth > 0, depth, np.inf), 1, constant_values=np.inf)
    far = np.max(np.stack([padded[1 + dr:1 + dr + height, 1 + dc:1 + dc + width]
                           for dr in (-1, 0, 1) for dc in (-1, 0, 1)]), axis=0)
    z_buffer = far[row[inside], col[inside]]
    visible[inside] = V[inside, 2] <= z_buffer + tolerance
    return visible


def floor_plane(points, up=(0.0, 0.0, 1.0), tolerance=0.015, max_tilt=30.0, min_share=0.05,
                iterations=300, seed=0):
    """The floor under the subject: the plane facing ``up`` that holds the most points with
    next to none below it (RANSAC).

    Parameters
    ----------
    points : (k, 3) float array
        Points in a space where ``up`` is known (the model's).
    up : (3,) float array
        Rough up direction; only planes within ``max_tilt`` degrees of facing it count, so a
        flat back or chest is never taken for the floor.
    tolerance : float
        Inlier distance to the plane (m).
    min_share : float
        A plane with fewer inliers than this share of the points is no floor (None returned).
    iterations : int
        Random 3-point hypotheses, scored together on a subsample.

    Returns
    -------
    (normal (3,), offset) or None
        The plane ``normal · x = offset`` with ``normal`` towards ``up``, refined by least
        squares on its inliers; None when no floor is found.
    """
    P = np.asarray(points, dtype=np.float64)
    if len(P) < 3:
        return None
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    rng = np.random.default_rng(seed)
    sample = P[rng.choice(len(P), size=min(len(P), 4000), replace=False)]
    tri = P[rng.integers(0, len(P), size=(iterations, 3))]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1)
    ok = length > 1e-12
    n[ok] /= length[ok, None]
    n *= np.sign(n @ up)[:, None]
    ok &= n @ up > np.cos(np.radians(max_tilt))
    if not ok.any():
        return None
    n, a = n[ok], tri[ok, 0]
    d = np.einsum("ij,ij->i", n, a)
    height = sample @ n.T - d
    counts = (np.abs(height) < tolerance).sum(axis=0)
    # A floor holds things up: next to nothing lies below it (this rules out the flat top
    # of outstretched arms or shoulders, which face up too).
    below = (height < -3 * tolerance).mean(axis=0)
    counts[below > 0.01] = 0
    best = int(np.argmax(counts))
    inliers = np.abs(P @ n[best] - d[best]) < tolerance
    if inliers.sum() < max(3, min_share * len(P)):
        return None
    # Least-squares refinement: the plane through the inliers' centroid along their
    # smallest principal direction.
    Q = P[inliers]
    centroid = Q.mean(axis=0)
    normal = np.linalg.svd(Q - centroid, full_matrices=False)[2][-1]
    normal = normal * np.sign(normal @ up)
    offset = float(normal @ centroid)
    # The refined plane must still be a floor (a hypothesis that only grazed a body's
    # lower edge refines into whatever flat patch its few inliers were on).
    height = P @ normal - offset
    if (np.mean(height < -3 * tolerance) > 0.01 or np.mean(np.abs(height) < tolerance) < min_share
            or normal @ up < np.cos(np.radians(max_tilt))):
        return None
    return normal, offset


@dataclass
class View:
    """A depth camera placed in the model's space.

    Attributes
    ----------
    intrinsics : Intrinsics
    width, height : int
        Image size in pixels.
    camera_to_model : (4, 4) float array
        Maps camera-space points (x right, y down, z forward) into the space
        of the model (armature space). For a Blender camera this is
        ``inv(armature.matrix_world) @ camera.matrix_world @ diag(1, -1, -1, 1)``.
    """

    intrinsics: Intrinsics
    width: int
    height: int
    camera_to_model: np.ndarray

    def __post_init__(self):
        self.camera_to_model = np.asarray(self.camera_to_model, dtype=np.float64)
        if self.camera_to_model.shape != (4, 4):
            raise DepthError(f"camera_to_model must be 4x4, got {self.camera_to_model.shape}")

    @property
    def model_to_camera(self):
        return np.linalg.inv(self.camera_to_model)

    def to_camera(self, V):
        M = self.model_to_camera
        return np.asarray(V, dtype=np.float64) @ M[:3, :3].T + M[:3, 3]

    def to_model(self, P, directions=False):
        M = self.camera_to_model
        P = np.asarray(P, dtype=np.float64)
        return P @ M[:3, :3].T + (0.0 if directions else M[:3, 3])

    def check_frame(self, depth, path="depth frame"):
        if depth.shape != (self.height, self.width):
            raise DepthError(f"{path}: is {depth.shape[1]}x{depth.shape[0]} pixels, the camera "
                             f"expects {self.width}x{self.height}")

    def frame(self, depth, near=0.0, far=np.inf, threshold=None, path="depth frame",
              remove_floor=False, floor_tolerance=0.015):
        """One depth frame -> points and normals in model space (``fit_pose`` keywords).

        With ``remove_floor`` the model-space floor (:func:`floor_plane` with the model's
        +Z as up) is found and its points, and any below it, are dropped; the plane found
        is returned under ``"floor"`` (None when there was none).
        """
        self.check_frame(depth, path)
        mask = foreground_mask(depth, near, far, threshold)
        points, pixels = backproject(depth, self.intrinsics, mask)
        normals = depth_normals(depth, self.intrinsics, mask)[pixels[:, 0], pixels[:, 1]]
        points, normals = self.to_model(points), self.to_model(normals, True)
        frame = {"points": points, "point_normals": normals, "pixels": pixels, "floor": None}
        if remove_floor:
            plane = floor_plane(points, tolerance=floor_tolerance)
            if plane is not None:
                keep = points @ plane[0] - plane[1] > floor_tolerance
                frame.update(points=points[keep], point_normals=normals[keep],
                             pixels=pixels[keep], floor=plane)
        return frame

    def visibility(self, F, tolerance=0.01):
        """``visibility(V) -> (n,) bool`` for :func:`core.skinning.fit_pose`."""
        def visible(V):
            Vc = self.to_camera(V)
            return vertex_visibility(Vc, F, self.intrinsics, self.width, self.height, tolerance)
        return visible

    def render(self, V, F):
        """Depth frame of model-space vertices as this camera sees them."""
        return render_depth(self.to_camera(V), F, self.intrinsics, self.width, self.height)[0]
