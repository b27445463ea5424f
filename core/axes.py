# SPDX-License-Identifier: GPL-3.0-or-later
"""The axes of a mesh file: which way is up and which way is forward.

Blender's world is Z up and a model faces -Y (its front view looks along
+Y). Files from other packages are often Y up. A mesh file is brought into
Blender's frame as Blender's own OBJ importer does (``axis_conversion``):
the file's *forward* axis becomes +Y and its *up* axis +Z; results written
back to mesh files go through the inverse, so they lie in the frame the
user's files use. :func:`guess_up` says which axis looks up, from where the
mesh touches the ground.
"""

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

from .errors import InputError
from .mesh import used_vertices
from .regions import edge_graph

__all__ = ["AXIS_NAMES", "AxesError", "FileAxes", "axis_vector", "default_forward",
           "axis_name", "file_axes", "UpGuess", "guess_up"]

AXIS_NAMES = ("X", "Y", "Z", "-X", "-Y", "-Z")


class AxesError(InputError):
    """Axes that do not make a frame (one axis twice, up along forward)."""


def axis_vector(name):
    """'-Y' -> (0, -1, 0): the (3,) float64 unit vector of a signed axis name."""
    text = str(name).upper()
    if text not in AXIS_NAMES:
        raise AxesError(f"axis {name!r} is not one of {', '.join(AXIS_NAMES)}")
    v = np.zeros(3)
    v["XYZ".index(text[-1])] = -1.0 if text.startswith("-") else 1.0
    return v


def axis_name(v):
    """(0, -1, 0) -> '-Y': the name of a (3,) signed unit axis vector."""
    v = np.asarray(v, dtype=np.float64)
    k = int(np.argmax(np.abs(v)))
    return ("-" if v[k] < 0 else "") + "XYZ"[k]


def default_forward(up):
    """The forward axis taken when only ``up`` is given: Y, or -Z for a Y-up
    file (Blender's OBJ importer's own default pair, Y up and -Z forward)."""
    return "-Z" if str(up).upper().lstrip("-") == "Y" else "Y"


@dataclass(frozen=True)
class FileAxes:
    """The frame of a mesh file, and the rotation into Blender's.

    Attributes
    ----------
    forward, up : str
        Signed axis names (:data:`AXIS_NAMES`) of the file.
    matrix : (3, 3) float64 array
        ``v_blender = matrix @ v_file``: its rows are the file's right
        (forward × up), forward and up vectors, so forward goes to +Y and up
        to +Z. A rotation (determinant +1).
    """

    forward: str
    up: str
    matrix: np.ndarray

    @property
    def is_identity(self):
        return bool(np.array_equal(self.matrix, np.eye(3)))

    def to_blender(self, V):
        """(n, 3) file coordinates -> (n, 3) float64 coordinates in Blender's frame."""
        V = np.asarray(V, dtype=np.float64)
        return V if self.is_identity else V @ self.matrix.T

    def from_blender(self, V):
        """(n, 3) coordinates in Blender's frame -> the file's frame."""
        V = np.asarray(V, dtype=np.float64)
        return V if self.is_identity else V @ self.matrix


def file_axes(forward=None, up=None, where="--up/--forward"):
    """The :class:`FileAxes` of ``forward`` and ``up`` (defaults: up Z, and
    :func:`default_forward` of it).

    Raises
    ------
    AxesError
        An unknown name, or up and forward along one line; the message
        names ``where``.
    """
    up = "Z" if up is None else str(up).upper()
    forward = default_forward(up) if forward is None else str(forward).upper()
    try:
        f, u = axis_vector(forward), axis_vector(up)
    except AxesError as error:
        raise AxesError(f"{where}: {error}") from None
    if abs(f @ u) > 0.5:
        raise AxesError(f"{where}: up {up} and forward {forward} lie on one axis; give two "
                        "different axes (a Y-up file from most packages: --up Y --forward -Z)")
    matrix = np.stack([np.cross(f, u), f, u])
    return FileAxes(forward=forward, up=up, matrix=matrix)


@dataclass(frozen=True)
class UpGuess:
    """Which axis looks up.

    Attributes
    ----------
    axis : str or None
        The signed axis name, or None when no axis stands out.
    scores : dict str -> float
        Per signed axis, the spread of the mesh's ground contact if that
        axis were up (0 to 1; see :func:`guess_up`).
    """

    axis: str
    scores: dict


def guess_up(V, F=None, band=(0.02, 0.05), legs_band=0.12, margin=1.5):
    """The axis that looks up: the one whose lowest points spread widest.

    A standing body touches the ground with feet that lie far apart (a
    quadruped's four hooves span most of its length and width, a person's
    two feet their stance), while the extremes along any other direction are
    a nose, a tail tip, the top of the head or the bulge of a flank: small
    spots. For each of the six signed axes the vertices within ``band`` (a
    share of the extent along it) of the lowest point are taken, and their
    convex hull across the axis (the support polygon) is measured against
    the whole mesh's bounding box there.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array, optional
        When given, only vertices used by a face count (loose points of a
        scan do not touch the ground).
    band : sequence of float
        Shares of the extent whose scores are averaged (robust to a lifted
        foot and to the density of the mesh).
    legs_band : float
        The share of the extent above the lowest point whose pieces are
        counted (legs: a score is kept whole for four or more, a quarter for
        one).
    margin : float
        The best score must beat the next by this factor to be named.

    Returns
    -------
    UpGuess
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F) if F is not None and len(F) else None
    on = np.ones(len(V), dtype=bool) if F is None else used_vertices(F, len(V))
    P = V[on]
    extent = P.max(axis=0) - P.min(axis=0)
    scores = {}
    for name in AXIS_NAMES:
        a = axis_vector(name)
        k = int(np.flatnonzero(a)[0])
        across = [j for j in range(3) if j != k]
        whole = float(np.prod(extent[across]))
        height = V[:, k] * a[k]
        ground = height[on].min()
        span = float(height[on].max() - ground)
        if whole <= 0 or span <= 0:
            scores[name] = 0.0
            continue
        share = []
        for b in band:
            touching = V[on & (height <= ground + b * span)][:, across]
            share.append(_hull_area(touching) / whole)
        # Legs: the slice just above the ground is in separate pieces (four
        # for a quadruped, two for a person); a back, a flank or a head lying
        # lowest is one, a head and a raised tail two.
        legs = 4 if F is None else min(
            _pieces(V, F, on & (height <= ground + legs_band * span)), 4)
        scores[name] = float(np.mean(share)) * legs / 4
    ranked = sorted(scores, key=scores.get, reverse=True)
    best, second = scores[ranked[0]], scores[ranked[1]]
    axis = ranked[0] if best > 0 and best >= margin * second else None
    return UpGuess(axis=axis, scores=scores)


def _pieces(V, F, mask):
    """The number of connected pieces of the vertices in ``mask`` (n,) bool,
    over the mesh's edges with both ends in it (:func:`core.regions.edge_graph`)."""
    _, labels = connected_components(edge_graph(V, F, mask), directed=False)
    return len(np.unique(labels[mask]))


def _hull_area(P):
    """Area of the convex hull of the (k, 2) points P; 0 when they span no area."""
    if len(P) < 3:
        return 0.0
    try:
        return float(ConvexHull(P).volume)
    except QhullError:  # collinear or coincident
        return 0.0
