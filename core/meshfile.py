# SPDX-License-Identifier: GPL-3.0-or-later
"""Reading and writing OBJ, PLY, OFF and STL meshes with numpy alone.

Vertex order is kept exactly as in the file (that order *is* the
correspondence between unified models), polygons are kept as polygons, and
every failure is a :class:`MeshFileError` naming the file, where in it (a
line, or a PLY element and record) and the problem: a truncated or damaged
file is refused, never read as a smaller mesh.

Coordinates are written so they read back bit for bit: ``%.17g`` in the
text formats (nine digits lose a millimetre a kilometre from the origin),
float64 in binary PLY. A mesh with NaN or infinite coordinates is never
written.

One module per format does the work (:mod:`core.meshformats`);
:class:`MeshFileError` (from :mod:`core.errors`) and :class:`Polygons` (from
:mod:`core.mesh`) are named here too, where callers have always found them.
"""

import os
import struct

import numpy as np

from .atomic import replacing
from .errors import MeshFileError
from .mesh import Polygons
from .meshformats import obj, off, ply, stl

__all__ = ["MeshFileError", "Polygons", "read_mesh", "write_mesh", "SUFFIXES"]

SUFFIXES = (".obj", ".ply", ".off", ".stl")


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

    Raises
    ------
    MeshFileError
        For every problem: missing file, unknown format, a truncated or
        damaged file (naming the line, or the PLY element and record), a
        face with fewer than 3 corners or an index out of range.
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in SUFFIXES:
        raise MeshFileError(f"{path}: unknown mesh format {suffix!r} "
                            f"(readable: {', '.join(SUFFIXES)})")
    if not os.path.isfile(path):
        raise MeshFileError(f"{path}: no such file")
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise MeshFileError(f"{path}: cannot be read: {exc.strerror or exc}") from exc
    try:
        mesh = _format(suffix).read(path, data)
    except MeshFileError:
        raise
    except MemoryError:
        raise MeshFileError(f"{path}: too large to read into memory") from None
    except (ValueError, IndexError, KeyError, TypeError, OverflowError, struct.error) as exc:
        # Every problem the readers know is reported above with its place;
        # this names the file for one they do not.
        raise MeshFileError(f"{path}: cannot be read as {suffix[1:].upper()} "
                            f"(unexpected {type(exc).__name__}: {exc})") from exc
    if len(mesh.V) == 0:
        raise MeshFileError(f"{path}: has no vertices")
    _require_polygons(path, mesh, len(mesh.V))
    return mesh


def _format(suffix):
    """The module of a format: ``read(path, data)`` and ``write(path, V, mesh, binary)``."""
    return {".obj": obj, ".off": off, ".ply": ply, ".stl": stl}[suffix]


def _require_polygons(path, mesh, n_vertices):
    """Every polygon has 3 or more corners, every index names a vertex."""
    short = np.flatnonzero(mesh.loop_totals < 3)
    if len(short):
        p = int(short[0])
        raise MeshFileError(f"{path}: face {p} has {int(mesh.loop_totals[p])} corners (a face "
                            f"needs at least 3); {len(short)} such face(s)")
    loops = mesh.corners_in_order()
    if len(loops) and (loops.min() < 0 or loops.max() >= n_vertices):
        bad = int(np.flatnonzero((loops < 0) | (loops >= n_vertices))[0])
        face = int(np.searchsorted(np.cumsum(mesh.loop_totals), bad, side="right"))
        raise MeshFileError(f"{path}: face {face} uses vertex index {int(loops[bad])}, outside "
                            f"0..{n_vertices - 1}")


def write_mesh(path, V, polygons, binary=False):
    """Write a mesh; the format follows the suffix.

    Nothing is written when the mesh cannot be: a non-finite coordinate, a
    face index out of range or a face with fewer than 3 corners is refused
    before the file is opened.

    Parameters
    ----------
    path : str or os.PathLike
    V : (n, 3) float array
        Written in this order, so the output keeps the template's numbering;
        as ``%.17g`` text (OBJ, OFF, ASCII PLY) or float64 (binary PLY), so
        it reads back bit for bit. STL stores float32.
    polygons : Polygons or (m, 3) int array
        Faces; a :class:`Polygons` gives its own polygons (its ``V`` is ignored).
    binary : bool
        Binary little-endian PLY (smaller, faster). OBJ and OFF are text
        formats and refuse it; STL is always written binary.

    Raises
    ------
    MeshFileError
        Naming the file and why it was not written.
    """
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in SUFFIXES:
        raise MeshFileError(f"{path}: cannot write format {suffix!r} "
                            f"(writable: {', '.join(SUFFIXES)})")
    if binary and suffix in (".obj", ".off"):
        raise MeshFileError(f"{path}: {suffix[1:].upper()} is a text format; write .ply for "
                            "a binary mesh")
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshFileError(f"{path}: not written: vertices must be an (n, 3) array, "
                            f"got shape {V.shape}")
    mesh = polygons if isinstance(polygons, Polygons) else Polygons.from_triangles(V, polygons)
    finite = np.isfinite(V).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise MeshFileError(f"{path}: not written: {len(bad)} vertices have NaN or infinite "
                            f"coordinates (first: {bad[:5].tolist()})")
    _require_polygons(path, mesh, len(V))
    with replacing(path) as temporary:
        _format(suffix).write(temporary, V, mesh, binary)


