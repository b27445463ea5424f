# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender tests load the extension the way Blender does: a local extensions
repository pointing at this checkout, then enable. One fixture, ``ext``,
is the registered package with every module imported: a test reaches them
as ``ext.services.rig``, ``ext.bridge.mesh`` (the copies Blender registered,
whose classes and errors are the ones the operators use)."""

import atexit
import os
import shutil
import tempfile

import pytest

_user_dir = tempfile.mkdtemp(prefix="dmorph-user-")
atexit.register(shutil.rmtree, _user_dir, ignore_errors=True)
# Before bpy is imported: keeps tests away from the user's own Blender config.
os.environ.setdefault("BLENDER_USER_RESOURCES", _user_dir)

import bpy  # noqa: E402

from deformation_morph.develop import enable_checkout  # noqa: E402
from deformation_morph.extension import import_all  # noqa: E402


@pytest.fixture(scope="session")
def ext():
    """The enabled extension's top-level module (``bl_ext.dev.deformation_morph``),
    every module of it imported."""
    return import_all(enable_checkout(cleanup=True))


@pytest.fixture(autouse=True)
def empty_scene(ext):
    """Every Blender test starts from an empty scene with the extension on."""
    bpy.ops.wm.read_homefile(use_empty=True)
    yield


@pytest.fixture
def window_manager(ext, monkeypatch):
    """The progress calls of the operators, recorded on their way to Blender's
    window manager (whose methods cannot be patched): ``.calls``."""
    from dmtest import RecordingWindowManager

    recording = RecordingWindowManager(bpy.context.window_manager)
    monkeypatch.setattr(ext.operators.base, "_window_manager", lambda context: recording)
    return recording
