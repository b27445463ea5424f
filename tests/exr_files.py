# SPDX-License-Identifier: GPL-3.0-or-later
"""A minimal OpenEXR writer of the tests' own: "another writer" than Blender
for the depth reader (scanline files, NONE, RLE, ZIPS or ZIP, HALF, FLOAT or
UINT channels, an optional colour tag), written from the file-format
specification, independent of ``core.exr``'s reading code."""

import struct
import zlib

import numpy as np

_CODES = {"NONE": 0, "RLE": 1, "ZIPS": 2, "ZIP": 3, "PIZ": 4}
_LINES = {"NONE": 1, "RLE": 1, "ZIPS": 1, "ZIP": 16, "PIZ": 32}
_TYPES = {np.dtype(np.uint32): 0, np.dtype(np.float16): 1, np.dtype(np.float32): 2}


def _attr(name, kind, value):
    return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value


def _predict(raw):
    """The RLE/ZIP byte preparation: halves split (even bytes first), then delta-coded."""
    b = np.frombuffer(raw, dtype=np.uint8)
    t = np.concatenate([b[0::2], b[1::2]]).astype(np.int64)
    d = t.copy()
    d[1:] = (t[1:] - t[:-1] + 128) & 0xFF
    return d.astype(np.uint8).tobytes()


def _rle(data):
    """OpenEXR's run-length code: a run of 3+ equal bytes as (count-1, byte), else literals."""
    out, i, n = bytearray(), 0, len(data)
    while i < n:
        j = i + 1
        while j < n and j - i < 128 and data[j] == data[i]:
            j += 1
        if j - i >= 3:
            out += struct.pack("b", j - i - 1) + data[i:i + 1]
            i = j
            continue
        j = i
        while j < n and j - i < 127 and not (j + 2 < n and data[j] == data[j + 1] == data[j + 2]):
            j += 1
        j = max(j, i + 1)
        out += struct.pack("b", -(j - i)) + data[i:j]
        i = j
    return bytes(out)


def write_exr(path, channels, compression="ZIP", colour_tag=None, window_offset=(0, 0),
              display=None):
    """Write channels (name -> (H, W) array of float16, float32 or uint32), rows top first.

    ``colour_tag`` becomes the ``colorInteropID`` string attribute (as Blender 5.0
    writes it); ``window_offset`` places the data window inside a ``display``
    (width, height) window. A chunk that does not shrink is stored raw, as the
    format allows. Returns ``path``."""
    names = sorted(channels)
    arrays = [np.ascontiguousarray(channels[n]) for n in names]
    h, w = arrays[0].shape
    x0, y0 = window_offset
    dw, dh = display or (w, h)
    chlist = b"".join(n.encode() + b"\0" + struct.pack("<iB3xii", _TYPES[a.dtype], 0, 1, 1)
                      for n, a in zip(names, arrays)) + b"\0"
    header = [_attr("channels", "chlist", chlist),
              _attr("compression", "compression", bytes([_CODES[compression]])),
              _attr("dataWindow", "box2i", struct.pack("<4i", x0, y0, x0 + w - 1, y0 + h - 1)),
              _attr("displayWindow", "box2i", struct.pack("<4i", 0, 0, dw - 1, dh - 1)),
              _attr("lineOrder", "lineOrder", b"\0"),
              _attr("pixelAspectRatio", "float", struct.pack("<f", 1.0)),
              _attr("screenWindowCenter", "v2f", struct.pack("<2f", 0, 0)),
              _attr("screenWindowWidth", "float", struct.pack("<f", 1.0))]
    if colour_tag is not None:
        header.append(_attr("colorInteropID", "string", colour_tag.encode()))
    head = struct.pack("<ii", 20000630, 2) + b"".join(header) + b"\0"
    lines = _LINES[compression]
    chunks = []
    for row in range(0, h, lines):
        raw = b"".join(a[r].astype(a.dtype.newbyteorder("<")).tobytes()
                       for r in range(row, min(row + lines, h)) for a in arrays)
        if compression == "RLE":
            packed = _rle(_predict(raw))
        elif compression in ("ZIP", "ZIPS"):
            packed = zlib.compress(_predict(raw), 6)
        else:
            packed = raw
        if len(packed) >= len(raw):
            packed = raw
        chunks.append(struct.pack("<ii", y0 + row, len(packed)) + packed)
    table_at = len(head)
    offsets, at = [], table_at + 8 * len(chunks)
    for c in chunks:
        offsets.append(at)
        at += len(c)
    with open(path, "wb") as fh:
        fh.write(head + struct.pack(f"<{len(offsets)}Q", *offsets) + b"".join(chunks))
    return path


def srgb_encode(v):
    """Linear -> extended sRGB (what Blender 5.0 stores for a plain float-image save)."""
    v = np.asarray(v, dtype=np.float64)
    a = np.abs(v)
    return np.sign(v) * np.where(a <= 0.0031308, 12.92 * a, 1.055 * a ** (1 / 2.4) - 0.055)
