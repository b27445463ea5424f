# SPDX-License-Identifier: GPL-3.0-or-later
"""Parts and conjunctions described by the template's geometry, not by index files.

A rig description's ``[groups]`` table names each vertex group with one
description; :func:`evaluate_groups` turns them all into (n,) weights. The
kinds (one per description):

* ``[3, 4, 5]`` or ``{indices = [...]}``: those vertices;
* ``{file = "head.txt"}``: a file of vertex indices (``#`` comments);
* ``{axis = "X", from = 0.7, to = 1.0}``: the vertices whose share of the
  extent along the axis lies in [from, to]; with ``holding = P`` only the
  piece of that slab connected (over the mesh's edges inside the slab) to
  the point P;
* ``{around = [P, ...], radius = r}``: the geodesic ball(s) of radius
  ``r`` (a share of the template's bounding-box diagonal) around each
  point, measured over the mesh (:func:`core.regions.geodesic_distance`);
  several centres give the union of their balls;
* ``{plane = [P1, P2, P3], keep = P}``: the vertices on the side of the
  plane through three points that holds the point P (the plane's own
  vertices included);
* ``{union = [D, ...]}`` and ``{difference = [A, B, ...]}`` (A minus the
  rest), whose items are descriptions or the names of other groups.

A point P is a vertex index (a whole number) or a marker's name
(``"marker.nose"``, from the description's ``markers``:
:func:`read_template_markers`). Every malformed description raises
:class:`PartSpecError` naming the file, the group and the problem; a group
that selects no vertex is one.
"""

import os
import re

import numpy as np
from scipy.sparse.csgraph import connected_components

from .correspond import read_markers
from .errors import InputError
from .mesh import bounding_box_diagonal
from .regions import edge_graph, geodesic_distance

__all__ = ["PartSpecError", "KINDS", "REST", "geodesic_ball", "plane_side", "slab",
           "slab_piece", "read_template_markers", "evaluate_groups"]

# The key that says which kind a description is, with the other keys it may hold.
KINDS = {"indices": set(), "file": set(), "axis": {"from", "to", "holding"},
         "around": {"radius"}, "plane": {"keep"}, "union": set(), "difference": set()}
# The implicit part of every vertex in no other part (services.parts.REST).
REST = "rest"
MARKER_PREFIX = "marker."


class PartSpecError(InputError):
    """A group description that cannot be evaluated; the message names the file and group."""


def geodesic_ball(V, F, centres, radius):
    """Vertices within geodesic distance ``radius`` of any centre.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    centres : (k,) int array
    radius : float
        In the units of V.

    Returns
    -------
    (n,) bool array
    """
    return geodesic_distance(V, F, np.asarray(centres, dtype=np.int64)) <= radius


def plane_side(V, points, keep):
    """Vertices on the side of the plane through three points that holds ``keep``.

    Parameters
    ----------
    V : (n, 3) float array
    points : (3,) int array
        Vertices the plane goes through.
    keep : int
        A vertex off the plane, on the side kept.

    Returns
    -------
    (n,) bool array
        The plane's own vertices (within 1e-9 of the diagonal) included.

    Raises
    ------
    ValueError
        The three points are (nearly) collinear, or ``keep`` lies on the plane.
    """
    V = np.asarray(V, dtype=np.float64)
    a, b, c = V[np.asarray(points, dtype=np.int64)]
    normal = np.cross(b - a, c - a)
    size = np.linalg.norm(b - a) * np.linalg.norm(c - a)
    if size <= 0 or np.linalg.norm(normal) <= 1e-6 * size:
        raise ValueError("the three plane points are collinear (or repeated): they span no plane")
    normal /= np.linalg.norm(normal)
    height = (V - a) @ normal
    tolerance = 1e-9 * max(bounding_box_diagonal(V), 1e-300)
    side = height[int(keep)]
    if abs(side) <= tolerance:
        raise ValueError("the point to keep lies on the plane: it names no side")
    return np.sign(side) * height >= -tolerance


def slab(V, axis, low, high):
    """Vertices whose share of the extent along ``axis`` lies in [low, high], (n,) bool."""
    x = np.asarray(V, dtype=np.float64)[:, "XYZ".index(axis)]
    share = (x - x.min()) / max(x.max() - x.min(), 1e-300)
    return (share >= low) & (share <= high)


def slab_piece(V, F, mask, holding):
    """The piece of ``mask`` connected to vertex ``holding`` over edges inside the mask.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    mask : (n,) bool array
    holding : int
        A vertex of the mask.

    Returns
    -------
    (n,) bool array
    """
    _, labels = connected_components(edge_graph(V, F, mask), directed=False)
    return mask & (labels == labels[int(holding)])


_NAMED = re.compile(r"^\s*(\d+)\s*[,:\s]\s*\d+\s*#\s*(\S+)\s*$")


def read_template_markers(path):
    """Named template vertices from a marker-pair file (:func:`core.correspond.read_markers`).

    A line's first index is the template's vertex; its name is the
    ``# name`` comment that ``dmorph``'s marker export writes (``marker.``
    added when missing), else ``marker.NNN`` by the pair's place in the
    file (001 first).

    Returns
    -------
    dict str -> int
    """
    pairs = read_markers(path)
    with open(path, encoding="utf-8", errors="replace") as fh:
        comments = [m for m in map(_NAMED.match, fh) if m]
    named = {int(m.group(1)): m.group(2) for m in comments}
    out = {}
    for k, vertex in enumerate(pairs[:, 0].tolist()):
        name = named.get(vertex, f"{k + 1:03d}")
        out[name if name.startswith(MARKER_PREFIX) else MARKER_PREFIX + name] = vertex
    return out


class _Evaluator:
    """The groups of one description, evaluated once each, cycles refused."""

    def __init__(self, groups, V, F, markers, where, folder):
        self.groups, self.V, self.F = groups, np.asarray(V, dtype=np.float64), F
        self.markers, self.where, self.folder = markers, where, folder
        self.n = len(self.V)
        self.diagonal = bounding_box_diagonal(self.V)
        self.done, self.busy = {}, []

    def named(self, name, context):
        if name in self.done:
            return self.done[name]
        if name not in self.groups:
            if name == REST:
                raise self.error(context, f"'{REST}' (the vertices in no other part) is known "
                                          "only once every part is made: it cannot be used in "
                                          "a description")
            raise self.error(context, f"no group called {name!r} (groups: "
                                      f"{', '.join(map(repr, self.groups))})")
        if name in self.busy:
            cycle = self.busy[self.busy.index(name):] + [name]
            raise self.error(f"group {name!r}", "its description refers back to itself: "
                                                + " -> ".join(map(repr, cycle)))
        self.busy.append(name)
        mask = self.description(self.groups[name], f"group {name!r}")
        self.busy.pop()
        if not mask.any():
            raise self.error(f"group {name!r}", "selects no vertex")
        self.done[name] = mask
        return mask

    def error(self, context, problem):
        return PartSpecError(f"{self.where}: {context}: {problem}")

    def description(self, item, context):
        if isinstance(item, list):
            item = {"indices": item}
        if not isinstance(item, dict):
            raise self.error(context, "must be a list of vertex indices or a table "
                                      f"({', '.join(KINDS)}), got {item!r}")
        kinds = [k for k in KINDS if k in item]
        if len(kinds) != 1:
            raise self.error(context, f"needs exactly one of {', '.join(KINDS)}" +
                             (f", got {', '.join(kinds)}" if kinds else f", got {sorted(item)}"))
        kind = kinds[0]
        unknown = set(item) - {kind} - KINDS[kind]
        if unknown:
            raise self.error(context, f"unknown key(s) {sorted(unknown)} for {kind} (known: "
                                      f"{sorted({kind} | KINDS[kind])})")
        return getattr(self, "_" + kind)(item, context)

    def point(self, ref, context, key):
        """A vertex index from a point reference (an index or a marker name)."""
        if isinstance(ref, str):
            if ref not in self.markers:
                known = ", ".join(sorted(self.markers)) or "none: give markers in the description"
                raise self.error(context, f"{key}: unknown marker {ref!r} (markers: {known})")
            return int(self.markers[ref])
        if isinstance(ref, bool) or not isinstance(ref, (int, np.integer)):
            raise self.error(context, f"{key}: {ref!r} is neither a vertex index nor a "
                                      "marker name")
        if not 0 <= ref < self.n:
            raise self.error(context, f"{key}: vertex {ref} is outside 0..{self.n - 1}")
        return int(ref)

    def number(self, item, key, context, default=None):
        value = item.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not np.isfinite(value):
            raise self.error(context, f"{key} must be a finite number, got {value!r}")
        return float(value)

    def items(self, item, key, context):
        value = item[key]
        if not isinstance(value, list) or not value:
            raise self.error(context, f"{key} must be a non-empty list, got {value!r}")
        return value

    def _indices(self, item, context):
        values = item["indices"]
        if not isinstance(values, list) or any(
                isinstance(v, bool) or not isinstance(v, (int, np.integer)) for v in values):
            raise self.error(context, "indices must be a list of whole numbers")
        return self._mask(np.asarray(values, dtype=np.int64), context)

    def _file(self, item, context):
        path = str(item["file"])
        if self.folder and not os.path.isabs(path):
            path = os.path.join(self.folder, path)
        if not os.path.isfile(path):
            raise self.error(context, f"{path}: no such file")
        try:
            indices = np.loadtxt(path, dtype=np.int64, comments="#", ndmin=1)
        except ValueError as error:
            raise self.error(context, f"{path}: not a list of vertex indices ({error})") from None
        return self._mask(indices.ravel(), context)

    def _mask(self, indices, context):
        if len(indices) and (indices.min() < 0 or indices.max() >= self.n):
            raise self.error(context, f"has vertex indices outside 0..{self.n - 1}")
        mask = np.zeros(self.n, dtype=bool)
        mask[indices] = True
        return mask

    def _axis(self, item, context):
        axis = str(item["axis"]).upper()
        if axis not in ("X", "Y", "Z"):
            raise self.error(context, f"axis must be X, Y or Z, got {item['axis']!r}")
        low, high = self.number(item, "from", context, 0.0), self.number(item, "to", context, 1.0)
        if not 0.0 <= low <= high <= 1.0:
            raise self.error(context, f"from {low:g} and to {high:g} must be shares of the extent "
                                      "with 0 <= from <= to <= 1")
        mask = slab(self.V, axis, low, high)
        if "holding" not in item:
            return mask
        holding = self.point(item["holding"], context, "holding")
        if not mask[holding]:
            raise self.error(context, f"holding: vertex {holding} is outside the slab {axis} "
                                      f"{low:g}..{high:g}")
        return slab_piece(self.V, self.F, mask, holding)

    def _around(self, item, context):
        refs = item["around"] if isinstance(item["around"], list) else [item["around"]]
        if not refs:
            raise self.error(context, "around must name at least one marker or vertex")
        centres = [self.point(ref, context, "around") for ref in refs]
        if "radius" not in item:
            raise self.error(context, "around needs a radius (a share of the bounding-box "
                                      "diagonal, e.g. 0.2)")
        radius = self.number(item, "radius", context)
        if radius <= 0:
            raise self.error(context, f"radius must be above 0, got {radius:g}")
        return geodesic_ball(self.V, self.F, centres, radius * self.diagonal)

    def _plane(self, item, context):
        refs = item["plane"]
        if not isinstance(refs, list) or len(refs) != 3:
            raise self.error(context, f"plane must name three markers or vertices, got {refs!r}")
        points = [self.point(ref, context, "plane") for ref in refs]
        if "keep" not in item:
            raise self.error(context, "plane needs keep = a marker or vertex on the side kept")
        keep = self.point(item["keep"], context, "keep")
        try:
            return plane_side(self.V, points, keep)
        except ValueError as error:
            raise self.error(context, f"plane {refs}: {error}") from None

    def _union(self, item, context):
        masks = [self.part(sub, f"{context}: union item {k + 1}")
                 for k, sub in enumerate(self.items(item, "union", context))]
        return np.any(masks, axis=0)

    def _difference(self, item, context):
        masks = [self.part(sub, f"{context}: difference item {k + 1}")
                 for k, sub in enumerate(self.items(item, "difference", context))]
        return masks[0] & ~np.any(masks[1:], axis=0) if len(masks) > 1 else masks[0]

    def part(self, sub, context):
        """An item of a union or difference: another group's name or a description."""
        return self.named(sub, context) if isinstance(sub, str) else self.description(sub, context)


def evaluate_groups(groups, V, F, markers=None, where="rig", folder=None):
    """Every group of a description as (n,) weights (1 inside, 0 outside).

    Parameters
    ----------
    groups : dict str -> description
        The description's ``[groups]`` (see the module docstring).
    V : (n, 3) float array
        The template.
    F : (m, 3) int array
    markers : dict str -> int, optional
        Marker names (``marker.nose``) to template vertices.
    where : str
        Starts every message (the description file).
    folder : str, optional
        Where relative ``file`` paths are found.

    Returns
    -------
    dict str -> (n,) float64 array

    Raises
    ------
    PartSpecError
        Naming ``where``, the group and the problem.
    """
    for name in groups:
        if name in (REST, "part." + REST):
            raise PartSpecError(f"{where}: group {name!r}: '{REST}' is the implicit part of the "
                                "vertices in no other part; give this group another name")
    evaluator = _Evaluator(dict(groups), V, np.asarray(F, dtype=np.int64), dict(markers or {}),
                           where, folder)
    return {name: evaluator.named(name, f"group {name!r}").astype(np.float64) for name in groups}
