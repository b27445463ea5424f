# SPDX-License-Identifier: GPL-3.0-or-later
"""Development only, never shipped (``blender_manifest.toml`` [build] and
``scripts/build_extension.py`` keep it out of the zips): enable this
checkout as an extension in a Python that has ``bpy``.

The bpy wheel from PyPI has no ``blender`` binary and no installed
extensions, so :func:`enable_checkout` enables the checkout the way Blender
does it from a local extensions repository: a repository folder holding a
link named after the extension id, added to the preferences, then
``addon_utils.enable``; the module is then ``bl_ext.dev.deformation_morph``.
bpy is imported only inside it, after ``BLENDER_USER_RESOURCES`` is set, so a
run stays off the user's own Blender configuration. ``./dmorph`` (through
:func:`extension.extension_module`), the Blender tests, the benchmarks and
the demo use it; an installed extension never does.
"""

import atexit
import importlib
import os
import pathlib
import shutil
import sys
import tempfile
import tomllib

__all__ = ["REPO_MODULE", "MODULE", "CHECKOUT", "enable_checkout"]

# The folder holding blender_manifest.toml (this file is develop.py in it).
CHECKOUT = pathlib.Path(__file__).resolve().parent
# Blender names the module after the manifest's id, so the link does too.
EXTENSION_ID = tomllib.loads((CHECKOUT / "blender_manifest.toml").read_text(encoding="utf-8"))["id"]
REPO_MODULE = "dev"
MODULE = f"bl_ext.{REPO_MODULE}.{EXTENSION_ID}"


def enable_checkout(prefix="dmorph-", cleanup=False):
    """Enable the checkout as ``bl_ext.dev.deformation_morph`` in a throwaway
    user folder, as Blender would from a local extensions repository.

    Parameters
    ----------
    prefix : str
        Start of the names of the temporary user and repository folders.
    cleanup : bool
        Remove both folders when the process exits.

    Returns
    -------
    module
        The enabled extension's top-level module. When it is already enabled
        in this process, that module, and nothing is changed.

    Raises
    ------
    RuntimeError
        The extension could not be enabled.
    """
    if MODULE in sys.modules:
        return sys.modules[MODULE]
    # Must be set before bpy is imported: keeps the run off the user's config.
    if "bpy" not in sys.modules:
        user_dir = tempfile.mkdtemp(prefix=f"{prefix}user-")
        os.environ["BLENDER_USER_RESOURCES"] = user_dir
        if cleanup:
            atexit.register(shutil.rmtree, user_dir, ignore_errors=True)
    import bpy
    import addon_utils

    repo_dir = tempfile.mkdtemp(prefix=f"{prefix}repo-")
    if cleanup:
        atexit.register(shutil.rmtree, repo_dir, ignore_errors=True)
    os.symlink(CHECKOUT, os.path.join(repo_dir, EXTENSION_ID))
    bpy.context.preferences.extensions.repos.new(name=REPO_MODULE, module=REPO_MODULE,
                                                 custom_directory=repo_dir)
    addon_utils.enable(MODULE, default_set=True, handle_error=None)
    if MODULE not in sys.modules:
        raise RuntimeError(f"could not enable the extension {MODULE} from {CHECKOUT}")
    return importlib.import_module(MODULE)
