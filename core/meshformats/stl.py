# SPDX-License-Identifier: GPL-3.0-or-later
"""STL, binary and ASCII: a triangle soup, its equal corners merged on reading."""

import struct

import numpy as np

from ..errors import MeshFileError
from ..mesh import Polygons
from .text import is_number

__all__ = ["read", "write"]


STL_RECORD = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])


def read(path, data):
    """The mesh in ``data``, the bytes of the file ``path`` (named in errors)."""
    n_binary = struct.unpack("<I", data[80:84])[0] if len(data) >= 84 else None
    if n_binary is not None and len(data) == 84 + 50 * n_binary:
        corners = np.frombuffer(data, STL_RECORD, n_binary, 84)["v"].reshape(-1, 3)
        # A damaged file's signalling NaNs make numpy 1.x warn on the cast;
        # the NaNs themselves are the loader's to refuse (services.meshfiles).
        with np.errstate(invalid="ignore"):
            corners = corners.astype(np.float64)
    elif data.lstrip()[:5].lower() == b"solid":
        corners = _ascii_stl_corners(path, data)
    elif n_binary is not None:
        raise MeshFileError(f"{path}: a binary STL of {len(data)} bytes, but its header "
                            f"announces {n_binary} triangles ({84 + 50 * n_binary} bytes): "
                            "truncated, or not an STL")
    else:
        raise MeshFileError(f"{path}: {len(data)} bytes, too short for a binary STL, and it "
                            "does not start with 'solid'")
    V, inverse = merge_equal_rows(corners)
    return Polygons.from_triangles(V, inverse.reshape(-1, 3))


def merge_equal_rows(P):
    """``np.unique(P, axis=0, return_inverse=True)`` by one lexsort: 10x faster.

    Returns
    -------
    U : (u, 3) float64 array
        The distinct rows, in lexicographic order.
    inverse : (len(P),) int64 array
    """
    if len(P) == 0:
        return P.reshape(0, 3), np.zeros(0, dtype=np.int64)
    order = np.lexsort(P.T[::-1])
    sorted_rows = P[order]
    new = np.r_[True, np.any(sorted_rows[1:] != sorted_rows[:-1], axis=1)]
    inverse = np.empty(len(P), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return sorted_rows[new], inverse


def _ascii_stl_corners(path, data):
    words = data.split()
    facets = np.array([i for i, w in enumerate(words) if w == b"facet"], dtype=np.int64)
    vertex = np.array([i for i, w in enumerate(words) if w == b"vertex"], dtype=np.int64)
    per_facet = np.diff(np.searchsorted(vertex, np.r_[facets, len(words)]))
    if len(vertex) and (not len(facets) or vertex[0] < facets[0]):
        raise MeshFileError(f"{path}: a vertex before the first facet")
    if np.any(per_facet != 3):
        f = int(np.flatnonzero(per_facet != 3)[0])
        raise MeshFileError(f"{path}: facet {f} has {int(per_facet[f])} vertices, not 3 "
                            "(truncated or not an STL)")
    if len(vertex) and vertex[-1] + 4 > len(words):
        raise MeshFileError(f"{path}: ends inside the last vertex")
    # ASCII STL announces no count: its closing words tell a whole file from a cut one.
    closing = np.array([i for i, w in enumerate(words) if w == b"endfacet"], dtype=np.int64)
    per_facet = np.diff(np.searchsorted(closing, np.r_[facets, len(words)]))
    if np.any(per_facet != 1):
        f = int(np.flatnonzero(per_facet != 1)[0])
        raise MeshFileError(f"{path}: facet {f} has no 'endfacet' (truncated or not an STL)")
    if b"endsolid" not in words[int(closing[-1]) + 1 if len(closing) else 0:]:
        raise MeshFileError(f"{path}: ends before 'endsolid' (truncated?)")
    rows = [words[i + 1:i + 4] for i in vertex]
    try:
        return np.array(rows, dtype=np.float64).reshape(-1, 3)
    except ValueError:
        for corner, row in enumerate(rows):
            if not all(is_number(w) for w in row):
                raise MeshFileError(
                    f"{path}: facet {corner // 3}: vertex "
                    f"{b' '.join(row).decode('ascii', 'replace')[:40]!r} is not 3 numbers"
                ) from None
        raise


def write(path, V, mesh, binary=True):
    """Write the fan triangles of ``mesh`` as binary STL (float32; always binary)."""
    if np.abs(V).max(initial=0.0) > np.finfo(np.float32).max:
        raise MeshFileError(f"{path}: not written: coordinates beyond STL's 32-bit range")
    F, _ = mesh.triangles()
    tri = V[F].astype("<f4")
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    records = np.zeros(len(F), STL_RECORD)
    records["n"], records["v"] = np.where(np.isfinite(normal), normal, 0), tri
    with open(path, "wb") as fh:
        fh.write(b"Deformation Morph STL".ljust(80, b" "))
        fh.write(struct.pack("<I", len(F)))
        fh.write(records.tobytes())
