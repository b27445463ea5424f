# SPDX-License-Identifier: GPL-3.0-or-later
"""Deformation Morph: morph and merge meshes through per-triangle deformation
matrices (Peng et al.), with marker-guided correspondence (Sumner & Popović).

This file only registers. Blender modules are imported inside register(), so
``core`` stays importable from any Python without Blender.
"""

# Registration order: properties before the operators and panels that use them.
_MODULE_NAMES = ("properties", "operators", "panels", "commands")
_modules = []


def register():
    import importlib

    _modules.clear()
    for name in _MODULE_NAMES:
        module = importlib.import_module(f".{name}", __package__)
        module.register()
        _modules.append(module)


def unregister():
    for module in reversed(_modules):
        module.unregister()
    _modules.clear()
