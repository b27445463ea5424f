# SPDX-License-Identifier: GPL-3.0-or-later
"""Point caches: PC2 files and the Mesh Cache modifier that plays them.

The PC2 format (Maya/3ds Max "Point Cache 2", read by Blender's Mesh Cache
modifier), little-endian:

=========  =======  ==========================================
offset     type     field
=========  =======  ==========================================
0          char[12] ``b"POINTCACHE2\\0"``
12         int32    version, 1
16         int32    number of points n
20         float32  start frame
24         float32  sample rate (frames between samples)
28         int32    number of samples k
32         float32  k * n * 3 positions, sample after sample
=========  =======  ==========================================

The modifier in FRAME time mode plays sample ``scene frame - frame_start``
(it ignores the file's own start frame there), so :func:`add_mesh_cache`
sets ``frame_start`` to the bake's first frame. Only numpy and ``bpy`` data
access; nothing of the extension is needed to play the result.
"""

import os
import struct

import numpy as np

from ..core.atomic import open_replacing
from ..core.errors import InputError

__all__ = ["PC2_MAGIC", "PointCacheError", "write_pc2", "read_pc2", "add_mesh_cache",
           "MODIFIER_NAME"]

PC2_MAGIC = b"POINTCACHE2\0"
_HEADER = struct.Struct("<12siiffi")
MODIFIER_NAME = "dmorph bake"


class PointCacheError(InputError):
    """A PC2 file that cannot be written or read; the message names the file."""


def write_pc2(path, positions, start_frame=1.0, sample_rate=1.0):
    """Write a PC2 file.

    Parameters
    ----------
    path : str
    positions : (k, n, 3) float array
        Vertex positions of k samples (stored as float32).
    start_frame : float
    sample_rate : float
        Frames between two samples (1: one sample a frame).

    Returns
    -------
    str
        ``path``.
    """
    P = np.asarray(positions)
    if P.ndim != 3 or P.shape[2] != 3 or P.shape[0] == 0 or P.shape[1] == 0:
        raise PointCacheError(f"{path}: positions must be a (samples, points, 3) array with "
                              f"at least one of each, got shape {P.shape}")
    if not np.isfinite(P).all():
        raise PointCacheError(f"{path}: positions hold NaN or infinite values")
    if not sample_rate > 0:
        raise PointCacheError(f"{path}: the sample rate must be positive, got {sample_rate}")
    k, n, _ = P.shape
    header = _HEADER.pack(PC2_MAGIC, 1, n, float(start_frame), float(sample_rate), k)
    with open_replacing(path, "wb") as fh:
        fh.write(header)
        fh.write(np.ascontiguousarray(P, dtype="<f4").tobytes())
    return path


def read_pc2(path):
    """Read a PC2 file.

    Returns
    -------
    positions : (k, n, 3) float32 array
    start_frame : float
    sample_rate : float
    """
    if not os.path.isfile(path):
        raise PointCacheError(f"{path}: no such file")
    with open(path, "rb") as fh:
        head = fh.read(_HEADER.size)
        if len(head) < _HEADER.size:
            raise PointCacheError(f"{path}: too short for a PC2 header")
        magic, version, n, start, rate, k = _HEADER.unpack(head)
        if magic != PC2_MAGIC:
            raise PointCacheError(f"{path}: not a PC2 file (no POINTCACHE2 header)")
        if version != 1 or n < 0 or k < 0:
            raise PointCacheError(f"{path}: unsupported PC2 header (version {version}, "
                                  f"{n} points, {k} samples)")
        data = np.frombuffer(fh.read(), dtype="<f4")
    if data.size != k * n * 3:
        raise PointCacheError(f"{path}: holds {data.size} floats, the header announces "
                              f"{k} samples of {n} points ({k * n * 3})")
    return data.reshape(k, n, 3).astype(np.float32), float(start), float(rate)


def add_mesh_cache(ob, path, frame_start, name=MODIFIER_NAME):
    """Add (or reset) a Mesh Cache modifier on ``ob`` playing a PC2 file,
    first in the stack, overwriting the positions, one sample a frame.

    Parameters
    ----------
    ob : bpy.types.Object
        A mesh object whose vertex count is the cache's.
    path : str
        The PC2 file (a ``//`` path is relative to the .blend).
    frame_start : int
        The scene frame of the first sample.

    Returns
    -------
    bpy.types.MeshCacheModifier
    """
    mod = ob.modifiers.get(name)
    if mod is None or mod.type != 'MESH_CACHE':
        mod = ob.modifiers.new(name, 'MESH_CACHE')
    mod.cache_format = 'PC2'
    mod.filepath = path
    mod.time_mode = 'FRAME'
    mod.play_mode = 'SCENE'
    mod.frame_start = float(frame_start)
    mod.frame_scale = 1.0
    mod.deform_mode = 'OVERWRITE'
    mod.interpolation = 'NONE'
    mod.forward_axis, mod.up_axis = 'POS_Y', 'POS_Z'  # Blender's own axes: no conversion
    mod.factor = 1.0
    index = list(ob.modifiers).index(mod)
    if index != 0:
        # The cache holds the whole base shape: it must come before any other modifier.
        ob.modifiers.move(index, 0)
    return mod
