# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender images to and from numpy: pixels of an image, of an image file
read by Blender's loader (PNG of any kind libpng writes, OpenEXR), and RGBA
pixels saved as a PNG.

Blender keeps pixel rows bottom first; :func:`image_pixels` hands them over
as Blender has them, :func:`read_image_file` turns them top first, as image
files and :mod:`core.png` have them.
"""

import os

import bpy
import numpy as np

from ..core.errors import InputError

__all__ = ["ImageError", "image_pixels", "read_image_file", "save_image", "save_png"]


class ImageError(InputError):
    """An image file Blender cannot read; the message names the file."""


def image_pixels(image):
    """RGBA pixels (h, w, 4) float32 of a Blender image, as stored, bottom row first."""
    w, h = (int(x) for x in image.size)
    channels = int(image.channels)
    buf = np.empty(w * h * channels, dtype=np.float32)
    image.pixels.foreach_get(buf)
    buf = buf.reshape(h, w, channels)
    if channels == 4:
        return buf
    out = np.ones((h, w, 4), dtype=np.float32)
    out[..., :min(channels, 3)] = buf[..., :3]
    if channels == 1:
        out[..., 1] = out[..., 2] = out[..., 0]
    return out


def read_image_file(path, data=True):
    """An image file read by Blender's own loader.

    Parameters
    ----------
    path : str
    data : bool
        Values as stored (no colour management): depths, normals, masks.

    Returns
    -------
    pixels : (h, w, c) float32 array
        Rows top first; integer formats scaled to [0, 1] (a 16-bit PNG holds
        ``value / 65535`` exactly: float32 carries 24 bits).
    is_float : bool
        Whether Blender keeps the image in floats: EXRs and 16-bit PNGs do,
        8-bit PNGs do not.
    """
    try:
        image = bpy.data.images.load(path, check_existing=False)
    except RuntimeError as exc:
        raise ImageError(f"{path}: Blender cannot read it ({exc})") from None
    try:
        if data:
            image.colorspace_settings.is_data = True
        width, height = (int(x) for x in image.size)
        channels = int(image.channels)
        if width == 0 or height == 0:
            raise ImageError(f"{path}: Blender cannot read it as an image")
        pixels = np.empty(width * height * channels, dtype=np.float32)
        image.pixels.foreach_get(pixels)
        is_float = bool(image.is_float)
    finally:
        bpy.data.images.remove(image)
    return pixels.reshape(height, width, channels)[::-1], is_float


def save_image(rgba, path, file_format='PNG', data=False):
    """Write pixels (h, w, 4), bottom row first, through Blender's image writer.

    Parameters
    ----------
    rgba : (h, w, 4) float array
    path : str
        Its folder is made when missing.
    file_format : {'PNG', 'OPEN_EXR'}
        PNG: 8-bit RGBA, values clipped to [0, 1]. OPEN_EXR: full 32-bit
        floats (half floats step by 2 mm at 4 m, too coarse for depths).
    data : bool
        Values as they are, no colour management (depths, masks).

    Returns
    -------
    str
        The absolute path written.
    """
    rgba = np.asarray(rgba, dtype=np.float32)
    exr = file_format == 'OPEN_EXR'
    if not exr:
        rgba = np.clip(rgba, 0.0, 1.0)
    h, w = rgba.shape[:2]
    path = os.path.abspath(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    image = bpy.data.images.new("dm_image_out", w, h, alpha=not exr, float_buffer=exr)
    try:
        if data:
            image.colorspace_settings.is_data = True
        if exr:
            image.use_half_precision = False
        image.pixels.foreach_set(np.ascontiguousarray(rgba).ravel())
        image.filepath_raw = path
        image.file_format = file_format
        image.save()
    finally:
        bpy.data.images.remove(image)
    return path


def save_png(rgba, path):
    """Write pixels (h, w, 4) in [0, 1], bottom row first, as an 8-bit RGBA PNG."""
    return save_image(rgba, path, 'PNG')
