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

A checkout (not installed, not registered) is enabled by the development
helper :mod:`develop`, which is not shipped: it adds a repository to
Blender's preferences and links the checkout into it.
"""

import importlib

__all__ = ["EXTENSION_ID", "extension_module", "is_registered", "import_all"]

EXTENSION_ID = "deformation_morph"


def extension_module(package, prefix="dmorph-"):
    """The enabled extension a caller inside the package should use.

    Parameters
    ----------
    package : str
        The caller's ``__package__`` (e.g. ``deformation_morph`` in the venv,
        ``bl_ext.user_default.deformation_morph`` in Blender).
    prefix : str
        Start of the temporary folders when a checkout is enabled.

    Returns
    -------
    module
        The caller's own top-level package when it is a registered extension
        (inside Blender, where ``--command dmorph`` runs it), else the
        checkout enabled by :func:`develop.enable_checkout`.

    Raises
    ------
    RuntimeError
        ``package`` is an installed extension that is not enabled.
    """
    if is_registered(package):
        import bpy

        top = ".".join(package.split(".")[:3])
        if not hasattr(bpy.types.Object, "dmorph"):
            raise RuntimeError(f"the extension {top} is installed but not enabled: enable "
                               "Deformation Morph in Preferences > Add-ons")
        return importlib.import_module(top)
    # Only a checkout gets here (an installed copy is always bl_ext.*), and
    # only a checkout has the development helper.
    from .develop import enable_checkout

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
