# SPDX-License-Identifier: GPL-3.0-or-later
"""Text mesh formats in bulk: tokens found and numbers parsed with numpy,
numbers written by one %-format per chunk, and line-numbered errors.

The fast readers of OBJ, OFF and ASCII PLY tokenise the whole file with
:class:`Tokens`; the line-by-line readers use :func:`line_error` and
:func:`floats` to name the line of a problem.
"""

import warnings

import numpy as np

from ..errors import MeshFileError

__all__ = ["Tokens", "line_error", "text_lines", "floats", "is_number", "write_records",
           "write_vertices", "write_counted_faces", "TEXT_CHUNK"]

# Records formatted per %-format call when writing: big enough that the C
# formatting dominates, small enough that the format string stays a few MB.
TEXT_CHUNK = 1 << 16


def line_error(path, number, message):
    """A MeshFileError naming the file and the line."""
    return MeshFileError(f"{path}: line {number}: {message}")


def text_lines(data):
    """The decoded lines of a text file (a byte-order mark dropped, bytes that are not
    UTF-8 replaced)."""
    return data.decode("utf-8-sig", "replace").splitlines()


def floats(path, rows, numbers, what):
    """rows (lists of number strings) -> float64 array; the first bad one named."""
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        for row, number in zip(rows, numbers):
            for word in row:
                try:
                    float(word)
                except ValueError:
                    raise line_error(path, number, f"{what}: {word!r} is not a number") from None
        raise


_WHITESPACE = np.zeros(256, dtype=bool)
_WHITESPACE[[9, 10, 13, 32]] = True


class Tokens:
    """Lines and whitespace-separated tokens of a plain ASCII text, found with
    numpy over the bytes, and number tokens parsed in one C call.

    The fast readers use it and answer ``None`` for anything unusual (a
    non-ASCII byte, a control character, a bad number, a count that does not
    match); the line-by-line readers then read the file and name the line
    of any problem. So the fast path only ever gives the mesh the
    line-by-line reader gives, or nothing.
    """

    def __init__(self, data):
        b = np.frombuffer(data, dtype=np.uint8)
        self.bytes = b
        newline = np.flatnonzero(b == 10)
        self.line_starts = np.r_[0, newline + 1]
        space = _WHITESPACE[b]
        boundary = np.diff(np.r_[True, space, True].view(np.int8))
        self.starts = np.flatnonzero(boundary == -1)   # first byte of each token
        self.ends = np.flatnonzero(boundary == 1)      # one past its last byte
        self.line = np.searchsorted(self.line_starts, self.starts, side="right") - 1
        n_lines = len(self.line_starts)
        self.per_line = np.bincount(self.line, minlength=n_lines)
        self.first = np.cumsum(self.per_line) - self.per_line  # first token of each line
        self.rank = np.arange(len(self.starts)) - self.first[self.line]

    @staticmethod
    def plain(data):
        """ASCII with no control character but tab and line ends, and no lone CR
        (which ``str.splitlines`` would take for a line end)."""
        if not data.isascii():
            return False
        b = np.frombuffer(data, dtype=np.uint8)
        control = (b < 32) & ~_WHITESPACE[b] | (b == 127)
        return not control.any() and data.count(b"\r") == data.count(b"\r\n")

    def key(self, lines, word):
        """Which of ``lines`` (line indices) start with the token ``word`` at column 0."""
        has = self.per_line[lines] > 0
        first = self.first[lines[has]]
        hit = np.zeros(len(lines), dtype=bool)
        w = np.frombuffer(word, dtype=np.uint8)
        ok = (self.ends[first] - self.starts[first] == len(w)) \
            & (self.starts[first] == self.line_starts[lines[has]])
        for i, c in enumerate(w):
            ok &= self.bytes[np.minimum(self.starts[first] + i, len(self.bytes) - 1)] == c
        hit[np.flatnonzero(has)[ok]] = True
        return hit

    def numbers(self, tokens, dtype, ends=None):
        """Tokens (indices) as numbers of ``dtype``, or None if one is not."""
        if len(tokens) == 0:
            return np.zeros(0, dtype)
        starts = self.starts[tokens]
        ends = self.ends[tokens] if ends is None else ends
        paint = np.zeros(len(self.bytes) + 1, dtype=np.int8)
        paint[starts] += 1
        paint[ends] -= 1
        keep = np.cumsum(paint[:-1], dtype=np.int8).astype(bool)
        text = np.where(keep, self.bytes, np.uint8(32)).tobytes()
        if b"(" in text:  # C reads 'nan(1)' as NaN, Python's float() refuses it
            return None
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)
            try:
                values = np.fromstring(text, dtype=dtype, sep=" ")
            except (ValueError, DeprecationWarning):
                return None
        return values if len(values) == len(tokens) else None


def write_records(fh, piece, totals, values):
    """Write records of ``totals[i]`` values each, formatted by ``piece(total)``.

    One %-format call per chunk of records, so C formats the numbers, not a
    Python loop per vertex or face.

    Parameters
    ----------
    piece : callable int -> str
        The %-format of one record of that many values, ending in a newline.
    totals : (r,) int array
    values : (sum(totals),) array
    """
    totals = np.asarray(totals, dtype=np.int64)
    ends = np.cumsum(totals)
    uniform = len(totals) and np.all(totals == totals[0])
    pieces = {int(k): piece(int(k)) for k in np.unique(totals)}
    for a in range(0, len(totals), TEXT_CHUNK):
        b = min(a + TEXT_CHUNK, len(totals))
        fmt = pieces[int(totals[0])] * (b - a) if uniform else \
            "".join(map(pieces.__getitem__, totals[a:b].tolist()))
        first = int(ends[a - 1]) if a else 0
        fh.write(fmt % tuple(values[first:int(ends[b - 1])].tolist()))


def write_vertices(fh, V, prefix=""):
    """Vertex lines ``prefix x y z`` with every digit (``%.17g`` reads back exactly)."""
    write_records(fh, lambda k: prefix + " ".join(["%.17g"] * k) + "\n",
                  np.full(len(V), 3), V.ravel())


def write_counted_faces(fh, corners, totals):
    """OFF and ASCII PLY faces: the corner count, then the indices."""
    write_records(fh, lambda k: f"{k}" + " %d" * k + "\n", totals, corners)


def is_number(word):
    """Whether Python's float() reads the word (str or bytes)."""
    try:
        float(word)
        return True
    except ValueError:
        return False
