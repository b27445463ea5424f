# SPDX-License-Identifier: GPL-3.0-or-later
"""Triangle meshes as ``V`` (n, 3) float and ``F`` (m, 3) int arrays, and
polygon meshes as Blender (and the mesh files) store them (:class:`Polygons`).

Polygons are fan-triangulated so a polygon's triangles keep its vertex
order; everything else here (edges, adjacency, components, areas, normals,
winding and which way each piece faces, checks) works on the triangles.
Nothing in this module knows Blender.

Which way a piece faces (:func:`piece_orientations`) is the sign of its
signed volume, ``(1/6) sum a . (b x c)`` over its triangles: positive when
the normals the winding gives point out of the solid. On a closed,
consistently wound piece that is exact. Elsewhere the triangles' oriented
edges do not cancel: what is left (open borders, seams between triangles
wound against each other, odd non-manifold edges) is closed here by cones,
and the volume of the closed piece is ``V(c) - (1/3) sum_l (p_l - c) . B_l``
for a cone to a point ``p_l`` over each connected part ``l`` of what is
left, whose vector area is ``B_l`` (``V(c)``: the volume with every cone to
the centre ``c`` of the piece's bounding box). Over every ``p_l`` in that box
it ranges over ``V(c) +- (1/3) sum_l sum_i h_i |B_l,i|`` (``h``: the box's
half widths), so when ``|V(c)|`` is larger than that bound every such
closure agrees on the sign and it is known; otherwise it is unknown. Small
holes or a few triangles wound the wrong way leave the sign known; a sheet,
or a piece wound half one way and half the other, leaves it unknown.

Length: the relations of one triangle mesh (edges and which way triangles
run along them, adjacency, pieces, which way each faces) share their edge
keys, and :func:`check_mesh` reports on all of them; kept together so a
check and what it checks stay side by side.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import InputError

__all__ = [
    "MeshError",
    "MeshProblem",
    "Polygons",
    "Orientations",
    "triangulate_polygons",
    "edges",
    "edge_face_counts",
    "face_adjacency",
    "vertex_components",
    "face_components",
    "face_areas",
    "face_normals",
    "vertex_normals",
    "winding_conflicts",
    "piece_orientations",
    "inspect_mesh",
    "refuse_errors",
    "bounding_box_diagonal",
    "used_vertices",
    "farthest_points",
    "check_mesh",
    "require_valid",
]


# The fix a winding or orientation warning gives.
RECALCULATE = (
    "recalculate the normals (Blender: Edit Mode, Mesh > Normals > Recalculate Outside)")


class MeshError(InputError):
    """Input that the method cannot work on, with a message naming the mesh
    and the problem."""


@dataclass(frozen=True)
class MeshProblem:
    """One finding of :func:`check_mesh`.

    ``severity`` is ``"error"`` for input nothing can be computed from
    (non-finite coordinates, indices out of range, empty) and ``"warning"``
    for input the method handles but a user should know about (degenerate
    triangles, non-manifold edges, several pieces, inconsistent winding,
    normals that point inward).
    """

    kind: str
    severity: str
    count: int
    message: str
    examples: tuple = field(default=())


def triangulate_polygons(loop_vertices, loop_starts, loop_totals):
    """Fan-triangulate polygons given the way Blender stores them.

    Parameters
    ----------
    loop_vertices : (L,) int array
        Vertex index of every polygon corner, polygons one after another.
    loop_starts : (P,) int array
        Index into ``loop_vertices`` of each polygon's first corner.
    loop_totals : (P,) int array
        Corner count of each polygon (3 or more).

    Returns
    -------
    F : (m, 3) int64 array
        Triangles ``(c0, c_j, c_j+1)`` for ``j = 1 .. total-2``, in polygon order.
    face_polygon : (m,) int64 array
        The polygon each triangle came from.
    """
    loop_vertices = np.asarray(loop_vertices, dtype=np.int64)
    loop_starts = np.asarray(loop_starts, dtype=np.int64)
    loop_totals = np.asarray(loop_totals, dtype=np.int64)
    if np.any(loop_totals < 3):
        bad = np.flatnonzero(loop_totals < 3)
        raise MeshError(f"polygons {bad[:5].tolist()} have fewer than 3 corners")
    per_poly = loop_totals - 2
    face_polygon = np.repeat(np.arange(len(loop_totals)), per_poly)
    # j runs 1 .. total-2 inside each polygon.
    first_face = np.cumsum(per_poly) - per_poly
    j = np.arange(len(face_polygon)) - np.repeat(first_face, per_poly) + 1
    start = loop_starts[face_polygon]
    F = np.stack(
        [loop_vertices[start], loop_vertices[start + j], loop_vertices[start + j + 1]], axis=1
    )
    return F, face_polygon


@dataclass
class Polygons:
    """A polygon mesh as Blender stores one.

    Attributes
    ----------
    V : (n, 3) float64 array
    loop_vertices : (L,) int64 array
        Corner vertex indices, polygons one after another.
    loop_starts, loop_totals : (P,) int64 arrays
    """

    V: np.ndarray
    loop_vertices: np.ndarray
    loop_starts: np.ndarray
    loop_totals: np.ndarray

    @classmethod
    def from_lists(cls, V, polygons):
        totals = np.array([len(p) for p in polygons], dtype=np.int64)
        loops = np.fromiter((i for p in polygons for i in p), dtype=np.int64,
                            count=int(totals.sum()))
        return cls.from_corners(V, loops, totals)

    @classmethod
    def from_corners(cls, V, loop_vertices, loop_totals):
        """Polygons stored one after another: ``loop_totals[p]`` corners each."""
        totals = np.asarray(loop_totals, dtype=np.int64)
        return cls(np.asarray(V, dtype=np.float64).reshape(-1, 3),
                   np.asarray(loop_vertices, dtype=np.int64), np.cumsum(totals) - totals, totals)

    @classmethod
    def from_triangles(cls, V, F):
        F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
        return cls(np.asarray(V, dtype=np.float64), F.ravel(), 3 * np.arange(len(F)),
                   np.full(len(F), 3, dtype=np.int64))

    def triangles(self):
        """(F (m, 3), face_polygon (m,)) by fan triangulation."""
        return triangulate_polygons(self.loop_vertices, self.loop_starts, self.loop_totals)

    def polygon_list(self):
        return [self.loop_vertices[s:s + t] for s, t in zip(self.loop_starts, self.loop_totals)]

    def corners_in_order(self):
        """Every polygon's corners, polygon after polygon, (L,) int64.

        ``loop_vertices`` itself when the polygons are stored in order (files,
        and Blender as it writes them); gathered otherwise.
        """
        totals = np.asarray(self.loop_totals, dtype=np.int64)
        packed = np.cumsum(totals) - totals
        if np.array_equal(self.loop_starts, packed):
            return np.asarray(self.loop_vertices, dtype=np.int64)[:int(totals.sum())]
        within = np.arange(int(totals.sum())) - np.repeat(packed, totals)
        return np.asarray(self.loop_vertices, dtype=np.int64)[
            np.repeat(self.loop_starts, totals) + within]


def edges(F):
    """Unique undirected edges of a triangle mesh.

    Parameters
    ----------
    F : (m, 3) int array

    Returns
    -------
    E : (e, 2) int64 array
        Edges with ``E[:, 0] < E[:, 1]``, sorted.
    """
    return edge_face_counts(F)[0]


def _edge_keys(F):
    """Sorted half-edges as (3m, 2) and the triangle each came from (3m,)."""
    m = len(F)
    half = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]).astype(np.int64)
    return np.sort(half, axis=1), np.tile(np.arange(m), 3)


def _edge_ids(keys):
    """One int64 per sorted edge, ``lo * n + hi``: np.unique on a 1-D key is
    some 30 times faster than on rows (``axis=0``)."""
    n = int(keys.max()) + 1 if len(keys) else 1
    return keys[:, 0] * n + keys[:, 1], n


def edge_face_counts(F):
    """How many triangles use each edge.

    Returns
    -------
    E : (e, 2) int64 array
        Unique edges, sorted.
    counts : (e,) int64 array
        1 on a boundary, 2 inside a manifold, more on non-manifold edges.
    """
    E, counts, _ = _edge_directions(F)
    return E, counts


def _edge_directions(F):
    """Unique edges, how many triangles use each, and which way they run along it.

    Returns
    -------
    E : (e, 2) int64 array
        Unique edges, ``E[:, 0] < E[:, 1]``, sorted (a triangle's repeated
        corner gives an edge ``(a, a)``).
    counts : (e,) int64 array
        Triangles using each edge.
    net : (e,) int64 array
        Triangles running along it from ``E[:, 0]`` to ``E[:, 1]`` less those
        running the other way: 0 where consistently wound neighbours meet,
        +-2 where two triangles are wound against each other, +-1 on a border.
    """
    F = np.asarray(F, dtype=np.int64)
    half = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    keys = np.sort(half, axis=1)
    ids, n = _edge_ids(keys)
    uniq, inverse, counts = np.unique(ids, return_inverse=True, return_counts=True)
    way = np.sign(half[:, 1] - half[:, 0])  # 0 for (a, a): it runs nowhere
    net = np.bincount(inverse.ravel(), weights=way, minlength=len(uniq))
    return np.stack([uniq // n, uniq % n], axis=1), counts, net.astype(np.int64)


def face_adjacency(F):
    """Pairs of triangles that share an edge.

    Parameters
    ----------
    F : (m, 3) int array

    Returns
    -------
    pairs : (p, 2) int64 array
        ``(i, j)`` with ``i < j``; on a non-manifold edge every pair of its
        triangles is listed.
    """
    keys, tri = _edge_keys(F)
    if len(keys) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    _, inverse = np.unique(_edge_ids(keys)[0], return_inverse=True)
    order = np.argsort(inverse, kind="stable")
    inv_sorted, tri_sorted = inverse[order], tri[order]
    # Runs of equal edge id: pair each member with every later member. Runs are
    # 2 long on manifold meshes, so pair consecutive members, then the rest.
    pairs = []
    offset = 1
    while True:
        same = inv_sorted[offset:] == inv_sorted[:-offset] if offset < len(inv_sorted) else []
        if not np.any(same):
            break
        idx = np.flatnonzero(same)
        pairs.append(np.stack([tri_sorted[idx], tri_sorted[idx + offset]], axis=1))
        offset += 1
    if not pairs:
        return np.zeros((0, 2), dtype=np.int64)
    P = np.sort(np.concatenate(pairs), axis=1)
    P = P[P[:, 0] != P[:, 1]]
    return np.unique(P, axis=0)


def vertex_components(F, n_vertices):
    """Connected components of the vertex graph.

    Returns
    -------
    count : int
    labels : (n,) int array
        Component of every vertex; a vertex in no triangle is a component of its own.
    """
    return _edge_components(edges(F), n_vertices)


def _edge_components(E, n_vertices):
    """:func:`vertex_components` of the graph of the edges ``E`` (e, 2)."""
    A = sp.coo_matrix(
        (np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n_vertices, n_vertices)
    )
    return connected_components(A, directed=False)


def face_components(F, n_vertices=None):
    """Connected components of triangles (through shared vertices).

    Returns
    -------
    count : int
    labels : (m,) int array
    """
    n = int(F.max()) + 1 if n_vertices is None else n_vertices
    count, vlabels = vertex_components(F, n)
    used = np.unique(vlabels[F[:, 0]])
    remap = np.full(count, -1)
    remap[used] = np.arange(len(used))
    return len(used), remap[vlabels[F[:, 0]]]


def face_areas(V, F):
    """Triangle areas, (m,)."""
    return 0.5 * np.linalg.norm(_cross(V, F), axis=1)


def _cross(V, F):
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def face_normals(V, F):
    """Unit triangle normals, (m, 3); zero for degenerate triangles."""
    c = _cross(V, F)
    norm = np.linalg.norm(c, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norm > 0, c / np.where(norm > 0, norm, 1), 0.0)


def vertex_normals(V, F):
    """Area-weighted unit vertex normals, (n, 3); zero where undefined."""
    c = _cross(V, F)
    N = np.zeros_like(V, dtype=np.float64)
    for corner in range(3):
        np.add.at(N, F[:, corner], c)
    norm = np.linalg.norm(N, axis=1, keepdims=True)
    return np.where(norm > 0, N / np.where(norm > 0, norm, 1), 0.0)


def winding_conflicts(F):
    """Edges whose two triangles are wound against each other.

    Two consistently wound neighbours run along the edge they share in
    opposite directions (``a -> b`` and ``b -> a``); where both run ``a -> b``
    one of them is flipped, and their normals point to opposite sides.
    Edges of more than two triangles are left to the non-manifold check:
    they have no consistent winding to compare with.

    Parameters
    ----------
    F : (m, 3) int array

    Returns
    -------
    E : (k, 2) int64 array
        The edges, ``E[:, 0] < E[:, 1]``, sorted; empty for a consistently
        wound mesh.
    """
    return _winding_conflicts(*_edge_directions(F))


def _winding_conflicts(E, counts, net):
    """:func:`winding_conflicts` from :func:`_edge_directions`' answer."""
    return E[(counts == 2) & (net != 0)]


@dataclass(frozen=True)
class Orientations:
    """Which way each piece of a triangle mesh faces (:func:`piece_orientations`).

    Attributes
    ----------
    labels : (m,) int64 array
        The piece of every triangle, as :func:`face_components` numbers them.
    first_vertex : (c,) int64 array
        A vertex of each piece (its lowest index), for messages.
    volume : (c,) float64 array
        Signed volume of each piece, what is left open closed by cones to the
        centre of its bounding box (see the module notes).
    doubt : (c,) float64 array
        How far ``volume`` moves at most when those cones go to any other
        points of the box instead: 0 for a closed piece.
    closed : (c,) bool array
        The piece is closed and consistently wound: every edge is run along
        as often one way as the other.
    sign : (c,) int8 array
        +1 facing outward (positive volume), -1 inward, 0 unknown (the
        volume's sign depends on how the piece is closed, or the piece is flat).
    """

    labels: np.ndarray
    first_vertex: np.ndarray
    volume: np.ndarray
    doubt: np.ndarray
    closed: np.ndarray
    sign: np.ndarray

    def facing(self):
        """The mesh as a whole: ``"outward"`` or ``"inward"`` when every piece
        whose sign is known faces that way, ``"mixed"`` when they disagree,
        ``"unknown"`` when no piece's sign is known."""
        known = set(self.sign[self.sign != 0].tolist())
        return {frozenset(): "unknown", frozenset({1}): "outward",
                frozenset({-1}): "inward"}.get(frozenset(known), "mixed")


def piece_orientations(V, F):
    """Which way each connected piece of a triangle mesh faces, by its signed volume.

    Exact on a closed, consistently wound piece; on another piece the sign
    is known only when every closure of what is left open by cones from
    points of the piece's bounding box agrees on it (the module notes).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
        At least one triangle, indices in range (:func:`check_mesh` finds
        meshes that are not so).

    Returns
    -------
    Orientations
    """
    F = np.asarray(F, dtype=np.int64)
    return _piece_orientations(V, F, *_edge_directions(F))


def _piece_orientations(V, F, E, counts, net):
    """:func:`piece_orientations` with :func:`_edge_directions`' answer."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    _, vertex_piece = _edge_components(E, n)
    pieces, labels = np.unique(vertex_piece[F[:, 0]], return_inverse=True)
    labels = labels.ravel()
    c = len(pieces)
    remap = np.full(int(vertex_piece.max()) + 1, -1)
    remap[pieces] = np.arange(c)
    vertex_piece = remap[vertex_piece]              # -1 for a vertex in no triangle
    on = vertex_piece >= 0
    lo = np.full((c, 3), np.inf)
    hi = np.full((c, 3), -np.inf)
    np.minimum.at(lo, vertex_piece[on], V[on])
    np.maximum.at(hi, vertex_piece[on], V[on])
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    first_vertex = np.full(c, n, dtype=np.int64)
    np.minimum.at(first_vertex, vertex_piece[on], np.flatnonzero(on))
    # Centred on each piece's box: the volumes of cones to its centre, and
    # fewer digits lost than about a far origin.
    X = V - centre[np.maximum(vertex_piece, 0)]
    tetra = np.einsum("ij,ij->i", X[F[:, 0]], np.cross(X[F[:, 1]], X[F[:, 2]])) / 6
    volume = np.bincount(labels, weights=tetra, minlength=c)
    # What is left where oriented edges do not cancel, in connected parts.
    left = (net != 0) & (E[:, 0] != E[:, 1])
    R, w = E[left], net[left]
    doubt = np.zeros(c)
    if len(R):
        A = sp.coo_matrix((np.ones(len(R)), (R[:, 0], R[:, 1])), shape=(n, n))
        _, part = connected_components(A, directed=False)
        parts, part_of_edge = np.unique(part[R[:, 0]], return_inverse=True)
        B = np.zeros((len(parts), 3))
        np.add.at(B, part_of_edge.ravel(), 0.5 * w[:, None] * np.cross(X[R[:, 0]], X[R[:, 1]]))
        piece_of_part = np.empty(len(parts), dtype=np.int64)
        piece_of_part[part_of_edge] = vertex_piece[R[:, 0]]  # a part lies in one piece
        doubt = np.bincount(piece_of_part, minlength=c,
                            weights=np.einsum("ij,ij->i", np.abs(B), half[piece_of_part]) / 3)
    closed = np.bincount(vertex_piece[R[:, 0]], minlength=c) == 0
    # A flat closed piece (two sheets back to back) has a volume of rounding
    # error: below this share of its box's cube it counts as none.
    flat = 1e-9 * np.linalg.norm(hi - lo, axis=1) ** 3
    sign = np.where(np.abs(volume) > np.maximum(doubt, flat), np.sign(volume), 0).astype(np.int8)
    return Orientations(labels, first_vertex, volume, doubt, closed, sign)


def used_vertices(F, n_vertices):
    """Boolean mask (n,) of vertices referenced by some triangle."""
    mask = np.zeros(n_vertices, dtype=bool)
    mask[np.asarray(F).ravel()] = True
    return mask


def bounding_box_diagonal(V):
    """Length of the axis-aligned bounding box diagonal of ``V`` (n, 3)."""
    V = np.asarray(V)
    if len(V) == 0:
        return 0.0
    return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))


def farthest_points(V, k):
    """k well-spread vertex indices: farthest-point sampling from the +x extreme.

    Each next vertex is the one farthest (straight-line) from those picked,
    so the picks cover the shape evenly; the start makes it deterministic.

    Parameters
    ----------
    V : (n, 3) float array
    k : int
        At most n.

    Returns
    -------
    (k,) int64 array
        Distinct indices into V while k <= the number of distinct points.
    """
    V = np.asarray(V, dtype=np.float64)
    picked = [int(np.argmax(V[:, 0]))]
    d = np.linalg.norm(V - V[picked[0]], axis=1)
    for _ in range(int(k) - 1):
        picked.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(V - V[picked[-1]], axis=1))
    return np.array(picked, dtype=np.int64)


def check_mesh(V, F, name="mesh", degenerate_tolerance=1e-12):
    """Everything that is wrong or unusual about a triangle mesh: the
    problems of :func:`inspect_mesh`.
    """
    return inspect_mesh(V, F, name, degenerate_tolerance)[0]


def inspect_mesh(V, F, name="mesh", degenerate_tolerance=1e-12):
    """Everything that is wrong or unusual about a triangle mesh, and which
    way its pieces face (which the "inward" warning comes from: a caller
    that needs both asks once).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    name : str
        Used in every message, so the user knows which mesh is meant.
    degenerate_tolerance : float
        A triangle is degenerate when its area is below this share of the
        squared bounding-box diagonal.

    Returns
    -------
    problems : list of MeshProblem
        Errors first, then warnings; empty for a clean mesh.
    orientations : Orientations or None
        :func:`piece_orientations`; None when an error stops the checks.
    """
    V = np.asarray(V)
    F = np.asarray(F)
    problems = []

    def add(kind, severity, count, message, examples=()):
        problems.append(
            MeshProblem(kind, severity, int(count), f"{name}: {message}", tuple(examples))
        )

    if V.ndim != 2 or V.shape[1] != 3:
        add("shape", "error", 1, f"vertices must be an (n, 3) array, got shape {V.shape}")
        return problems, None
    if len(V) == 0:
        add("empty", "error", 1, "has no vertices")
        return problems, None
    if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0:
        add("empty", "error", 1, "has no triangles")
        return problems, None
    finite = np.isfinite(V).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        add("non-finite", "error", len(bad),
            f"{len(bad)} vertices have NaN or infinite coordinates (first: {bad[:5].tolist()})",
            bad[:5].tolist())
        return problems, None
    if F.min() < 0 or F.max() >= len(V):
        bad = np.flatnonzero((F < 0).any(axis=1) | (F >= len(V)).any(axis=1))
        add("index", "error", len(bad),
            f"{len(bad)} triangles use vertex indices outside 0..{len(V) - 1}", bad[:5].tolist())
        return problems, None

    repeated = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])
    diag = bounding_box_diagonal(V[used_vertices(F, len(V))])
    area = face_areas(V.astype(np.float64), F)
    degenerate = repeated | (area <= degenerate_tolerance * max(diag, 1e-300) ** 2)
    if degenerate.all():
        # No triangle spans an area: no normal, no deformation matrix, no
        # scale to normalise by. Every verb would give a point, a NaN or a
        # traceback from it (a model all at one point crashed morph --normalize).
        add("collapsed", "error", len(F),
            f"every one of its {len(F)} triangles has zero area (its vertices lie at one point "
            f"or on one line; bounding-box diagonal {diag:.3g}): it has no surface to work with")
        return problems, None
    if degenerate.any():
        bad = np.flatnonzero(degenerate)
        add("degenerate", "warning", len(bad),
            f"{len(bad)} degenerate (zero-area) triangles (first: {bad[:5].tolist()})",
            bad[:5].tolist())
    E, counts, net = _edge_directions(F)
    nonmanifold = counts > 2
    if nonmanifold.any():
        add("non-manifold", "warning", nonmanifold.sum(),
            f"{int(nonmanifold.sum())} non-manifold edges (used by more than two triangles, "
            f"first: {E[nonmanifold][:3].tolist()})", E[nonmanifold][:3].tolist())
    boundary = counts == 1
    if boundary.any():
        add("boundary", "warning", boundary.sum(),
            f"{int(boundary.sum())} boundary edges (the surface has holes or open borders)")
    conflicts = _winding_conflicts(E, counts, net)
    if len(conflicts):
        add("winding", "warning", len(conflicts),
            f"{len(conflicts)} edges with inconsistent winding: the two triangles on each are "
            f"wound against each other, so their normals point to opposite sides (first: "
            f"{conflicts[:3].tolist()}); {RECALCULATE}", conflicts[:3].tolist())
    facing = _piece_orientations(V, F, E, counts, net)
    count = len(facing.sign)
    if count > 1:
        add("components", "warning", count, f"{count} disconnected pieces")
    inward = np.flatnonzero(facing.sign < 0)
    if len(inward):
        firsts = ", ".join(map(str, facing.first_vertex[inward][:5].tolist()))
        which = "" if count == 1 else (
            f" on {len(inward)} of {count} pieces (the piece"
            f"{' of vertex' if len(inward) == 1 else 's of vertices'} {firsts})")
        add("inward", "warning", len(inward),
            f"normals point inward{which}: the signed volume is negative, so the faces are "
            "wound the other way round (clockwise seen from outside), and a wrap between it and "
            f"a mesh facing outward matches almost nothing; {RECALCULATE}, or for a wrap's "
            "target give dmorph correspond --flip-target (Flip Target in the Wrap panel)",
            facing.first_vertex[inward][:5].tolist())
    loose = ~used_vertices(F, len(V))
    if loose.any():
        add("loose", "warning", loose.sum(), f"{int(loose.sum())} vertices in no triangle")
    return problems, facing


def require_valid(V, F, name="mesh", forbid=()):
    """Raise :class:`MeshError` for every error of :func:`check_mesh`, and for
    the warning kinds listed in ``forbid``.

    Returns
    -------
    warnings : list of MeshProblem
        The remaining warnings, for the caller to report.
    """
    return refuse_errors(check_mesh(V, F, name), forbid)


def refuse_errors(problems, forbid=()):
    """Raise :class:`MeshError` for every error among ``problems`` (of
    :func:`check_mesh` or :func:`inspect_mesh`), and for the warning kinds
    listed in ``forbid``.

    Returns
    -------
    warnings : list of MeshProblem
        The remaining warnings, for the caller to report.
    """
    fatal = [p for p in problems if p.severity == "error" or p.kind in forbid]
    if fatal:
        raise MeshError("; ".join(p.message for p in fatal))
    return [p for p in problems if p.severity == "warning"]
