# SPDX-License-Identifier: GPL-3.0-or-later
"""core.png: the one PNG codec (charts, depth frames) round-trips and reads
every row filter a reference encoder writes."""

import struct
import zlib

import numpy as np
import pytest

from deformation_morph.core import png


def _png_with_filters(image, filters):
    """A 16-bit greyscale PNG whose rows use the given filter types (reference encoder)."""
    h, w = image.shape
    raw = image.astype(">u2").view(np.uint8).reshape(h, 2 * w).astype(np.int64)
    bpp = 2
    out = bytearray()
    prev = np.zeros(2 * w, dtype=np.int64)
    for r in range(h):
        kind = filters[r % len(filters)]
        line = raw[r]
        enc = np.empty_like(line)
        for i in range(2 * w):
            left = line[i - bpp] if i >= bpp else 0
            up = prev[i]
            ul = prev[i - bpp] if i >= bpp else 0
            if kind == 0:
                pred = 0
            elif kind == 1:
                pred = left
            elif kind == 2:
                pred = up
            elif kind == 3:
                pred = (left + up) // 2
            else:
                p = left + up - ul
                pa, pb, pc = abs(p - left), abs(p - up), abs(p - ul)
                pred = left if pa <= pb and pa <= pc else (up if pb <= pc else ul)
            enc[i] = (line[i] - pred) & 0xFF
        out.append(kind)
        out.extend(enc.astype(np.uint8).tobytes())
        prev = line

    def chunk(kind, body):
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body)))

    # Two IDAT chunks: the decoder must join them.
    data = zlib.compress(bytes(out))
    return (png.PNG_SIGNATURE + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0))
            + chunk(b"IDAT", data[:7]) + chunk(b"IDAT", data[7:]) + chunk(b"IEND", b""))


def test_16_bit_grey_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    image = rng.integers(0, 65536, size=(13, 17)).astype(np.uint16)
    image[0, 0], image[-1, -1] = 0, 65535
    path = tmp_path / "d.png"
    png.write_png(path, image)
    back = png.read_png(path)
    assert back.dtype == np.uint16
    np.testing.assert_array_equal(back, image)


@pytest.mark.parametrize("filters", [(0,), (1,), (2,), (3,), (4,), (0, 1, 2, 3, 4)])
def test_decoder_undoes_every_row_filter(tmp_path, filters):
    rng = np.random.default_rng(1)
    # Smooth depths plus noise: realistic bytes for the predictors.
    v, u = np.mgrid[0:9, 0:11]
    image = (1500 + 40 * u + 25 * v + rng.integers(0, 300, size=u.shape)).astype(np.uint16)
    path = tmp_path / "f.png"
    path.write_bytes(_png_with_filters(image, filters))
    np.testing.assert_array_equal(png.read_png(path), image)


def test_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png at all")
    with pytest.raises(png.PngError, match="bad.png: not a PNG"):
        png.read_png(bad)
    good = tmp_path / "good.png"
    png.write_png(good, np.zeros((2, 3), np.uint8))
    data = bytearray(good.read_bytes())
    data[-20] ^= 0xFF  # a byte of the image data: its chunk's CRC no longer matches
    bad.write_bytes(bytes(data))
    with pytest.raises(png.PngError, match="bad.png: PNG chunk b'IDAT' has a bad CRC"):
        png.read_png(bad)
    with pytest.raises(png.PngError, match="needs an"):
        png.write_png(tmp_path / "x.png", np.zeros((2, 3, 5), np.uint8))


@pytest.mark.parametrize("channels", [3, 4])
def test_8_bit_colour_round_trip(tmp_path, channels):
    pixels = np.random.default_rng(1).integers(0, 256, (13, 17, channels), dtype=np.uint8)
    png.write_png(tmp_path / "r.png", pixels)
    assert np.array_equal(png.read_png(tmp_path / "r.png"), pixels)
