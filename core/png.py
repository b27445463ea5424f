# SPDX-License-Identifier: GPL-3.0-or-later
"""PNG files to and from numpy arrays, with zlib and struct only.

The one PNG codec of the extension: the analysis charts are written with it
and the depth frames (16-bit greyscale, millimetres) are read and written
with it, in Blender's Python, the venv and any Python with numpy (Blender
ships no imaging library the command line could use). Inside Blender the
bridge reads depth frames through Blender's own image loader instead, which
is faster on frames that libpng wrote with row filters
(``benchmarks/bench_bridge.py``); this decoder is the one that works
everywhere.

Read: 8- or 16-bit greyscale, grey with alpha, RGB and RGBA, every row
filter, chunks checked against their CRC; no palettes, no interlacing.
Written: the same colour types, without row filters (the charts are flat
colour and the depth frames smooth, which deflate packs well as it is).
"""

import struct
import zlib

import numpy as np

from .atomic import open_replacing
from .errors import InputError

__all__ = ["PNG_SIGNATURE", "PngError", "read_png", "write_png"]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}        # colour type -> channels
_COLOUR_TYPE = {1: 0, 2: 4, 3: 2, 4: 6}     # channels -> colour type


class PngError(InputError):
    """A file that is not a PNG this codec reads, or an array it cannot write; names the file."""


def _chunks(data, path):
    if data[:8] != PNG_SIGNATURE:
        raise PngError(f"{path}: not a PNG file")
    pos = 8
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        crc = data[pos + 8 + length:pos + 12 + length]
        if len(body) != length or len(crc) != 4:
            raise PngError(f"{path}: truncated PNG chunk {kind!r}")
        if zlib.crc32(kind + body) & 0xFFFFFFFF != struct.unpack(">I", crc)[0]:
            raise PngError(f"{path}: PNG chunk {kind!r} has a bad CRC")
        yield kind, body
        pos += 12 + length
        if kind == b"IEND":
            return
    raise PngError(f"{path}: PNG ends without IEND")


def _unfilter(raw, height, stride, bpp, path):
    """Undo the PNG row filters (none, sub, up, average, Paeth) -> (height, stride) uint8."""
    rows = np.frombuffer(raw, dtype=np.uint8)
    if len(rows) != height * (stride + 1):
        raise PngError(f"{path}: image data has {len(rows)} bytes, "
                       f"expected {height * (stride + 1)}")
    rows = rows.reshape(height, stride + 1)
    kinds, rows = rows[:, 0], rows[:, 1:].astype(np.int32)
    out = np.zeros((height, stride), dtype=np.int32)
    previous = np.zeros(stride, dtype=np.int32)
    for r in range(height):
        kind, line = kinds[r], rows[r]
        if kind == 0:
            cur = line
        elif kind == 2:
            cur = (line + previous) & 0xFF
        elif kind == 1:
            # Sub is a running sum per interleaved byte lane.
            cur = np.cumsum(line.reshape(-1, bpp), axis=0).reshape(-1) & 0xFF
        elif kind in (3, 4):
            # Average and Paeth mix in the row above and the decoded byte to the left.
            cur = np.frombuffer(_unfilter_sequential(kind, line.astype(np.uint8).tobytes(),
                                                     previous.astype(np.uint8).tobytes(), bpp),
                                dtype=np.uint8).astype(np.int32)
        else:
            raise PngError(f"{path}: unknown PNG filter type {kind} in row {r}")
        out[r] = cur
        previous = cur
    return out.astype(np.uint8)


def _unfilter_sequential(kind, line, previous, bpp):
    """Average (3) and Paeth (4) rows on plain bytes: each byte needs the decoded one to its
    left, so this is a loop, on Python ints (numpy scalars are slower here)."""
    out = bytearray(line)
    n = len(out)
    if kind == 3:
        for i in range(bpp):
            out[i] = (out[i] + (previous[i] >> 1)) & 0xFF
        for i in range(bpp, n):
            out[i] = (out[i] + ((out[i - bpp] + previous[i]) >> 1)) & 0xFF
        return bytes(out)
    for i in range(bpp):  # Paeth with no left neighbour predicts from above
        out[i] = (out[i] + previous[i]) & 0xFF
    for i in range(bpp, n):
        a, b, c = out[i - bpp], previous[i], previous[i - bpp]
        p = a + b - c
        pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
        out[i] = (out[i] + (a if pa <= pb and pa <= pc else (b if pb <= pc else c))) & 0xFF
    return bytes(out)


def read_png(path):
    """Read a PNG file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    image : (h, w) array (greyscale) or (h, w, c) array (c = 2, 3 or 4)
        uint8 for 8-bit files, uint16 for 16-bit ones; rows top first.
    """
    with open(path, "rb") as fh:
        data = fh.read()
    header, idat = None, []
    for kind, body in _chunks(data, path):
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
    if header is None:
        raise PngError(f"{path}: PNG has no IHDR chunk")
    width, height, depth, colour, _compression, _filter, interlace = header
    if interlace:
        raise PngError(f"{path}: interlaced PNGs are not read here; save without interlacing")
    channels = _CHANNELS.get(colour)
    if channels is None or depth not in (8, 16):
        raise PngError(f"{path}: PNG colour type {colour} at {depth} bits is not read here "
                       "(8- or 16-bit greyscale, RGB or RGBA)")
    bpp = channels * depth // 8
    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error as exc:
        raise PngError(f"{path}: corrupt PNG image data ({exc})") from None
    pixels = _unfilter(raw, height, width * bpp, bpp, path)
    if depth == 16:
        pairs = pixels.reshape(height, width * channels, 2).astype(np.uint16)
        pixels = (pairs[..., 0] << 8) | pairs[..., 1]
    image = pixels.reshape(height, width, channels)
    return image[..., 0].copy() if channels == 1 else image


def write_png(path, image):
    """Write an image as a PNG file.

    Parameters
    ----------
    path : str or path-like
    image : (h, w) or (h, w, c) uint8 or uint16 array
        Greyscale, grey with alpha, RGB or RGBA (c = 2, 3, 4), rows top first;
        uint16 is written at 16 bits, anything else as 8-bit values.
    """
    image = np.asarray(image)
    if image.ndim == 2:
        image = image[..., None]
    if image.ndim != 3 or image.shape[2] not in _COLOUR_TYPE:
        raise PngError(f"{path}: a PNG needs an (h, w) or (h, w, 2|3|4) array, got shape "
                       f"{image.shape}")
    depth = 16 if image.dtype == np.uint16 else 8
    h, w, c = image.shape
    samples = image.astype(">u2" if depth == 16 else np.uint8).view(np.uint8)
    raw = np.zeros((h, 1 + w * c * depth // 8), dtype=np.uint8)
    raw[:, 1:] = samples.reshape(h, -1)

    def chunk(kind, body):
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))

    header = struct.pack(">IIBBBBB", w, h, depth, _COLOUR_TYPE[c], 0, 0, 0)
    with open_replacing(path, "wb") as fh:
        fh.write(PNG_SIGNATURE + chunk(b"IHDR", header)
                 + chunk(b"IDAT", zlib.compress(raw.tobytes(), 9 if depth == 8 else 6))
                 + chunk(b"IEND", b""))
