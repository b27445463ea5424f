# SPDX-License-Identifier: GPL-3.0-or-later
"""Transfer an animated source onto a target frame by frame, as a PC2 point
cache played by a Mesh Cache modifier: Transfer Animation.

The source is whatever moves it over the frame range (an armature, shape
keys, drivers, other deforming modifiers): each frame's evaluated vertices
are one pose, its base mesh (the Basis) the rest shape. The source's
modifiers must keep its vertex count and order (an Armature does; a
Subdivision Surface does not, and is refused). Every frame is read and
checked first, then :func:`services.transfer.run` solves them all in one
batch (the wrap and the factor once), and only then are the PC2 file and the
target's Mesh Cache modifier ("dmorph transfer", first in its stack) written:
a failed or cancelled run writes nothing. The file plays in any Blender,
with the extension installed or not.
"""

import os
from dataclasses import dataclass

import bpy
import numpy as np

from ..bridge import pointcache, shape_keys
from ..bridge.mesh import evaluated_vertices, read_mesh, space_of, triangles_in_space_of
from .correspond import BackgroundRun, CorrespondenceCancelled, Side
from .transfer import prepare as prepare_arrays
from .transfer import run as run_arrays
from .transfer_scene import TransferSceneError, check_objects, job_objects, marker_pairs

__all__ = ["MODIFIER_NAME", "AnimationTransfer", "prepare", "run", "BackgroundAnimation",
           "write", "CorrespondenceCancelled"]

MODIFIER_NAME = "dmorph transfer"


@dataclass
class AnimationTransfer:
    """A checked per-frame transfer.

    Attributes
    ----------
    job : services.transfer.TransferJob
        One pose a frame.
    source_name, target_name : str
    frames : (k,) int array
    path : str
        The PC2 file to write (absolute); ``modifier_path`` is what the
        modifier holds (``//`` kept relative to the .blend).
    warnings : list of str
    source_uid, target_uid : int or None
        The objects' identity (``session_uid``), as in
        :class:`services.transfer_scene.SceneTransfer`.
    """

    job: object
    source_name: str
    target_name: str
    frames: np.ndarray
    path: str
    modifier_path: str
    warnings: list
    source_uid: int = None
    target_uid: int = None


def _cache_path(path, target):
    if not path:
        raise TransferSceneError(f"'{target.name}': give the .pc2 file the animation goes to")
    if path.startswith("//") and not bpy.data.filepath:
        raise TransferSceneError(f"'{path}' is relative to the .blend, which is not saved yet: "
                                 "save it or give an absolute path")
    absolute = os.path.abspath(bpy.path.abspath(path))
    if not os.path.isdir(os.path.dirname(absolute)):
        raise TransferSceneError(f"'{path}': folder {os.path.dirname(absolute)} does not exist")
    return absolute


def prepare(source, target, frame_start, frame_end, path, options, markers_path=""):
    """Read the source at every frame of the range and check the transfer.

    Parameters
    ----------
    source, target : bpy.types.Object
    frame_start, frame_end : int
        Inclusive.
    path : str
        The .pc2 to write (``//`` relative to the saved .blend).
    options : services.transfer.TransferOptions
        ``keys`` and the mirror split do not apply.
    markers_path : str
        A pair file, or "" for the shared ``marker.*`` groups.

    Returns
    -------
    AnimationTransfer

    Raises
    ------
    InputError
        Naming the object: an empty range, a folder that does not exist,
        a source whose modifiers change its vertex count, NaNs in a frame,
        too few markers.
    """
    options.check()
    check_objects(source, target, keys_written=())    # a modifier plays the cache
    frame_start, frame_end = int(frame_start), int(frame_end)
    if frame_end < frame_start:
        raise TransferSceneError(f"'{source.name}': frame range {frame_start}..{frame_end} is "
                                 "empty")
    absolute = _cache_path(path, target)
    scene = bpy.context.scene
    frames = np.arange(frame_start, frame_end + 1)
    V_rest = shape_keys.read_rest(source)
    to_target, _ = space_of(source, target)
    was = scene.frame_current
    try:
        poses = []
        for frame in frames.tolist():
            V = evaluated_vertices(source, frame)
            if len(V) != len(V_rest):
                raise TransferSceneError(
                    f"'{source.name}': at frame {frame} it has {len(V)} vertices, its mesh "
                    f"{len(V_rest)}: a modifier changes its vertex count (apply or disable it)")
            poses.append(V)
    finally:
        scene.frame_set(was)
    poses = to_target(np.stack(poses))
    V_target = shape_keys.read_rest(target)
    warnings = []
    pairs, label = marker_pairs(source, target, V_rest, V_target, markers_path, warnings)
    job = prepare_arrays(Side(source.name, f"'{source.name}'", to_target(V_rest),
                              triangles_in_space_of(source, target, read_mesh(source).F)),
                         Side(target.name, f"'{target.name}'", V_target, read_mesh(target).F),
                         pairs, poses, [f"frame {f}" for f in frames.tolist()], options,
                         markers_label=label, warnings=warnings)
    return AnimationTransfer(job, source.name, target.name, frames, absolute, path,
                             job.warnings, source.session_uid, target.session_uid)


def run(animation, progress=None, cancel=None):
    """Solve every frame of an :class:`AnimationTransfer` (arrays only: safe in
    a thread; :func:`services.transfer.run`)."""
    return run_arrays(animation.job, progress, cancel)


class BackgroundAnimation(BackgroundRun):
    """:func:`run` in a thread (:class:`services.correspond.BackgroundRun`)."""

    work = staticmethod(run)


def write(animation, result):
    """Write the PC2 file and the target's Mesh Cache modifier that plays it.

    Returns
    -------
    dict
        ``path``, ``frames``, ``target`` (its name now), ``seconds``, ``warnings``.
    """
    target = job_objects(animation)[1]
    if target is None or target.type != 'MESH':
        raise TransferSceneError(f"the target '{animation.target_name}' is gone")
    if len(target.data.vertices) != len(animation.job.target.V):
        raise TransferSceneError(f"'{target.name}' changed its vertex count during the run: "
                                 "nothing written")
    pointcache.write_pc2(animation.path, result.vertices, start_frame=int(animation.frames[0]))
    pointcache.add_mesh_cache(target, animation.modifier_path, int(animation.frames[0]),
                              name=MODIFIER_NAME)
    target.data.update()
    return {"path": animation.path, "frames": len(animation.frames), "target": target.name,
            "seconds": float(result.report.get("run_seconds", 0.0)),
            "warnings": list(animation.warnings) + list(result.report.get("warnings", []))}
