# SPDX-License-Identifier: GPL-3.0-or-later
"""OpenEXR files read as stored, in plain numpy: the header, and the pixels
of single-part scanline files compressed NONE, RLE, ZIPS or ZIP, in HALF,
FLOAT or UINT channels.

A depth frame must be read as the numbers in the file, not as an image
library's idea of its colours: Blender 5.0 saves a float image with its
default colour settings as sRGB-encoded values tagged
``colorInteropID = "srgb_rec709_display"``, and a loader told afterwards
that the image is data hands out those encoded numbers. :func:`read_exr`
gives the stored values and the header; :func:`depth_from_exr` picks the
depth channel and, for a colour channel under a colour tag, undoes the
tag's transfer function, giving back the linear values the writer was
given. Files this reader does not decode (PIZ, PXR24, B44, DWA; tiled,
multi-part or deep files) raise :class:`ExrUnsupported`, so the caller can
use another reader; damaged files raise :class:`ExrError`.

Layout (OpenEXR 2 file format): magic, version and flags, attributes
``name\\0type\\0size value`` up to an empty name, an offset table of one
``uint64`` per chunk, then chunks ``int32 y, int32 size, data``; a chunk
holds 1 (NONE, RLE, ZIPS) or 16 (ZIP) scanlines, each line its channels in
the header's (alphabetical) order, little-endian. RLE and ZIP store the
bytes split into even and odd halves and delta-coded before compressing
(a stored size equal to the raw size means the chunk is stored raw).
"""

import struct
import zlib
from dataclasses import dataclass

import numpy as np

from .errors import InputError

__all__ = ["ExrError", "ExrUnsupported", "ExrImage", "read_exr", "depth_from_exr",
           "srgb_to_linear", "COMPRESSIONS"]

MAGIC = 20000630
COMPRESSIONS = ("NONE", "RLE", "ZIPS", "ZIP", "PIZ", "PXR24", "B44", "B44A", "DWAA", "DWAB")
_LINES_PER_CHUNK = {"NONE": 1, "RLE": 1, "ZIPS": 1, "ZIP": 16}
_PIXEL_TYPES = {0: np.dtype("<u4"), 1: np.dtype("<f2"), 2: np.dtype("<f4")}
_TILED, _DEEP, _MULTIPART = 0x200, 0x800, 0x1000

# Depth channel names, most telling first: a Z or depth channel is never colour managed;
# V (Blender's single-value passes) neither; R and Y are colour channels a colour tag covers.
_DEPTH_NAMES = ("Z", "depth", "Depth", "distance", "V", "R", "Y")
_COLOUR_NAMES = ("R", "G", "B", "Y")


class ExrError(InputError):
    """An EXR file that is damaged or holds no depth; the message names the file."""


class ExrUnsupported(ExrError):
    """A valid EXR this reader does not decode (its compression, tiles, parts, deep data)."""


@dataclass
class ExrImage:
    """An EXR's stored values.

    Attributes
    ----------
    channels : dict of str -> (H, W) array
        Every channel, rows top first, in its stored type (float16,
        float32 or uint32), over the display window (0 outside the data
        window).
    header : dict of str -> object
        The attributes: strings as ``str``, ``compression`` as its name,
        boxes as ``(xmin, ymin, xmax, ymax)``, others as their raw bytes.
    """

    channels: dict
    header: dict

    @property
    def colour_tag(self):
        """The ``colorInteropID`` attribute (Blender 5.0 writes it), or None when untagged."""
        return self.header.get("colorInteropID")


def _cstring(data, pos, path):
    end = data.find(b"\0", pos)
    if end < 0:
        raise ExrError(f"{path}: the EXR header is cut short")
    return data[pos:end].decode("latin-1"), end + 1


def _channel_list(value, path):
    channels, pos = [], 0
    while pos < len(value) and value[pos] != 0:
        name, pos = _cstring(value, pos, path)
        if pos + 16 > len(value):
            raise ExrError(f"{path}: the EXR channel list is cut short")
        kind, _linear, xs, ys = struct.unpack_from("<iB3xii", value, pos)
        pos += 16
        if kind not in _PIXEL_TYPES:
            raise ExrError(f"{path}: channel '{name}' has an unknown pixel type {kind}")
        channels.append((name, _PIXEL_TYPES[kind], xs, ys))
    return channels


def _attribute(kind, value, path):
    if kind == "string":
        return value.decode("latin-1")
    if kind == "compression":
        code = value[0]
        return COMPRESSIONS[code] if code < len(COMPRESSIONS) else f"code {code}"
    if kind == "box2i":
        return struct.unpack("<4i", value)
    if kind == "chlist":
        return _channel_list(value, path)
    if kind == "lineOrder":
        return value[0]
    return value


def _header(data, path):
    if len(data) < 8 or struct.unpack_from("<i", data, 0)[0] != MAGIC:
        raise ExrError(f"{path}: not an OpenEXR file (no EXR magic number)")
    version = struct.unpack_from("<i", data, 4)[0]
    flags = version & ~0xFF
    if flags & (_MULTIPART | _DEEP):
        raise ExrUnsupported(f"{path}: a {'multi-part' if flags & _MULTIPART else 'deep'} EXR")
    header, pos = {}, 8
    while True:
        if pos >= len(data):
            raise ExrError(f"{path}: the EXR header is cut short")
        if data[pos] == 0:
            pos += 1
            break
        name, pos = _cstring(data, pos, path)
        kind, pos = _cstring(data, pos, path)
        if pos + 4 > len(data):
            raise ExrError(f"{path}: the EXR header is cut short")
        size = struct.unpack_from("<i", data, pos)[0]
        pos += 4
        if size < 0 or pos + size > len(data):
            raise ExrError(f"{path}: attribute '{name}' runs past the end of the file")
        header[name] = _attribute(kind, data[pos:pos + size], path)
        pos += size
    for needed in ("channels", "compression", "dataWindow", "displayWindow"):
        if needed not in header:
            raise ExrError(f"{path}: the EXR header has no '{needed}'")
    if flags & _TILED:
        raise ExrUnsupported(f"{path}: a tiled EXR")
    return header, pos


def _undo_predictor(raw):
    """RLE/ZIP byte reordering undone: delta decoding, then the two halves interleaved."""
    t = np.frombuffer(raw, dtype=np.uint8).astype(np.int64)
    if len(t) == 0:
        return b""
    t[1:] -= 128
    t = (np.cumsum(t) & 0xFF).astype(np.uint8)
    half = (len(t) + 1) // 2
    out = np.empty_like(t)
    out[0::2] = t[:half]
    out[1::2] = t[half:]
    return out.tobytes()


def _rle_decode(data, size, path):
    out = bytearray()
    pos = 0
    while pos < len(data):
        count = struct.unpack_from("b", data, pos)[0]
        pos += 1
        if count < 0:
            out += data[pos:pos - count]
            pos -= count
        else:
            if pos >= len(data):
                raise ExrError(f"{path}: an RLE chunk is cut short")
            out += data[pos:pos + 1] * (count + 1)
            pos += 1
    if len(out) != size:
        raise ExrError(f"{path}: an RLE chunk unpacks to {len(out)} bytes, not {size}")
    return bytes(out)


def _decompress(compression, data, size, path):
    if len(data) == size:
        return data  # OpenEXR stores a chunk raw when compressing would not make it smaller
    if compression == "NONE":
        raise ExrError(f"{path}: an uncompressed chunk holds {len(data)} bytes, not {size}")
    if compression == "RLE":
        return _undo_predictor(_rle_decode(data, size, path))
    try:
        raw = zlib.decompress(data)
    except zlib.error as exc:
        raise ExrError(f"{path}: a ZIP chunk is damaged ({exc})") from None
    if len(raw) != size:
        raise ExrError(f"{path}: a ZIP chunk unpacks to {len(raw)} bytes, not {size}")
    return _undo_predictor(raw)


def read_exr(path):
    """Every channel of a scanline EXR as stored (see :class:`ExrImage`).

    Raises
    ------
    ExrUnsupported
        Compressions other than NONE, RLE, ZIPS and ZIP; tiled, multi-part,
        deep or subsampled files.
    ExrError
        A damaged file.
    """
    with open(path, "rb") as fh:
        data = fh.read()
    header, pos = _header(data, path)
    compression = header["compression"]
    if compression not in _LINES_PER_CHUNK:
        raise ExrUnsupported(f"{path}: EXR compression {compression} is not read here")
    channels = header["channels"]
    if not channels:
        raise ExrError(f"{path}: the EXR has no channels")
    if any(xs != 1 or ys != 1 for _, _, xs, ys in channels):
        raise ExrUnsupported(f"{path}: an EXR with subsampled channels")
    x0, y0, x1, y1 = header["dataWindow"]
    dx0, dy0, dx1, dy1 = header["displayWindow"]
    width, height = x1 - x0 + 1, y1 - y0 + 1
    if width <= 0 or height <= 0 or dx1 < dx0 or dy1 < dy0:
        raise ExrError(f"{path}: the EXR's data window {header['dataWindow']} is empty")
    lines = _LINES_PER_CHUNK[compression]
    chunks = -(-height // lines)
    if pos + 8 * chunks > len(data):
        raise ExrError(f"{path}: the EXR's offset table is cut short")
    offsets = np.frombuffer(data, dtype="<u8", count=chunks, offset=pos)
    line_bytes = sum(dtype.itemsize for _, dtype, _, _ in channels) * width
    stored = {name: np.zeros((height, width), dtype=dtype) for name, dtype, _, _ in channels}
    filled = np.zeros(height, dtype=bool)
    for offset in offsets.tolist():
        if offset + 8 > len(data):
            raise ExrError(f"{path}: a chunk offset points past the end of the file")
        y, size = struct.unpack_from("<ii", data, offset)
        row = y - y0
        if not 0 <= row < height or size < 0 or offset + 8 + size > len(data):
            raise ExrError(f"{path}: a chunk (line {y}) lies outside the file or the image")
        n = min(lines, height - row)
        raw = _decompress(compression, data[offset + 8:offset + 8 + size], n * line_bytes, path)
        at = 0
        for k in range(n):
            for name, dtype, _, _ in channels:
                count = width * dtype.itemsize
                stored[name][row + k] = np.frombuffer(raw, dtype=dtype, count=width, offset=at)
                at += count
        filled[row:row + n] = True
    if not filled.all():
        raise ExrError(f"{path}: {int((~filled).sum())} scanlines are missing")
    out = {}
    for name, array in stored.items():
        full = np.zeros((dy1 - dy0 + 1, dx1 - dx0 + 1), dtype=array.dtype)
        # The data window placed in the display window; what lies outside either is dropped.
        r0, c0 = max(y0, dy0), max(x0, dx0)
        r1, c1 = min(y1, dy1), min(x1, dx1)
        if r0 <= r1 and c0 <= c1:
            full[r0 - dy0:r1 - dy0 + 1, c0 - dx0:c1 - dx0 + 1] = \
                array[r0 - y0:r1 - y0 + 1, c0 - x0:c1 - x0 + 1]
        out[name] = full
    return ExrImage(out, header)


def srgb_to_linear(v):
    """The extended sRGB decoding (IEC 61966-2-1, continued past 1 and mirrored below 0)."""
    v = np.asarray(v, dtype=np.float64)
    a = np.abs(v)
    lin = np.where(a <= 0.04045, a / 12.92, ((a + 0.055) / 1.055) ** 2.4)
    return np.sign(v) * lin


def _gamma(g):
    return lambda v: np.sign(v) * np.abs(np.asarray(v, dtype=np.float64)) ** g


# colorInteropID prefixes (the OpenColorIO interop IDs Blender 5.0 writes) -> decoding. The
# primaries (rec709, p3d65, ap1, ...) do not matter to a grey value: each keeps white white.
_TRANSFERS = {"lin_": None, "data": None, "srgb_": srgb_to_linear, "g22_": _gamma(2.2),
              "g24_": _gamma(2.4), "g26_": _gamma(2.6)}


def _channel_name(image, path):
    names = list(image.channels)
    for wanted in _DEPTH_NAMES:
        for name in names:
            if name == wanted or name.rsplit(".", 1)[-1] == wanted:
                return name
    raise ExrError(f"{path}: no depth channel among {', '.join(names)} "
                   f"(looked for {', '.join(_DEPTH_NAMES)})")


def depth_from_exr(image, path="EXR"):
    """The depth values an EXR holds, as the writer meant them.

    The channel is the first of Z, depth, distance, V, R, Y (also as the
    last part of a layer's name, ``ViewLayer.Depth.Z``). A colour channel
    (R, Y) under a colour tag that encodes (``srgb_*``, ``g22_*``, ...) is
    decoded with the tag's transfer function: Blender 5.0 writes a float
    image saved with its default colour settings that way, and the linear
    values are what was put in the image. Linear (``lin_*``), ``data`` and
    untagged files are taken as stored.

    Parameters
    ----------
    image : ExrImage
    path : str
        Names the file in messages.

    Returns
    -------
    depth : (H, W) float64 array
        As stored or decoded; non-finite values are kept for the caller to drop.
    channel : str
    decoded : str or None
        The colour tag undone, None when the values were taken as stored.

    Raises
    ------
    ExrError
        No depth channel, or a colour tag whose transfer function is unknown.
    """
    channel = _channel_name(image, path)
    depth = image.channels[channel].astype(np.float64)
    tag = image.colour_tag
    if tag is None or channel.rsplit(".", 1)[-1] not in _COLOUR_NAMES:
        return depth, channel, None
    for prefix, decode in _TRANSFERS.items():
        if tag.startswith(prefix):
            if decode is None:
                return depth, channel, None
            with np.errstate(invalid="ignore"):
                return decode(depth), channel, tag
    raise ExrError(f"{path}: colour tag colorInteropID = '{tag}' has a transfer function this "
                   "reader does not know; save the depth image as Non-Color (data)")
