# SPDX-License-Identifier: GPL-3.0-or-later
"""core.exr reads EXR depth frames as stored: every compression it claims, half,
full float and uint channels, the depth channel picked by name, a colour tag's
encoding undone, and what it does not decode or cannot use refused by name."""

import struct

import numpy as np
import pytest

from deformation_morph.core import exr
from exr_files import srgb_encode, write_exr


def _depth(h=37, w=29, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.4, 6.0, size=(h, w))
    d[5:9, 3:20] = 0.0          # runs of equal bytes for RLE
    d[h // 2, :] = 2.5
    return d


@pytest.mark.parametrize("compression", ["NONE", "RLE", "ZIPS", "ZIP"])
@pytest.mark.parametrize("dtype", [np.float32, np.float16, np.uint32])
def test_every_compression_and_pixel_type_reads_back_bit_exact(tmp_path, compression, dtype):
    d = _depth()
    values = (d * 1000).astype(dtype) if dtype is np.uint32 else d.astype(dtype)
    rgb = {"R": values, "G": values[::-1].copy(), "B": (values * 0).astype(dtype)}
    path = write_exr(str(tmp_path / "f.exr"), rgb, compression)
    image = exr.read_exr(path)
    assert image.header["compression"] == compression
    for name, array in rgb.items():
        assert image.channels[name].dtype == array.dtype
        np.testing.assert_array_equal(image.channels[name], array)


def test_rle_and_zip_really_compress_here(tmp_path):
    """The round trips above go through the decoders, not the raw-chunk shortcut."""
    d = np.zeros((40, 64), np.float32)       # an empty frame but for a box
    d[10:20, 30:50] = 3.0
    raw = write_exr(str(tmp_path / "raw.exr"), {"Z": d}, "NONE")
    raw_size = (tmp_path / "raw.exr").stat().st_size
    for compression in ("RLE", "ZIPS", "ZIP"):
        path = write_exr(str(tmp_path / f"{compression}.exr"), {"Z": d}, compression)
        assert (tmp_path / f"{compression}.exr").stat().st_size < raw_size / 4
        np.testing.assert_array_equal(exr.read_exr(path).channels["Z"], d)
    assert exr.read_exr(raw).channels["Z"].shape == (40, 64)


@pytest.mark.parametrize("names, picked", [
    (["R", "G", "B", "A"], "R"), (["Z"], "Z"), (["R", "G", "B", "Z"], "Z"), (["Y"], "Y"),
    (["V"], "V"), (["ViewLayer.Depth.Z", "ViewLayer.Combined.R"], "ViewLayer.Depth.Z"),
    (["depth"], "depth")])
def test_the_depth_channel_is_picked_by_name(tmp_path, names, picked):
    d = _depth().astype(np.float32)
    path = write_exr(str(tmp_path / "f.exr"),
                     {n: d if n == picked else np.zeros_like(d) for n in names}, "ZIP")
    depth, channel, decoded = exr.depth_from_exr(exr.read_exr(path), path)
    assert channel == picked and decoded is None
    np.testing.assert_array_equal(depth, d)


@pytest.mark.parametrize("tag", [None, "data", "lin_rec709_scene", "lin_ap1_scene"])
def test_linear_data_and_untagged_values_are_taken_as_stored(tmp_path, tag):
    d = _depth().astype(np.float32)
    path = write_exr(str(tmp_path / "f.exr"), {"R": d, "G": d, "B": d}, "ZIP", tag)
    depth, _, decoded = exr.depth_from_exr(exr.read_exr(path))
    assert decoded is None
    np.testing.assert_array_equal(depth, d)


def test_an_srgb_tagged_colour_channel_is_decoded_to_the_linear_depth(tmp_path):
    d = _depth()
    stored = srgb_encode(d).astype(np.float32)
    path = write_exr(str(tmp_path / "f.exr"), {"R": stored, "G": stored, "B": stored}, "ZIP",
                     "srgb_rec709_display")
    depth, channel, decoded = exr.depth_from_exr(exr.read_exr(path), path)
    assert (channel, decoded) == ("R", "srgb_rec709_display")
    np.testing.assert_allclose(depth, d, rtol=2e-6, atol=1e-7)
    # The encoded values are far off: 3.15 m is stored as 1.65.
    assert float(srgb_encode(3.15)) == pytest.approx(1.65, abs=0.005)
    # A Z channel is never colour managed, even in a tagged file.
    path = write_exr(str(tmp_path / "z.exr"), {"Z": d.astype(np.float32)}, "ZIP",
                     "srgb_rec709_display")
    depth, _, decoded = exr.depth_from_exr(exr.read_exr(path))
    assert decoded is None
    np.testing.assert_array_equal(depth, d.astype(np.float32))


def test_the_data_window_lands_in_the_display_window(tmp_path):
    d = _depth(10, 12).astype(np.float32)
    path = write_exr(str(tmp_path / "f.exr"), {"Z": d}, "ZIPS", window_offset=(3, 5),
                     display=(20, 18))
    z = exr.read_exr(path).channels["Z"]
    assert z.shape == (18, 20)
    np.testing.assert_array_equal(z[5:15, 3:15], d)
    assert not z[:5].any() and not z[:, :3].any()


def test_what_is_not_decoded_here_is_unsupported_and_damage_is_an_error(tmp_path):
    d = _depth().astype(np.float32)
    path = write_exr(str(tmp_path / "piz.exr"), {"R": d}, "PIZ")  # chunks raw, marked PIZ
    with pytest.raises(exr.ExrUnsupported, match="piz.exr: EXR compression PIZ is not read"):
        exr.read_exr(path)
    good = write_exr(str(tmp_path / "good.exr"), {"R": d}, "ZIP")
    data = open(good, "rb").read()
    tiled = tmp_path / "tiled.exr"
    tiled.write_bytes(data[:4] + struct.pack("<i", 2 | 0x200) + data[8:])
    with pytest.raises(exr.ExrUnsupported, match="tiled.exr: a tiled EXR"):
        exr.read_exr(str(tiled))
    for name, blob, message in [("cut.exr", data[:len(data) - 40], "ZIP chunk|outside the file"),
                                ("head.exr", data[:30], "cut short|runs past the end"),
                                ("png.exr", b"\x89PNG\r\n\x1a\n" + data[8:], "not an OpenEXR")]:
        (tmp_path / name).write_bytes(blob)
        with pytest.raises(exr.ExrError, match=f"{name}: .*({message})"):
            exr.read_exr(str(tmp_path / name))
        with pytest.raises(exr.ExrError):
            exr.read_exr(str(tmp_path / name))
    path = write_exr(str(tmp_path / "rgb.exr"), {"A": d, "Q": d}, "ZIP")
    with pytest.raises(exr.ExrError, match="rgb.exr: no depth channel among A, Q"):
        exr.depth_from_exr(exr.read_exr(path), path)
    path = write_exr(str(tmp_path / "odd.exr"), {"R": d}, "ZIP", "pq_rec2020_display")
    with pytest.raises(exr.ExrError, match="odd.exr: colour tag .*pq_rec2020_display.*Non-Color"):
        exr.depth_from_exr(exr.read_exr(path), path)
