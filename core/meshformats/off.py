# SPDX-License-Identifier: GPL-3.0-or-later
"""Object File Format: OFF (and COFF, NOFF, STOFF) headers, counts, vertices, faces."""

import re

import numpy as np

from ..errors import MeshFileError
from ..mesh import Polygons
from .text import (Tokens, floats, line_error, text_lines, write_counted_faces,
                   write_vertices)

__all__ = ["read", "write"]


_OFF_HEADER = re.compile(r"(ST)?C?N?OFF", re.IGNORECASE)


def _numbered_content(lines):
    """(line number, text without '#' comments) of the lines that hold something."""
    for number, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].strip()
        if text:
            yield number, text


def read(path, data):
    """The mesh in ``data``, the bytes of the file ``path`` (named in errors)."""
    return read_fast(data) or read_lines(path, data)


def read_fast(data):
    """The mesh, or None when the file needs the line-by-line reader."""
    if b"#" in data or not Tokens.plain(data):
        return None
    t = Tokens(data)
    content = np.flatnonzero(t.per_line > 0)
    if len(content) < 2:
        return None
    head = t.first[content[0]]
    if not _OFF_HEADER.fullmatch(data[t.starts[head]:t.ends[head]].decode("ascii")):
        return None
    header_numbers = t.per_line[content[0]] > 1
    counts_line = content[0] if header_numbers else content[1]
    first = t.first[counts_line] + (1 if header_numbers else 0)
    last = t.first[counts_line] + t.per_line[counts_line]
    counts = t.numbers(np.arange(first, last), np.int64)
    if counts is None or len(counts) < 2 or counts[0] < 0 or counts[1] < 0:
        return None
    nv, nf = int(counts[0]), int(counts[1])
    body = content[np.searchsorted(content, counts_line) + 1:]
    if len(body) < nv + nf:
        return None
    vertex_lines, face_lines = body[:nv], body[nv:nv + nf]
    if np.any(t.per_line[vertex_lines] < 3):
        return None
    kind = np.zeros(len(t.line_starts), dtype=np.int8)
    kind[vertex_lines], kind[face_lines] = 1, 2
    token_kind = kind[t.line]
    V = t.numbers(np.flatnonzero((token_kind == 1) & (t.rank <= 2)), np.float64)
    values = t.numbers(np.flatnonzero(token_kind == 2), np.int64)
    if V is None or values is None:
        return None
    per_line = t.per_line[face_lines]
    totals = values[np.cumsum(per_line) - per_line]
    # A face with colours after its indices is left to the line-by-line reader.
    if np.any(totals != per_line - 1) or np.any(totals < 3):
        return None
    corners = np.delete(values, np.cumsum(per_line) - per_line)
    if len(corners) and (corners.min() < 0 or corners.max() >= nv):
        return None
    return Polygons.from_corners(V.reshape(-1, 3), corners, totals)


def read_lines(path, data):
    """Line by line: the reference reader, which names the line of any problem."""
    content = _numbered_content(text_lines(data))
    number, head = next(content, (1, ""))
    words = head.split()
    if not words or not _OFF_HEADER.fullmatch(words[0]):
        raise line_error(path, number, f"does not start with an OFF header (found {head[:40]!r}; "
                         "3-D OFF, COFF, NOFF or STOFF are read)")
    counts = words[1:]
    if not counts:
        number, text = next(content, (number, ""))
        counts = text.split()
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (IndexError, ValueError):
        raise line_error(path, number, f"expected the vertex and face counts, found "
                         f"{' '.join(counts)[:40]!r}") from None
    if nv < 0 or nf < 0:
        raise line_error(path, number, f"negative counts {nv} {nf}")

    def ended(vertices, faces):
        return MeshFileError(f"{path}: ends after line {number} with {vertices} vertices and "
                             f"{faces} faces, but its header announces {nv} and {nf}")

    rows, row_lines = [], []
    for _ in range(nv):
        number, text = next(content, (number, None))
        if text is None:
            raise ended(len(rows), 0)
        row = text.split()
        if len(row) < 3:
            raise line_error(path, number,
                             f"a vertex needs 3 coordinates, {text!r} has {len(row)}")
        rows.append(row[:3])
        row_lines.append(number)
    V = floats(path, rows, row_lines, "vertex").reshape(-1, 3)
    corners, totals = [], []
    for face in range(nf):
        number, text = next(content, (number, None))
        if text is None:
            raise ended(nv, face)
        row = text.split()
        try:
            k = int(row[0])
            idx = [int(t) for t in row[1:1 + k]]
        except ValueError:
            raise line_error(path, number, f"{text!r} is not a face (a corner count, then vertex "
                             "indices: whole numbers)") from None
        if k < 3:
            raise line_error(path, number, f"a face needs at least 3 corners, {text!r} has {k}")
        if len(idx) < k:
            raise line_error(path, number, f"the face announces {k} corners but lists {len(idx)}")
        if min(idx) < 0 or max(idx) >= nv:
            raise line_error(path, number, f"a face uses a vertex index outside 0..{nv - 1}")
        corners.extend(idx)
        totals.append(k)
    return Polygons.from_corners(V, corners, totals)


def write(path, V, mesh, binary=False):
    """Write ``V`` with the polygons of ``mesh`` (text: ``binary`` is refused upstream)."""
    corners, totals = mesh.corners_in_order(), np.asarray(mesh.loop_totals, dtype=np.int64)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(f"OFF\n{len(V)} {len(totals)} 0\n")
        write_vertices(fh, V)
        write_counted_faces(fh, corners, totals)
