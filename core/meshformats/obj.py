# SPDX-License-Identifier: GPL-3.0-or-later
"""Wavefront OBJ: ``v`` and ``f`` lines (``f 1/2/3`` takes the vertex index;
negative indices count back), ``\\`` continuations, ``#`` comments."""

import numpy as np

from ..mesh import Polygons
from .text import Tokens, floats, line_error, text_lines, write_records, write_vertices

__all__ = ["read", "write"]


def _joined_continuations(lines):
    """(line number, text) with OBJ's '\\' continuations joined onto their line."""
    pending, first = [], 0
    for number, line in enumerate(lines, 1):
        stripped = line.rstrip()
        if stripped.endswith("\\"):
            if not pending:
                first = number
            pending.append(stripped[:-1])
            continue
        if pending:
            pending.append(line)
            yield first, " ".join(pending)
            pending = []
        else:
            yield number, line
    if pending:
        yield first, " ".join(pending)


def read(path, data):
    """The mesh in ``data``, the bytes of the file ``path`` (named in errors)."""
    return read_fast(data) or read_lines(path, data)


def read_fast(data):
    """The mesh, or None when the file needs the line-by-line reader."""
    if b"\\" in data or not Tokens.plain(data):
        return None
    t = Tokens(data)
    if len(t.starts) == 0:
        return None
    lines = np.arange(len(t.line_starts))
    is_vertex, is_face = t.key(lines, b"v"), t.key(lines, b"f")
    # A 'v' or 'f' that is not at column 0, or a comment on such a line.
    indented = (t.per_line > 0) & (t.starts[np.minimum(t.first, len(t.starts) - 1)]
                                   != t.line_starts)
    if indented.any() or is_vertex.sum() + is_face.sum() == 0:
        return None
    hashes = np.flatnonzero(t.bytes == ord("#"))
    line_of_hash = np.searchsorted(t.line_starts, hashes, side="right") - 1
    if (is_vertex | is_face)[line_of_hash].any():
        return None
    vertex_lines, face_lines = np.flatnonzero(is_vertex), np.flatnonzero(is_face)
    if np.any(t.per_line[vertex_lines] < 4) or np.any(t.per_line[face_lines] < 4):
        return None
    kind = np.zeros(len(lines), dtype=np.int8)
    kind[vertex_lines], kind[face_lines] = 1, 2
    token_kind = kind[t.line]
    coordinates = np.flatnonzero((token_kind == 1) & (t.rank >= 1) & (t.rank <= 3))
    V = t.numbers(coordinates, np.float64)
    corner_tokens = np.flatnonzero((token_kind == 2) & (t.rank >= 1))
    # 'f 1/2/3': the vertex index is what comes before the first '/'.
    ends = t.ends[corner_tokens].copy()
    slashes = np.flatnonzero(t.bytes == ord("/"))
    if len(slashes):
        token = np.searchsorted(t.starts, slashes, side="right") - 1
        token, first = np.unique(token, return_index=True)
        at = np.searchsorted(corner_tokens, token)
        mine = (at < len(corner_tokens)) & (corner_tokens[np.minimum(
            at, len(corner_tokens) - 1)] == token)
        ends[at[mine]] = slashes[first[mine]]
        if np.any(ends <= t.starts[corner_tokens]):
            return None
    raw = t.numbers(corner_tokens, np.int64, ends)
    if V is None or raw is None:
        return None
    totals = t.per_line[face_lines] - 1
    # 1-based; negative counts back from the vertices read so far.
    so_far = np.repeat(np.searchsorted(vertex_lines, face_lines), totals)
    loops = np.where(raw > 0, raw - 1, so_far + raw)
    if np.any((raw == 0) | (loops < 0) | (loops >= len(vertex_lines))):
        return None
    return Polygons.from_corners(V.reshape(-1, 3), loops, totals)


def read_lines(path, data):
    """Line by line: the reference reader, which names the line of any problem."""
    lines = text_lines(data)
    numbered = _joined_continuations(lines) if b"\\" in data else enumerate(lines, 1)
    verts, vert_lines = [], []
    corners, totals, face_lines, seen = [], [], [], []
    for number, line in numbered:
        tok = line.split("#", 1)[0].split()
        if not tok:
            continue
        key = tok[0]
        if key == "v":
            if len(tok) < 4:
                raise line_error(path, number, f"a vertex needs 3 coordinates, {line.strip()!r} "
                                 f"has {len(tok) - 1}")
            verts.append(tok[1:4])
            vert_lines.append(number)
        elif key == "f":
            try:
                idx = [int(t.partition("/")[0]) for t in tok[1:]]
                if max(map(abs, idx), default=0) >= 2 ** 62:
                    raise ValueError
            except ValueError:
                raise line_error(path, number, f"{line.strip()!r} is not a face (vertex indices "
                                 "are whole numbers)") from None
            if len(idx) < 3:
                text = line.strip()
                raise line_error(path, number, f"a face needs at least 3 corners, {text!r} has "
                                 f"{len(idx)}")
            corners.extend(idx)
            totals.append(len(idx))
            face_lines.append(number)
            seen.append(len(verts))
    V = floats(path, verts, vert_lines, "vertex").reshape(-1, 3)
    raw = np.array(corners, dtype=np.int64)
    totals = np.array(totals, dtype=np.int64)
    # 1-based; negative counts back from the vertices read so far.
    so_far = np.repeat(np.array(seen, dtype=np.int64), totals)
    loops = np.where(raw > 0, raw - 1, so_far + raw)
    bad = (raw == 0) | (loops < 0) | (loops >= len(V))
    if bad.any():
        corner = int(np.flatnonzero(bad)[0])
        face = int(np.searchsorted(np.cumsum(totals), corner, side="right"))
        problem = "index 0 (OBJ counts vertices from 1)" if raw[corner] == 0 else \
            f"vertex {int(raw[corner])}, but the file has {len(V)} vertices" if raw[corner] > 0 \
            else f"vertex {int(raw[corner])}, only {int(so_far[corner])} vertices before it"
        raise line_error(path, face_lines[face], f"a face uses {problem}")
    return Polygons.from_corners(V, loops, totals)


def write(path, V, mesh, binary=False):
    """Write ``V`` with the polygons of ``mesh`` (text: ``binary`` is refused upstream)."""
    corners, totals = mesh.corners_in_order(), np.asarray(mesh.loop_totals, dtype=np.int64)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        write_vertices(fh, V, "v ")
        write_records(fh, lambda k: "f" + " %d" * k + "\n", totals, corners + 1)
