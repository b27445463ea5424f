# SPDX-License-Identifier: GPL-3.0-or-later
""".blend files for the verbs that work on one: open it (checked first, so a
wrong file is a clear error, not Blender's), pick its scene, save a result
without backup files."""

import os

import bpy

from ..core import atomic
from ..core.errors import InputError
from . import outputs

__all__ = ["open_blend", "pick_scene", "check_output", "save_blend"]

# Plain, gzip'd (before 3.0) or zstd-compressed (3.0 and later) .blend files.
_MAGIC = (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd")


def open_blend(path):
    """Open ``path`` in this Blender, replacing the current file."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    with open(path, "rb") as fh:
        head = fh.read(7)
    if not any(head.startswith(magic) for magic in _MAGIC):
        raise InputError(f"{path}: is not a .blend file")
    try:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False)
    except RuntimeError as error:
        raise InputError(f"{path}: Blender cannot open it: {str(error).strip()}") from None


def pick_scene(path, name=None):
    """The scene called ``name`` of the open file ``path``, else its active scene."""
    if name is None:
        return bpy.context.scene
    scene = bpy.data.scenes.get(name)
    if scene is None:
        raise InputError(f"{path}: has no scene {name!r} "
                         f"(scenes: {', '.join(s.name for s in bpy.data.scenes)})")
    return scene


def check_output(path, what="--out", folder_made=False):
    """Refuse, before any work, an output that is not a .blend or cannot be
    written; with ``folder_made`` a missing folder is fine (:func:`save_blend`
    makes it)."""
    if folder_made and not os.path.isdir(os.path.dirname(os.path.abspath(path))):
        outputs.check_output(path, what, (".blend",), folder=False)
    else:
        outputs.check_output(path, what, (".blend",))


def save_blend(path, stage=None):
    """Save the open file as ``path`` without a .blend1 backup.

    Saved under a temporary name beside ``path`` and renamed into place
    (:mod:`core.atomic`), so a reader never finds half a file.

    Parameters
    ----------
    path : str
    stage : core.atomic.Stage, optional
        Save to its temporary for ``path``, replaced last when the stage is
        committed (after the files the .blend refers to, a point cache);
        without one the file is in place on return.

    Returns
    -------
    str
        ``path``, absolute.
    """
    path = os.path.abspath(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    bpy.context.preferences.filepaths.save_version = 0
    if stage is None:
        with atomic.staged() as own:
            _save_as(own.path(path, last=True), path)
    else:
        _save_as(stage.path(path, last=True), path)
    return path


def _save_as(temporary, path):
    try:
        bpy.ops.wm.save_as_mainfile(filepath=temporary, check_existing=False)
    except RuntimeError as error:
        raise atomic.OutputError(f"{path}: Blender cannot save it: {str(error).strip()}") \
            from None
