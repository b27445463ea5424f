# SPDX-License-Identifier: GPL-3.0-or-later
"""Deformation Morph: morph and merge meshes through per-triangle deformation
matrices (Peng et al.), with marker-guided correspondence (Sumner & Popović).

This file only registers (the layers are docs/architecture.md). Blender
modules are imported inside register(), so ``core`` stays importable from
any Python without Blender.
"""

import atexit
import sys

# Registration order: the settings before the operators and panels that use them,
# the menus (appended to Blender's own) after the operators they list.
_MODULE_NAMES = ("properties", "operators", "panels", "panels.menus", "handlers", "commands")
_registered = []


def register():
    import importlib

    import bpy

    _registered.clear()
    for name in _MODULE_NAMES:
        module = importlib.import_module(f".{name}", __package__)
        if hasattr(module, "register"):
            module.register()
        else:  # a package of classes
            for cls in module.classes:
                bpy.utils.register_class(cls)
        _registered.append(module)
    atexit.register(_at_exit)


def unregister():
    atexit.unregister(_at_exit)
    if not _registered:
        return
    import bpy

    for module in reversed(_registered):
        if hasattr(module, "unregister"):
            module.unregister()
        else:
            for cls in reversed(module.classes):
                bpy.utils.unregister_class(cls)
    _registered.clear()


def _at_exit():
    """Unregister, and let go of ``bpy``, when Python exits with the add-on on.

    Blender 4.2 as a Python module (the venv's ``bpy``, ``./dmorph``) shuts
    Blender down only when the ``bpy`` module object is freed. Blender keeps
    the registered classes and their property callbacks, and so the globals
    of the modules that define them; a ``bpy`` bound there can outlive
    Python's clean-up, and then Blender's own destructors run after Python
    is gone and the process dies with SIGSEGV after a run that went well.
    Whether it does hangs on the order modules happen to be freed in, so the
    names are dropped here. In Blender itself the add-ons are disabled
    before Python ends, and :func:`unregister` has taken this hook away.
    """
    unregister()
    prefix = __package__ + "."
    for name, module in list(sys.modules.items()):
        if (name == __package__ or name.startswith(prefix)) and module is not None:
            vars(module).pop("bpy", None)
