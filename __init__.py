# SPDX-License-Identifier: GPL-3.0-or-later
"""Deformation Morph: morph and merge meshes through per-triangle deformation
matrices (Peng et al.), with marker-guided correspondence (Sumner & Popović).

This file only registers (the layers are docs/architecture.md). Blender
modules are imported inside register(), so ``core`` stays importable from
any Python without Blender.
"""

# Registration order: the settings before the operators and panels that use them.
_MODULE_NAMES = ("properties", "operators", "panels", "commands")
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


def unregister():
    import bpy

    for module in reversed(_registered):
        if hasattr(module, "unregister"):
            module.unregister()
        else:
            for cls in reversed(module.classes):
                bpy.utils.unregister_class(cls)
    _registered.clear()
