# SPDX-License-Identifier: GPL-3.0-or-later
"""The package's one identity in Blender: the registered extension.

Blender registers the extension as ``bl_ext.<repository>.deformation_morph``;
``./dmorph`` and the tests import this checkout as ``deformation_morph``.
The two are separate copies of every module (their classes differ: an
error raised by one copy is not the other's), so Blender work goes to the
registered copy, once: the command line hands a verb that needs Blender to
the registered package's ``cli.main`` (``cli.py``), the Blender tests reach
every module through one fixture, the registered package with all its
modules imported (:func:`import_all`), and the scripts do as the tests do.

The bpy wheel from PyPI has no ``blender`` binary and no installed
extensions, so :func:`enable_checkout` enables the checkout the way Blender
does it from a local extensions repository: a repository folder holding a
link named after the extension id, then ``addon_utils.enable``; the module
is then ``bl_ext.dev.deformation_morph``. bpy is imported only inside it,
after ``BLENDER_USER_RESOURCES`` is set, so a run stays off the user's own
Blender configuration.
"""

import atexit
import importlib
import os
import pathlib
import shutil
import sys
import tempfile

__all__ = ["EXTENSION_ID", "REPO_MODULE", "MODULE", "CHECKOUT", "enable_checkout",
           "extension_module", "is_registered", "import_all"]

EXTENSION_ID = "deformation_morph"
REPO_MODULE = "dev"
MODULE = f"bl_ext.{REPO_MODULE}.{EXTENSION_ID}"
# The folder holding blender_manifest.toml (this file is extension.py in it).
CHECKOUT = pathlib.Path(__file__).resolve().parent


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


def extension_module(package, prefix="dmorph-"):
    """The enabled extension a caller inside the package should use.

    Parameters
    ----------
    package : str
        The caller's ``__package__`` (e.g. ``deformation_morph`` in the venv,
        ``bl_ext.user_default.deformation_morph`` in Blender).

    Returns
    -------
    module
        The caller's own top-level package when it is a registered extension
        (inside Blender, where ``--command dmorph`` runs it), else the
        checkout enabled by :func:`enable_checkout`.
    """
    if is_registered(package):
        import bpy

        if hasattr(bpy.types.Object, "dmorph"):
            return importlib.import_module(".".join(package.split(".")[:3]))
    return enable_checkout(prefix=prefix, cleanup=True)


def is_registered(package):
    """True when ``package`` (a ``__package__``) is inside a registered extension."""
    parts = package.split(".")
    return parts[0] == "bl_ext" and len(parts) >= 3


def import_all(module):
    """``module`` with every module of its package imported, so that
    ``module.services.rig`` or ``module.bridge.mesh`` reach them as attributes.

    Returns
    -------
    module
    """
    import pkgutil

    for info in pkgutil.walk_packages(module.__path__, module.__name__ + "."):
        importlib.import_module(info.name)
    return module
