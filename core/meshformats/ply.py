# SPDX-License-Identifier: GPL-3.0-or-later
"""Stanford PLY, ASCII and binary (either byte order): the header's elements
and properties, read element by element; written ASCII or binary little-endian."""

import re
import struct
from dataclasses import dataclass

import numpy as np

from ..errors import MeshFileError
from ..mesh import Polygons
from .text import Tokens, is_number, line_error, write_counted_faces, write_vertices

__all__ = ["read", "write"]


_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_PLY_FORMATS = ("ascii", "binary_little_endian", "binary_big_endian")


@dataclass
class _PlyProperty:
    name: str
    dtype: np.dtype                 # of the value, or of a list's items
    count_dtype: np.dtype = None    # a list's length; None for a scalar


@dataclass
class _PlyElement:
    name: str
    count: int
    line: int
    properties: list


def _ply_type(path, number, name, endian):
    if name not in _PLY_TYPES:
        raise line_error(path, number, f"unknown property type {name!r} "
                         f"(PLY types: {', '.join(sorted(set(_PLY_TYPES)))})")
    return np.dtype(endian + _PLY_TYPES[name])


def _ply_header(path, data):
    """Format, elements and the offset of the body."""
    if not data.startswith(b"ply"):
        raise line_error(path, 1, "does not start with 'ply'")
    end = re.search(rb"(^|\n)end_header[ \t]*\r?\n", data)
    if end is None:
        raise MeshFileError(f"{path}: the header has no end_header line")
    lines = data[:end.start()].decode("ascii", "replace").splitlines()
    if lines[0].strip() != "ply":
        raise line_error(path, 1, f"does not start with 'ply' (found {lines[0][:40]!r})")
    fmt, elements = None, []
    for number, line in enumerate(lines[1:], 2):
        tok = line.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        if tok[0] == "format":
            if len(tok) < 2 or tok[1] not in _PLY_FORMATS:
                raise line_error(path, number, f"unknown PLY format {line.strip()!r} "
                                 f"(known: {', '.join(_PLY_FORMATS)})")
            fmt = tok[1]
        elif tok[0] == "element":
            if len(tok) != 3 or not re.fullmatch(r"\d+", tok[2]):
                raise line_error(path, number, f"{line.strip()!r} is not 'element <name> <count>'")
            elements.append(_PlyElement(tok[1], int(tok[2]), number, []))
        elif tok[0] == "property":
            if not elements:
                raise line_error(path, number, "a property before any element")
            if fmt is None:
                raise line_error(path, number, "a property before the format line")
            endian = ">" if fmt == "binary_big_endian" else "<"
            if len(tok) == 5 and tok[1] == "list":
                count = _ply_type(path, number, tok[2], endian)
                if count.kind not in "iu":
                    raise line_error(path, number, f"a list length of type {tok[2]!r} (must be an "
                                     "integer type)")
                prop = _PlyProperty(tok[4], _ply_type(path, number, tok[3], endian), count)
            elif len(tok) == 3 and tok[1] != "list":
                prop = _PlyProperty(tok[2], _ply_type(path, number, tok[1], endian))
            else:
                raise line_error(path, number, f"{line.strip()!r} is not 'property <type> <name>' "
                                 "or 'property list <type> <type> <name>'")
            elements[-1].properties.append(prop)
        else:
            raise line_error(path, number, f"unknown header line {line.strip()[:40]!r}")
    if fmt is None:
        raise MeshFileError(f"{path}: the header has no format line")
    return fmt, elements, end.end()


def read(path, data):
    """The mesh in ``data``, the bytes of the file ``path`` (named in errors)."""
    fmt, elements, offset = _ply_header(path, data)
    if fmt == "ascii":
        body = _AsciiBody(path, data[offset:])
    else:
        body = _BinaryBody(path, data, offset)
    V = polygons = None
    for element in elements:
        values = body.element(element)
        if element.name == "vertex":
            missing = [a for a in "xyz" if a not in values or isinstance(values[a], tuple)]
            if missing:
                raise line_error(path, element.line, f"element 'vertex' has no scalar property "
                                 f"{missing[0]!r}")
            V = np.stack([values[a] for a in "xyz"], axis=1).astype(np.float64)
        elif element.name == "face":
            lists = [p for p in element.properties if p.count_dtype is not None]
            named = [p for p in lists if p.name in ("vertex_indices", "vertex_index")]
            if not lists and element.count:
                raise line_error(path, element.line,
                                 "element 'face' has no list of vertex indices")
            if lists:
                prop = (named or lists)[0]
                loops, totals = values[prop.name]
                polygons = (body.indices(element, loops, totals), totals)
    if V is None:
        raise MeshFileError(f"{path}: has no vertex element")
    if polygons is None:
        return Polygons.from_corners(V, np.zeros(0, np.int64), np.zeros(0, np.int64))
    loops, totals = polygons
    return Polygons.from_corners(V, loops, totals)


class _PlyBody:
    """An element reader: one block when every record has the same list
    lengths (a triangle or quad mesh), record by record otherwise.

    Subclasses say where values are (a value per word in ASCII, bytes in
    binary): ``size``, ``available``, ``count_reader``, ``block``, ``take``.
    """

    def __init__(self, path):
        self.path = path
        self.pos = 0

    def short(self, element, record):
        return MeshFileError(f"{self.path}: ends inside element '{element.name}' at record "
                             f"{record} (the header announces {element.count})")

    def bad_length(self, element, record, length):
        return MeshFileError(f"{self.path}: element '{element.name}' record {record}: "
                             f"list length {length} is not a count")

    def element(self, element):
        """{property name: (count,) array, or (flat items, lengths) for a list}."""
        props, count = element.properties, element.count
        if count == 0:
            return {p.name: (np.zeros(0, p.dtype), np.zeros(0, np.int64))
                    if p.count_dtype is not None else np.zeros(0, p.dtype) for p in props}
        lengths, offsets, at = [], [], self.pos
        for prop in props:
            offsets.append(at - self.pos)
            if prop.count_dtype is None:
                lengths.append(None)
                at += self.size(prop.dtype)
            else:
                if at + self.size(prop.count_dtype) > self.available:
                    raise self.short(element, 0)
                k = self.count_reader(prop)(at)
                if not (k >= 0 and k == int(k)):
                    raise self.bad_length(element, 0, k)
                k = int(k)
                lengths.append(k)
                at += self.size(prop.count_dtype) + k * self.size(prop.dtype)
        width = at - self.pos
        if self.pos + count * width <= self.available:
            out = {}
            for prop, k, offset in zip(props, lengths, offsets):
                if k is None:
                    out[prop.name] = self.block(offset, width, count, prop.dtype)[:, 0]
                    continue
                n = self.block(offset, width, count, prop.count_dtype)[:, 0]
                if np.any(n != k):
                    break
                items = self.block(offset + self.size(prop.count_dtype), width, count,
                                   prop.dtype, k)
                out[prop.name] = (items.ravel(), np.full(count, k, np.int64))
            else:
                self.pos += count * width
                return out
        elif all(k is None for k in lengths):
            raise self.short(element, (self.available - self.pos) // width)
        return self._records(element)

    def _records(self, element):
        """Record by record: a Python loop finds where each list starts (each
        record's position depends on the lengths before it); the values are
        then gathered in one go."""
        props = element.properties
        plan = [(j, self.size(p.dtype), self.size(p.count_dtype), self.count_reader(p))
                if p.count_dtype is not None else (j, self.size(p.dtype), 0, None)
                for j, p in enumerate(props)]
        starts = [[] for _ in props]
        lengths = [[] for _ in props]
        p, available = self.pos, self.available
        for record in range(element.count):
            for j, size, count_size, read in plan:
                if read is None:
                    starts[j].append(p)
                    p += size
                    continue
                if p + count_size > available:
                    raise self.short(element, record)
                k = read(p)
                if not (k >= 0 and k == int(k)):
                    raise self.bad_length(element, record, k)
                k = int(k)
                starts[j].append(p + count_size)
                lengths[j].append(k)
                p += count_size + k * size
            if p > available:
                raise self.short(element, record)
        self.pos = p
        out = {}
        for (j, size, _, read), prop in zip(plan, props):
            where = np.array(starts[j], dtype=np.int64)
            if read is None:
                out[prop.name] = self.take(where, prop.dtype)
                continue
            k = np.array(lengths[j], dtype=np.int64)
            within = np.arange(int(k.sum())) - np.repeat(np.cumsum(k) - k, k)
            out[prop.name] = (self.take(np.repeat(where, k) + within * size, prop.dtype), k)
        return out

    def indices(self, element, loops, totals):
        """Face corners as int64, refusing fractions (ASCII) and float types."""
        loops = np.asarray(loops)
        if loops.dtype.kind == "f":
            whole = np.isfinite(loops) & (loops == np.round(loops))
            if not whole.all():
                corner = int(np.flatnonzero(~whole)[0])
                face = int(np.searchsorted(np.cumsum(totals), corner, side="right"))
                raise MeshFileError(f"{self.path}: element '{element.name}' record {face}: "
                                    f"vertex index {loops[corner]!r} is not a whole number")
            if len(loops) and np.abs(loops).max() >= 2 ** 62:
                raise MeshFileError(f"{self.path}: element '{element.name}': a vertex index "
                                    "far beyond any mesh")
        return loops.astype(np.int64)


class _AsciiBody(_PlyBody):
    """An ASCII body: one value per word, all parsed to float64 up front."""

    def __init__(self, path, text):
        super().__init__(path)
        self.first_bad = None
        self.values = self.tokens = None
        if Tokens.plain(text):
            self.tokens = Tokens(text)
            self.values = self.tokens.numbers(np.arange(len(self.tokens.starts)), np.float64)
        if self.values is None:
            self.tokens = None
            words = text.split()
            try:
                self.values = np.array(words, dtype=np.float64)
            except ValueError:
                self.first_bad = next(i for i, w in enumerate(words) if not is_number(w))
                self.bad_word = words[self.first_bad].decode("ascii", "replace")
                self.values = np.array(words[:self.first_bad], dtype=np.float64)
        self.available = len(self.values)
        self._list = None

    def short(self, element, record):
        if self.first_bad is not None:
            return MeshFileError(f"{self.path}: element '{element.name}' record {record}: "
                                 f"{self.bad_word[:40]!r} is not a number")
        return super().short(element, record)

    @staticmethod
    def size(dtype):
        return 1

    def _records(self, element):
        return self._records_by_line(element) or super()._records(element)

    def _records_by_line(self, element):
        """Records of one list (and scalars) written a record per line, as
        every writer does: the lengths follow from the words per line, checked
        against the lengths in the file. None when that does not hold."""
        props, t = element.properties, self.tokens
        lists = [j for j, p in enumerate(props) if p.count_dtype is not None]
        if t is None or len(lists) != 1 or self.pos >= len(t.starts):
            return None
        j = lists[0]
        line = t.line[self.pos]
        content = np.flatnonzero(t.per_line > 0)
        at = np.searchsorted(content, line)
        lines = content[at:at + element.count]
        if t.first[line] != self.pos or len(lines) < element.count:
            return None
        width = t.per_line[lines]
        length = width - len(props)
        where = t.first[lines] + j
        if np.any(length < 0) or np.any(self.values[where] != length):
            return None
        out = {}
        for i, prop in enumerate(props):
            if i < j:
                out[prop.name] = self.values[t.first[lines] + i]
            elif i > j:
                out[prop.name] = self.values[where + length + (i - j)]
        within = np.arange(int(length.sum())) - np.repeat(np.cumsum(length) - length, length)
        out[props[j].name] = (self.values[np.repeat(where + 1, length) + within], length)
        self.pos = int(t.first[lines[-1]] + width[-1])
        return out

    def count_reader(self, prop):
        """position -> the list length stored there (a float, checked by the caller)."""
        if self._list is None:
            self._list = self.values.tolist()
        return self._list.__getitem__

    def block(self, offset, width, count, dtype, k=1):
        table = self.values[self.pos:self.pos + count * width].reshape(count, width)
        return table[:, offset:offset + k]

    def take(self, where, dtype):
        return self.values[where]


def _struct_format(dtype):
    """The struct format of one integer of a PLY dtype ('<u1' -> '<B')."""
    return ("<" if dtype.str[0] == "|" else dtype.str[0]) + \
        {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I"}[dtype.str[1:]]


class _BinaryBody(_PlyBody):
    """A binary body: values read in place, by strided views or gathers."""

    def __init__(self, path, data, offset):
        super().__init__(path)
        self.data, self.pos, self.available = data, offset, len(data)
        self.bytes = np.frombuffer(data, dtype=np.uint8)

    @staticmethod
    def size(dtype):
        return dtype.itemsize

    def count_reader(self, prop):
        """position -> the list length stored there."""
        if prop.count_dtype.str[1:] == "u1":
            return self.data.__getitem__
        unpack = struct.Struct(_struct_format(prop.count_dtype)).unpack_from
        data = self.data
        return lambda at: unpack(data, at)[0]

    def block(self, offset, width, count, dtype, k=1):
        """(count, k) values at ``offset`` in each of ``count`` records of ``width`` bytes."""
        return np.ndarray((count, k), dtype=dtype, buffer=self.data,
                          offset=self.pos + offset, strides=(width, dtype.itemsize))

    def take(self, where, dtype):
        gathered = self.bytes[where[:, None] + np.arange(dtype.itemsize)]
        return gathered.reshape(-1).view(dtype)


def write(path, V, mesh, binary=False):
    """Write ``V`` with the polygons of ``mesh``: ASCII, or binary little-endian."""
    corners, totals = mesh.corners_in_order(), np.asarray(mesh.loop_totals, dtype=np.int64)
    count = "uchar" if not len(totals) or totals.max() <= 255 else "uint"
    header = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\n"
              f"element vertex {len(V)}\nproperty double x\nproperty double y\n"
              f"property double z\nelement face {len(totals)}\n"
              f"property list {count} int vertex_indices\nend_header\n")
    if not binary:
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(header)
            write_vertices(fh, V)
            write_counted_faces(fh, corners, totals)
        return
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(V.astype("<f8").tobytes())
        fh.write(_binary_faces(corners, totals, np.dtype("u1" if count == "uchar" else "<u4")))


def _binary_faces(corners, totals, count_dtype):
    """Binary PLY face records (a length, then int32 indices), as bytes."""
    c = count_dtype.itemsize
    if len(totals) and np.all(totals == totals[0]):
        k = int(totals[0])
        records = np.empty(len(totals), np.dtype([("n", count_dtype), ("i", "<i4", (k,))]))
        records["n"], records["i"] = k, corners.reshape(-1, k)
        return records.tobytes()
    size = c + 4 * totals
    offsets = np.cumsum(size) - size
    out = np.empty(int(size.sum()), np.uint8)
    out[offsets[:, None] + np.arange(c)] = totals.astype(count_dtype).view(np.uint8).reshape(-1, c)
    first = np.cumsum(totals) - totals
    within = np.arange(len(corners)) - np.repeat(first, totals)
    at = np.repeat(offsets, totals) + c + 4 * within
    out[at[:, None] + np.arange(4)] = corners.astype("<i4").view(np.uint8).reshape(-1, 4)
    return out.tobytes()
