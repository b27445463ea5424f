# SPDX-License-Identifier: GPL-3.0-or-later
"""Meshes the project makes itself: basic solids and a procedural creature.

Every function returns ``(V, F)`` with ``V`` (n, 3) float64 vertices and
``F`` (m, 3) int64 triangles, outward-facing (counter-clockwise seen from
outside).

:func:`creature` is the one that matters for the demo and the benchmark: a
quadruped (body, neck and head, four legs, two ears, a tail) built as a
coarse quad control cage and refined by Catmull-Clark subdivision. The cage
is made by a fixed sequence of face extrusions; parameters only move its
vertices. So the triangles and the vertex order depend on ``resolution``
alone, and any two creatures of one resolution are in correspondence by
construction, which is what the morph needs.

Length: most of it is the creature's cage (trunk, legs, neck and head, ears,
tail), one procedural model whose steps only make sense in sequence.
"""

from dataclasses import dataclass, replace

import numpy as np

from .rotation import axis_angle, rotation_between

__all__ = [
    "uv_sphere",
    "subdivided_grid",
    "icosphere",
    "subdivide",
    "catmull_clark",
    "quads_to_triangles",
    "CreatureParams",
    "CAT",
    "DOG",
    "HORSE",
    "PRESETS",
    "creature",
    "creature_quads",
]


# ---------------------------------------------------------------------------
# Basic solids


def uv_sphere(n_u=32, n_v=16, radius=1.0):
    """A closed UV sphere with one vertex at each pole.

    Parameters
    ----------
    n_u : int
        Segments around the z axis (>= 3).
    n_v : int
        Rings from pole to pole (>= 2).
    radius : float

    Returns
    -------
    V : (n_u * (n_v - 1) + 2, 3) float64 array
        South pole first, the rings from south to north, north pole last.
    F : (2 * n_u * (n_v - 1), 3) int64 array
    """
    if n_u < 3 or n_v < 2:
        raise ValueError(f"uv_sphere needs n_u >= 3 and n_v >= 2, got {n_u}, {n_v}")
    theta = np.linspace(0.0, np.pi, n_v + 1)[1:-1]  # polar angle of the inner rings
    phi = 2.0 * np.pi * np.arange(n_u) / n_u
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    rings = np.stack([st * np.cos(phi), st * np.sin(phi), -ct * np.ones_like(phi)], axis=2)
    V = np.concatenate([[[0.0, 0.0, -1.0]], rings.reshape(-1, 3), [[0.0, 0.0, 1.0]]]) * radius
    south, north = 0, len(V) - 1
    ring = lambda r, j: 1 + r * n_u + (j % n_u)  # noqa: E731 - index of ring r, column j
    j = np.arange(n_u)
    faces = [np.stack([np.full(n_u, south), ring(0, j + 1), ring(0, j)], axis=1)]
    for r in range(n_v - 2):
        a, b = ring(r, j), ring(r, j + 1)
        c, d = ring(r + 1, j + 1), ring(r + 1, j)
        faces += [np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)]
    faces.append(np.stack([ring(n_v - 2, j), ring(n_v - 2, j + 1), np.full(n_u, north)], axis=1))
    return V, np.concatenate(faces).astype(np.int64)


def subdivided_grid(n_x=10, n_y=10, size=(1.0, 1.0)):
    """A flat triangulated grid in the z = 0 plane (it has a boundary).

    Parameters
    ----------
    n_x, n_y : int
        Cells along x and y (>= 1).
    size : (2,) floats
        Extent along x and y; the grid is centred on the origin.

    Returns
    -------
    V : ((n_x + 1) * (n_y + 1), 3) float64 array
        Row-major: vertex ``j * (n_x + 1) + i`` is column i of row j.
    F : (2 * n_x * n_y, 3) int64 array
        Normals point to +z.
    """
    if n_x < 1 or n_y < 1:
        raise ValueError(f"subdivided_grid needs at least one cell each way, got {n_x}x{n_y}")
    x = (np.arange(n_x + 1) / n_x - 0.5) * size[0]
    y = (np.arange(n_y + 1) / n_y - 0.5) * size[1]
    X, Y = np.meshgrid(x, y)
    V = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    i, j = np.meshgrid(np.arange(n_x), np.arange(n_y))
    a = (j * (n_x + 1) + i).ravel()
    b, c, d = a + 1, a + n_x + 2, a + n_x + 1
    F = np.concatenate([np.stack([a, b, c], axis=1), np.stack([a, c, d], axis=1)])
    return V, F.astype(np.int64)


def icosphere(level=2, radius=1.0):
    """An icosahedron refined ``level`` times by midpoint splits onto the sphere.

    Returns
    -------
    V : (10 * 4**level + 2, 3) float64 array
    F : (20 * 4**level, 3) int64 array
    """
    t = (1.0 + 5.0 ** 0.5) / 2.0
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
                  [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=np.float64)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
                  [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
                  [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
                  [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    for _ in range(level):
        V, F = subdivide(V, F, 1, method="midpoint")
        V /= np.linalg.norm(V, axis=1, keepdims=True)
    return V * radius, F


# ---------------------------------------------------------------------------
# Subdivision


def _unique_edges(a, b):
    """Undirected edges of the half-edges ``a -> b``.

    Returns
    -------
    E : (e, 2) int64 array
        Sorted unique edges, ``E[:, 0] < E[:, 1]``.
    index : (len(a),) int64 array
        Edge of each half-edge.
    """
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n = int(hi.max()) + 1 if len(hi) else 1
    # One int64 key per edge: np.unique on rows (axis=0) is ~30x slower.
    keys, index = np.unique(lo * n + hi, return_inverse=True)
    E = np.stack([keys // n, keys % n], axis=1)
    return E, index.ravel()


def subdivide(V, F, levels=1, method="loop"):
    """Split every triangle into four, ``levels`` times.

    Each level adds one vertex per edge, appended after the old vertices
    (which keep their indices), so a closed mesh goes from n to about 4n
    vertices. The new triangles depend on ``F`` only, so meshes in
    correspondence stay in correspondence.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    levels : int
    method : {"loop", "midpoint"}
        ``"midpoint"`` puts new vertices at edge midpoints and keeps the old
        ones (the surface does not change). ``"loop"`` applies Loop's
        smoothing masks (Warren's weights; boundaries follow the cubic
        B-spline rule), which converges to a smooth surface.

    Returns
    -------
    V : (n', 3) float64 array
    F : (4**levels * m, 3) int64 array
    """
    if method not in ("loop", "midpoint"):
        raise ValueError(f"unknown subdivision method {method!r}")
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    for _ in range(levels):
        V, F = _subdivide_once(V, F, method)
    return V, F


def _subdivide_once(V, F, method):
    n, m = len(V), len(F)
    a = F.ravel()                      # half-edge k of triangle t is F[t,k] -> F[t,k+1]
    b = np.roll(F, -1, axis=1).ravel()
    opposite = np.roll(F, -2, axis=1).ravel()
    E, he_edge = _unique_edges(a, b)
    e = len(E)
    count = np.bincount(he_edge, minlength=e)
    if method == "midpoint":
        odd = 0.5 * (V[E[:, 0]] + V[E[:, 1]])
        even = V
    else:
        # Odd vertices: 3/8 of the edge ends + 1/8 of each opposite corner;
        # boundary edges take the midpoint.
        opp_sum = np.zeros((e, 3))
        for axis in range(3):
            opp_sum[:, axis] = np.bincount(he_edge, weights=V[opposite, axis], minlength=e)
        ends = V[E[:, 0]] + V[E[:, 1]]
        interior = (count == 2)[:, None]
        odd = np.where(interior, 0.375 * ends + 0.125 * opp_sum, 0.5 * ends)
        # Even vertices: Warren's beta over the one-ring; a boundary vertex
        # uses only its two boundary neighbours (3/4, 1/8, 1/8).
        ring_sum = np.zeros((n, 3))
        valence = np.bincount(E.ravel(), minlength=n).astype(np.float64)
        bnd = E[count == 1]
        bnd_sum = np.zeros((n, 3))
        bnd_count = np.bincount(bnd.ravel(), minlength=n)
        for axis in range(3):
            ring_sum[:, axis] = (np.bincount(E[:, 0], weights=V[E[:, 1], axis], minlength=n)
                                 + np.bincount(E[:, 1], weights=V[E[:, 0], axis], minlength=n))
            bnd_sum[:, axis] = (np.bincount(bnd[:, 0], weights=V[bnd[:, 1], axis], minlength=n)
                                + np.bincount(bnd[:, 1], weights=V[bnd[:, 0], axis], minlength=n))
        k = np.maximum(valence, 1.0)
        beta = np.where(k == 3, 3.0 / 16.0, 3.0 / (8.0 * k))
        even = (1.0 - k * beta)[:, None] * V + beta[:, None] * ring_sum
        on_boundary = (bnd_count > 0)[:, None]
        even = np.where(on_boundary, 0.75 * V + 0.125 * bnd_sum, even)
        even = np.where((valence > 0)[:, None], even, V)  # loose vertices stay
    V_new = np.concatenate([even, odd])
    mid = (n + he_edge).reshape(m, 3)  # mid[t, k]: new vertex on edge F[t,k] -> F[t,k+1]
    c0, c1, c2 = F[:, 0], F[:, 1], F[:, 2]
    m01, m12, m20 = mid[:, 0], mid[:, 1], mid[:, 2]
    F_new = np.concatenate([
        np.stack([c0, m01, m20], axis=1),
        np.stack([c1, m12, m01], axis=1),
        np.stack([c2, m20, m12], axis=1),
        np.stack([m01, m12, m20], axis=1),
    ])
    return V_new, F_new


def catmull_clark(V, Q, levels=1):
    """Catmull-Clark subdivision of a closed quad mesh.

    Each level orders the new vertices as [moved old vertices, edge points,
    face points], a function of the topology only.

    Parameters
    ----------
    V : (n, 3) float array
    Q : (f, 4) int array
        Quads, counter-clockwise seen from outside; every edge must be shared
        by exactly two quads.
    levels : int

    Returns
    -------
    V : (n', 3) float64 array
    Q : (4**levels * f, 4) int64 array
    """
    V = np.asarray(V, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.int64)
    for _ in range(levels):
        V, Q = _catmull_clark_once(V, Q)
    return V, Q


def _catmull_clark_once(V, Q):
    n, f = len(V), len(Q)
    a = Q.ravel()
    b = np.roll(Q, -1, axis=1).ravel()
    E, he_edge = _unique_edges(a, b)
    e = len(E)
    count = np.bincount(he_edge, minlength=e)
    if np.any(count != 2):
        raise ValueError(f"catmull_clark needs a closed manifold quad mesh; "
                         f"{int(np.sum(count != 2))} edges are not shared by exactly two quads")
    face_pt = V[Q].mean(axis=1)                                   # (f, 3)
    he_face = np.repeat(np.arange(f), 4)
    face_sum_e = np.zeros((e, 3))
    for axis in range(3):
        face_sum_e[:, axis] = np.bincount(he_edge, weights=face_pt[he_face, axis], minlength=e)
    edge_pt = 0.25 * (V[E[:, 0]] + V[E[:, 1]] + face_sum_e)
    # Vertex point (F + 2R + (k - 3) P) / k with F the mean of the adjacent
    # face points and R the mean of the incident edge midpoints.
    valence = np.bincount(E.ravel(), minlength=n).astype(np.float64)
    mid = 0.5 * (V[E[:, 0]] + V[E[:, 1]])
    R = np.zeros((n, 3))
    Fsum = np.zeros((n, 3))
    faces_at = np.bincount(a, minlength=n).astype(np.float64)
    for axis in range(3):
        R[:, axis] = (np.bincount(E[:, 0], weights=mid[:, axis], minlength=n)
                      + np.bincount(E[:, 1], weights=mid[:, axis], minlength=n))
        Fsum[:, axis] = np.bincount(a, weights=face_pt[he_face, axis], minlength=n)
    k = np.maximum(valence, 1.0)[:, None]
    R /= k
    Fmean = Fsum / np.maximum(faces_at, 1.0)[:, None]
    vert_pt = (Fmean + 2.0 * R + (k - 3.0) * V) / k
    V_new = np.concatenate([vert_pt, edge_pt, face_pt])
    he = (n + he_edge).reshape(f, 4)        # he[q, i]: edge point of Q[q,i] -> Q[q,i+1]
    centre = n + e + np.arange(f)
    Q_new = np.concatenate([
        np.stack([Q[:, i], he[:, i], centre, he[:, (i - 1) % 4]], axis=1) for i in range(4)
    ])
    return V_new, Q_new


def quads_to_triangles(Q):
    """Split every quad (a, b, c, d) into (a, b, c) and (a, c, d).

    The split is fixed by the indices, never by the geometry, so meshes that
    share quads share triangles.

    Returns
    -------
    F : (2f, 3) int64 array
        Triangles of quad q are rows 2q and 2q + 1.
    """
    Q = np.asarray(Q, dtype=np.int64)
    return np.stack([Q[:, [0, 1, 2]], Q[:, [0, 2, 3]]], axis=1).reshape(-1, 3)


# ---------------------------------------------------------------------------
# The creature


@dataclass(frozen=True)
class CreatureParams:
    """Proportions of a procedural quadruped (lengths in metres, angles in degrees).

    The creature stands on z = 0 (before subdivision pulls the feet up a
    little), faces +x, and is symmetric about the y = 0 plane.

    Attributes
    ----------
    body_length, body_girth : float
        Length of the trunk along x and its height (its width is 0.85 of it).
    leg_length : float
        From the belly to the ground.
    leg_thickness : float
        Width of the legs at the top.
    neck_length, neck_angle : float
        Neck length and its rise above the horizontal.
    head_size, head_pitch : float
        Width of the skull, and how far the head axis points below horizontal.
    snout_length : float
        Length of the muzzle in front of the skull.
    ear_length, ear_angle : float
        Ear length, and the ear's direction measured from straight up,
        turning outward (0 pricked up, 90 sideways, 120 hanging).
    tail_length, tail_angle, tail_curl : float
        Tail length, its rise above the horizontal at the root, and how much
        further it bends up (positive) or down along its length.
    resolution : int
        Catmull-Clark levels applied to the cage: the only parameter that
        changes the topology. 2 gives about 3k vertices; every step is 4x.
    """

    body_length: float = 1.0
    body_girth: float = 0.42
    leg_length: float = 0.45
    leg_thickness: float = 0.13
    neck_length: float = 0.22
    neck_angle: float = 40.0
    head_size: float = 0.26
    head_pitch: float = 10.0
    snout_length: float = 0.08
    ear_length: float = 0.14
    ear_angle: float = 15.0
    tail_length: float = 0.8
    tail_angle: float = 35.0
    tail_curl: float = 40.0
    resolution: int = 2


CAT = CreatureParams()
DOG = CreatureParams(
    body_length=1.1, body_girth=0.48, leg_length=0.55, leg_thickness=0.15,
    neck_length=0.28, neck_angle=45.0, head_size=0.27, head_pitch=15.0, snout_length=0.24,
    ear_length=0.2, ear_angle=115.0, tail_length=0.45, tail_angle=45.0, tail_curl=10.0)
HORSE = CreatureParams(
    body_length=1.55, body_girth=0.7, leg_length=1.05, leg_thickness=0.22,
    neck_length=0.75, neck_angle=55.0, head_size=0.3, head_pitch=50.0, snout_length=0.5,
    ear_length=0.16, ear_angle=5.0, tail_length=0.75, tail_angle=-40.0, tail_curl=-30.0)
PRESETS = {"cat": CAT, "dog": DOG, "horse": HORSE}

# Cage lattice of the trunk: cells along x (length), y (width), z (height).
_NX, _NY, _NZ = 5, 3, 2


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


class _Cage:
    """A closed quad mesh grown by extruding faces.

    Vertices are a list of positions, quads a list of 4 vertex indices. An
    extrusion keeps the extruded quad's index for its cap and appends the
    side quads, so the numbering follows from the order of operations alone.
    """

    def __init__(self, V, quads):
        self.V = [np.asarray(p, dtype=np.float64) for p in V]
        self.quads = [list(q) for q in quads]

    def extrude(self, face, rings):
        """Extrude quad ``face`` through a list of rings.

        Parameters
        ----------
        face : int
        rings : list of (centre (3,), direction (3,), half_a, half_b, twist)
            Each ring is the base quad moved to ``centre``, turned so its
            normal is ``direction`` and then by ``twist`` radians about it,
            with half-widths ``half_a`` along the quad's first edge and
            ``half_b`` across it.

        Returns
        -------
        sides : list of lists of 4 int
            Indices of the side quads of each ring, side i being the one on
            the base quad's edge i -> i + 1.
        """
        base = list(self.quads[face])
        P = np.array([self.V[i] for i in base])
        c0 = P.mean(axis=0)
        n0 = _unit(np.cross(P[2] - P[0], P[3] - P[1]))
        # The quad's midline from edge 3 to edge 1, and rings as exact
        # rectangles in that frame: mirror-image quads then give mirror-image
        # rings, whatever the base quad's skew.
        a0 = (P[1] + P[2]) - (P[0] + P[3])
        a0 = _unit(a0 - np.dot(a0, n0) * n0)
        b0 = np.cross(n0, a0)
        u = np.array([-1.0, 1.0, 1.0, -1.0])
        w = np.array([-1.0, -1.0, 1.0, 1.0])
        previous, sides = base, []
        for centre, direction, half_a, half_b, twist in rings:
            d = _unit(direction)
            R = axis_angle(d, twist) @ rotation_between(n0, d)
            a, b = R @ a0, R @ b0
            new = []
            for i in range(4):
                self.V.append(np.asarray(centre) + half_a * u[i] * a + half_b * w[i] * b)
                new.append(len(self.V) - 1)
            ring_sides = []
            for i in range(4):
                j = (i + 1) % 4
                self.quads.append([previous[i], previous[j], new[j], new[i]])
                ring_sides.append(len(self.quads) - 1)
            sides.append(ring_sides)
            previous = new
        self.quads[face] = previous
        return sides

    def centre(self, face):
        return np.mean([self.V[i] for i in self.quads[face]], axis=0)

    def normal(self, face):
        P = np.array([self.V[i] for i in self.quads[face]])
        return _unit(np.cross(P[2] - P[0], P[3] - P[1]))


def _trunk(p):
    """The trunk's quad lattice: the surface of a box of _NX x _NY x _NZ cells.

    Returns the cage and a dict ``(side, i, j) -> quad index`` where side is
    one of "bottom", "front", "back" and (i, j) the cell on that side.
    """
    length, height = p.body_length, p.body_girth
    width = 0.85 * p.body_girth
    belly = p.leg_length
    ids = {}
    V = []
    for k in range(_NZ + 1):
        for j in range(_NY + 1):
            for i in range(_NX + 1):
                if i in (0, _NX) or j in (0, _NY) or k in (0, _NZ):
                    ids[i, j, k] = len(V)
                    sx, sy, sz = 2.0 * i / _NX - 1.0, 2.0 * j / _NY - 1.0, 2.0 * k / _NZ - 1.0
                    # Pull the box's long edges halfway in to a round barrel.
                    r2, r_inf = np.hypot(sy, sz), max(abs(sy), abs(sz))
                    round_in = 0.5 + 0.5 * r_inf / r2 if r2 > 0 else 1.0
                    taper = 1.0 - 0.12 * abs(sx)      # chest and rump a little narrower
                    # Chest and rump bulge forward and back instead of ending flat.
                    dome = 1.0 + (0.1 * (1.0 - r_inf) if i in (0, _NX) else 0.0)
                    x = 0.5 * length * sx * dome
                    y = 0.5 * width * sy * round_in * taper
                    z = belly + 0.5 * height * (1.0 + sz * round_in)
                    V.append([x, y, z])
    quads, where = [], {}

    def add(corners, outward, key):
        # Orientation from lattice indices only, so it never depends on parameters.
        L = np.array(corners, dtype=np.float64)
        normal = np.cross(L[2] - L[0], L[3] - L[1])
        if np.dot(normal, outward) < 0:
            corners = corners[::-1]
        where[key] = len(quads)
        quads.append([ids[c] for c in corners])

    for i in range(_NX):
        for j in range(_NY):
            add([(i, j, 0), (i + 1, j, 0), (i + 1, j + 1, 0), (i, j + 1, 0)], (0, 0, -1),
                ("bottom", i, j))
            add([(i, j, _NZ), (i + 1, j, _NZ), (i + 1, j + 1, _NZ), (i, j + 1, _NZ)], (0, 0, 1),
                ("top", i, j))
    for i in range(_NX):
        for k in range(_NZ):
            add([(i, 0, k), (i + 1, 0, k), (i + 1, 0, k + 1), (i, 0, k + 1)], (0, -1, 0),
                ("right", i, k))
            add([(i, _NY, k), (i + 1, _NY, k), (i + 1, _NY, k + 1), (i, _NY, k + 1)], (0, 1, 0),
                ("left", i, k))
    for j in range(_NY):
        for k in range(_NZ):
            # Corners start at the cell's (j+1, k) corner: edge 0 is the cell's
            # +y side, edge 1 its top, edge 2 its -y side, edge 3 its bottom.
            add([(_NX, j + 1, k), (_NX, j + 1, k + 1), (_NX, j, k + 1), (_NX, j, k)], (1, 0, 0),
                ("front", j, k))
            add([(0, j, k), (0, j, k + 1), (0, j + 1, k + 1), (0, j + 1, k)], (-1, 0, 0),
                ("back", j, k))
    return _Cage(V, quads), where


def _leg(cage, face, p, front):
    """Four rings from the belly to the ground, knee forward, hock back."""
    c0 = cage.centre(face)
    ll, t = p.leg_length, p.leg_thickness
    bend = 0.06 * ll * (1.0 if front else -1.0)
    down = np.array([0.0, 0.0, -1.0])
    x0, y0 = c0[0] - (0.03 if front else -0.03) * p.body_length, c0[1] * 0.92
    rings = [
        ([x0, y0, ll * 0.78], down, t * 0.55, t * 0.6, 0.0),
        ([x0 + bend, y0, ll * 0.45], down, t * 0.32, t * 0.35, 0.0),
        ([x0 - 0.3 * bend, y0, ll * 0.16], down, t * 0.27, t * 0.28, 0.0),
        ([x0 + 0.25 * t, y0, 0.0], down, t * 0.36, t * 0.33, 0.0),
    ]
    cage.extrude(face, rings)


def _creature_cage(p):
    """Build the quad cage (V (n,3), Q (f,4)) of a creature with parameters p."""
    cage, where = _trunk(p)
    for front, i in ((True, _NX - 1), (False, 0)):
        for j in (0, _NY - 1):
            _leg(cage, where["bottom", i, j], p, front)

    # Neck and head from the top-middle cell of the chest. The rings twist by
    # 45 degrees so the head's cross-section is a diamond whose two upper
    # sides carry the ears.
    neck_face = where["front", _NY // 2, _NZ - 1]
    c0 = cage.centre(neck_face)
    a = np.radians(p.neck_angle)
    d_neck = np.array([np.cos(a), 0.0, np.sin(a)])
    h = np.radians(p.head_pitch)
    d_head = np.array([np.cos(h), 0.0, -np.sin(h)])
    hs, nl = p.head_size, max(p.neck_length, 0.05)
    ng = 0.5 * (0.45 * p.body_girth + hs) * 0.75
    neck_end = c0 + d_neck * nl
    skull_back = neck_end + d_neck * 0.25 * hs + d_head * 0.1 * hs
    skull_front = skull_back + d_head * 0.75 * hs
    sl = max(p.snout_length, 0.04)
    snout = skull_front + d_head * (0.55 * sl + 0.05)
    nose = snout + d_head * (0.45 * sl + 0.04)
    d_mid = _unit(d_neck + d_head)
    # Square rings without twist: a twisted four-sided tube would be chiral
    # and break the left-right symmetry of the connectivity.
    rings = [
        (c0 + d_neck * 0.45 * nl, d_neck, ng * 0.9, ng * 0.95, 0.0),
        (neck_end, d_neck, ng * 0.8, ng * 0.85, 0.0),
        (skull_back, d_mid, hs * 0.55, hs * 0.5, 0.0),
        (skull_front, d_head, hs * 0.57, hs * 0.52, 0.0),
        (snout, d_head, hs * 0.36, hs * 0.3, 0.0),
        (nose, d_head, hs * 0.25, hs * 0.22, 0.0),
    ]
    sides = cage.extrude(neck_face, rings)
    # The front quad's edge 0 is its +y side and edge 2 its -y side, so sides
    # 0 and 2 of the skull segment carry the ears: chosen by topology, never
    # by positions. Each ear starts high on its side of the skull.
    skull_sides = sides[3]
    up = np.array([0.0, 0.0, 1.0])
    for ear_face, outward in ((skull_sides[0], 1.0), (skull_sides[2], -1.0)):
        base = cage.centre(ear_face)
        n0 = cage.normal(ear_face)
        up_t = _unit(up - np.dot(up, n0) * n0)
        e = np.radians(p.ear_angle)
        d_ear = _unit([-0.15, outward * np.sin(e), np.cos(e)])
        el = p.ear_length
        d0 = _unit(n0 + up_t)
        r0 = base + n0 * 0.08 * hs + up_t * 0.32 * hs
        # The root ring leans out of the skull; the rest follows ear_angle.
        d1 = _unit(0.3 * d0 + d_ear)
        r1 = r0 + d_ear * 0.45 * el
        r2 = r1 + d_ear * 0.6 * el
        cage.extrude(ear_face, [
            (r0, d0, hs * 0.22, hs * 0.22, 0.0),
            (r1, d1, hs * 0.24, hs * 0.07, 0.0),
            (r2, d_ear, hs * 0.05, hs * 0.03, 0.0),
        ])

    # Tail from the top-middle cell of the rump, bending by tail_curl.
    tail_face = where["back", _NY // 2, _NZ - 1]
    c0 = cage.centre(tail_face)
    tl, t = max(p.tail_length, 0.05), 0.6 * p.leg_thickness
    rings, pos = [], c0
    for s in range(5):
        ang = np.radians(p.tail_angle + p.tail_curl * s / 4.0)
        d = np.array([-np.cos(ang), 0.0, np.sin(ang)])
        pos = pos + d * tl * (0.08 if s == 0 else 0.23)
        width = t * (0.6 - 0.1 * s) if s else t * 0.8
        rings.append((pos, d, width, width, 0.0))
    cage.extrude(tail_face, rings)
    return np.array(cage.V), np.array(cage.quads, dtype=np.int64)


def creature_quads(params=CAT, **overrides):
    """The creature as a subdivided quad mesh (what :func:`creature` triangulates).

    Parameters
    ----------
    params : CreatureParams
    **overrides
        Fields of :class:`CreatureParams` to change.

    Returns
    -------
    V : (n, 3) float64 array
    Q : (f, 4) int64 array
        ``f = 4**resolution`` times the cage's quad count.
    """
    if overrides:
        params = replace(params, **overrides)
    if params.resolution < 0:
        raise ValueError(f"resolution must be >= 0, got {params.resolution}")
    V, Q = _creature_cage(params)
    return catmull_clark(V, Q, params.resolution)


def creature(params=CAT, **overrides):
    """A procedural quadruped: one closed manifold triangle mesh.

    Parameters
    ----------
    params : CreatureParams
        Proportions; ``CAT``, ``DOG`` and ``HORSE`` are presets.
    **overrides
        Fields of :class:`CreatureParams` to change, e.g. ``resolution=4``.

    Returns
    -------
    V : (n, 3) float64 array
    F : (m, 3) int64 array
        Depends on ``resolution`` only: creatures of one resolution share F
        and the vertex order, so they are in correspondence.
    """
    V, Q = creature_quads(params, **overrides)
    return V, quads_to_triangles(Q)
