# SPDX-License-Identifier: GPL-3.0-or-later
"""Reading and writing OBJ, PLY, OFF and STL meshes with numpy alone.

Vertex order is kept exactly as in the file (that order *is* the
correspondence between unified models), polygons are kept as polygons, and
every failure is a :class:`MeshFileError` naming the file and the problem.
"""

import os
import struct
from dataclasses import dataclass

import numpy as np

from .mesh import triangulate_polygons

__all__ = ["MeshFileError", "Polygons", "read_mesh", "write_mesh", "SUFFIXES"]

SUFFIXES = (".obj", ".ply", ".off", ".stl")


class MeshFileError(ValueError):
    """A mesh file that is missing, unreadable or not a mesh."""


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
        starts = np.cumsum(totals) - totals
        return cls(np.asarray(V, dtype=np.float64).reshape(-1, 3), loops, starts, totals)

    @classmethod
    def from_triangles(cls, V, F):
        F = np.asarray(F, dtype=np.int64)
        return cls(np.asarray(V, dtype=np.float64), F.ravel(), 3 * np.arange(len(F)),
                   np.full(len(F), 3, dtype=np.int64))

    def triangles(self):
        """(F (m, 3), face_polygon (m,)) by fan triangulation."""
        return triangulate_polygons(self.loop_vertices, self.loop_starts, self.loop_totals)

    def polygon_list(self):
        return [self.loop_vertices[s:s + t] for s, t in zip(self.loop_starts, self.loop_totals)]


def read_mesh(path):
    """Read a mesh file by its suffix.

    Parameters
    ----------
    path : str or os.PathLike
        ``.obj``, ``.ply`` (ASCII or binary), ``.off`` or ``.stl`` (ASCII or
        binary; STL repeats corners per facet, so equal corners are merged).

    Returns
    -------
    Polygons
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    readers = {".obj": _read_obj, ".ply": _read_ply, ".off": _read_off, ".stl": _read_stl}
    if suffix not in readers:
        raise MeshFileError(f"{path}: unknown mesh format {suffix!r} "
                            f"(readable: {', '.join(SUFFIXES)})")
    if not os.path.isfile(path):
        raise MeshFileError(f"{path}: no such file")
    try:
        mesh = readers[suffix](path)
    except MeshFileError:
        raise
    except StopIteration:
        raise MeshFileError(f"{path}: ends before all the vertices and faces its header "
                            "announces") from None
    except (ValueError, IndexError, struct.error, UnicodeDecodeError, OSError) as exc:
        raise MeshFileError(f"{path}: cannot be read as {suffix[1:].upper()}: {exc}") from exc
    if len(mesh.V) == 0:
        raise MeshFileError(f"{path}: has no vertices")
    if len(mesh.loop_totals) and (mesh.loop_vertices.min() < 0
                                  or mesh.loop_vertices.max() >= len(mesh.V)):
        raise MeshFileError(f"{path}: a face uses a vertex index outside 0..{len(mesh.V) - 1}")
    return mesh


def _read_obj(path):
    verts, polys = [], []
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append(line.split()[1:4])
            elif line.startswith("f "):
                idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
                # 1-based, negative counts back from the vertices read so far.
                polys.append([i - 1 if i > 0 else len(verts) + i for i in idx])
    if any(len(v) < 3 for v in verts):
        raise MeshFileError(f"{path}: a vertex line has fewer than 3 coordinates")
    return Polygons.from_lists(np.array(verts, dtype=np.float64).reshape(-1, 3), polys)


def _tokens_without_comments(fh):
    for line in fh:
        line = line.split("#", 1)[0].strip()
        if line:
            yield line


def _read_off(path):
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        lines = _tokens_without_comments(fh)
        head = next(lines, "")
        if not head.upper().endswith("OFF"):
            raise MeshFileError(f"{path}: does not start with an OFF header")
        rest = head[head.upper().index("OFF") + 3:].split()
        counts = rest if rest else next(lines).split()
        nv, nf = int(counts[0]), int(counts[1])
        verts = np.array([next(lines).split()[:3] for _ in range(nv)], dtype=np.float64)
        polys = []
        for _ in range(nf):
            tok = next(lines).split()
            k = int(tok[0])
            polys.append([int(t) for t in tok[1:1 + k]])
    return Polygons.from_lists(verts.reshape(-1, 3), polys)


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def _read_ply(path):
    with open(path, "rb") as fh:
        if fh.readline().strip() != b"ply":
            raise MeshFileError(f"{path}: does not start with 'ply'")
        fmt, elements = None, []
        while True:
            line = fh.readline()
            if not line:
                raise MeshFileError(f"{path}: header has no end_header")
            tok = line.decode("ascii", "replace").split()
            if not tok:
                continue
            if tok[0] == "format":
                fmt = tok[1]
            elif tok[0] == "element":
                elements.append((tok[1], int(tok[2]), []))
            elif tok[0] == "property":
                elements[-1][2].append(tok[1:])
            elif tok[0] == "end_header":
                break
        if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
            raise MeshFileError(f"{path}: unknown PLY format {fmt!r}")
        V, polys = None, []
        if fmt == "ascii":
            words = fh.read().decode("ascii", "replace").split()
            pos = 0
            for name, count, props in elements:
                rows = []
                for _ in range(count):
                    row = []
                    for prop in props:
                        if prop[0] == "list":
                            k = int(words[pos]); pos += 1
                            row.append([int(float(w)) for w in words[pos:pos + k]]); pos += k
                        else:
                            row.append(float(words[pos])); pos += 1
                    rows.append(row)
                V, polys = _ply_element(name, props, rows, V, polys)
        else:
            end = "<" if fmt == "binary_little_endian" else ">"
            data = fh.read()
            pos = 0
            for name, count, props in elements:
                if all(p[0] != "list" for p in props):
                    dt = np.dtype([(p[1], end + _PLY_TYPES[p[0]]) for p in props])
                    arr = np.frombuffer(data, dtype=dt, count=count, offset=pos)
                    pos += dt.itemsize * count
                    rows = [[arr[p[1]][i] for p in props] for i in range(count)] \
                        if name != "vertex" else None
                    if name == "vertex":
                        V = np.stack([arr[a].astype(np.float64) for a in ("x", "y", "z")], 1)
                    continue
                rows = []
                for _ in range(count):
                    row = []
                    for prop in props:
                        if prop[0] == "list":
                            ct = np.dtype(end + _PLY_TYPES[prop[1]])
                            it = np.dtype(end + _PLY_TYPES[prop[2]])
                            k = int(np.frombuffer(data, ct, 1, pos)[0]); pos += ct.itemsize
                            row.append(np.frombuffer(data, it, k, pos).astype(np.int64).tolist())
                            pos += it.itemsize * k
                        else:
                            t = np.dtype(end + _PLY_TYPES[prop[0]])
                            row.append(float(np.frombuffer(data, t, 1, pos)[0])); pos += t.itemsize
                    rows.append(row)
                V, polys = _ply_element(name, props, rows, V, polys)
    if V is None:
        raise MeshFileError(f"{path}: has no vertex element")
    return Polygons.from_lists(V, polys)


def _ply_element(name, props, rows, V, polys):
    names = [p[-1] for p in props]
    if name == "vertex":
        cols = [names.index(a) for a in ("x", "y", "z")]
        V = np.array([[r[c] for c in cols] for r in rows], dtype=np.float64).reshape(-1, 3)
    elif name == "face":
        col = next(i for i, p in enumerate(props) if p[0] == "list")
        polys = [r[col] for r in rows]
    return V, polys


def _read_stl(path):
    with open(path, "rb") as fh:
        data = fh.read()
    n_binary = struct.unpack("<I", data[80:84])[0] if len(data) >= 84 else -1
    if len(data) == 84 + 50 * n_binary:
        rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
        corners = np.frombuffer(data, rec, n_binary, 84)["v"].reshape(-1, 3).astype(np.float64)
    else:
        text = data.decode("ascii", "replace").split()
        idx = [i for i, w in enumerate(text) if w == "vertex"]
        corners = np.array([text[i + 1:i + 4] for i in idx], dtype=np.float64).reshape(-1, 3)
    if len(corners) % 3:
        raise MeshFileError(f"{path}: facet corners do not come in threes")
    V, inverse = np.unique(corners, axis=0, return_inverse=True)
    return Polygons.from_triangles(V, inverse.reshape(-1, 3))


def write_mesh(path, V, polygons):
    """Write a mesh; the format follows the suffix.

    Parameters
    ----------
    path : str or os.PathLike
    V : (n, 3) float array
        Written in this order, so the output keeps the template's numbering.
    polygons : Polygons or (m, 3) int array
        Faces; a :class:`Polygons` gives its own polygons (its ``V`` is ignored).
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    V = np.asarray(V, dtype=np.float64)
    polys = polygons.polygon_list() if isinstance(polygons, Polygons) \
        else [list(f) for f in np.asarray(polygons)]
    if suffix == ".obj":
        with open(path, "w", encoding="utf-8") as fh:
            np.savetxt(fh, V, fmt="v %.9g %.9g %.9g")
            fh.writelines("f " + " ".join(str(int(i) + 1) for i in p) + "\n" for p in polys)
    elif suffix == ".off":
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(f"OFF\n{len(V)} {len(polys)} 0\n")
            np.savetxt(fh, V, fmt="%.9g %.9g %.9g")
            fh.writelines(f"{len(p)} " + " ".join(str(int(i)) for i in p) + "\n" for p in polys)
    elif suffix == ".ply":
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(f"ply\nformat ascii 1.0\nelement vertex {len(V)}\nproperty double x\n"
                     f"property double y\nproperty double z\nelement face {len(polys)}\n"
                     "property list uchar int vertex_indices\nend_header\n")
            np.savetxt(fh, V, fmt="%.9g %.9g %.9g")
            fh.writelines(f"{len(p)} " + " ".join(str(int(i)) for i in p) + "\n" for p in polys)
    elif suffix == ".stl":
        if isinstance(polygons, Polygons):
            F, _ = polygons.triangles()
        else:
            F, _ = Polygons.from_lists(V, polys).triangles()
        tri = V[F].astype("<f4")
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        rec = np.zeros(len(F), np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
        rec["n"], rec["v"] = normal, tri
        with open(path, "wb") as fh:
            fh.write(b"Deformation Morph STL".ljust(80, b" "))
            fh.write(struct.pack("<I", len(F)))
            fh.write(rec.tobytes())
    else:
        raise MeshFileError(f"{path}: cannot write format {suffix!r} "
                            f"(writable: {', '.join(SUFFIXES)})")
