# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender tests load the extension the way Blender does: a local extensions
repository pointing at this checkout, then enable."""

import atexit
import importlib
import os
import shutil
import sys
import tempfile

import pytest

from dmtest import REPO

EXTENSION_ID = "deformation_morph"
MODULE = f"bl_ext.dev.{EXTENSION_ID}"

_user_dir = tempfile.mkdtemp(prefix="dmorph-user-")
atexit.register(shutil.rmtree, _user_dir, ignore_errors=True)
# Before bpy is imported: keeps tests away from the user's own Blender config.
os.environ.setdefault("BLENDER_USER_RESOURCES", _user_dir)

import bpy  # noqa: E402
import addon_utils  # noqa: E402


def _enable():
    repo_dir = tempfile.mkdtemp(prefix="dmorph-repo-")
    atexit.register(shutil.rmtree, repo_dir, ignore_errors=True)
    os.symlink(REPO, os.path.join(repo_dir, EXTENSION_ID))
    bpy.context.preferences.extensions.repos.new(
        name="dev", module="dev", custom_directory=repo_dir)
    addon_utils.enable(MODULE, default_set=True, handle_error=None)
    return importlib.import_module(MODULE)


@pytest.fixture(scope="session")
def ext():
    """The enabled extension's top-level module (``bl_ext.dev.deformation_morph``)."""
    module = sys.modules.get(MODULE) or _enable()
    return module


@pytest.fixture(autouse=True)
def empty_scene(ext):
    """Every Blender test starts from an empty scene with the extension on."""
    bpy.ops.wm.read_homefile(use_empty=True)
    yield
