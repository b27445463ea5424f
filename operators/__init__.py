# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators, one module per concern, each with a ``classes`` tuple
(the layout of Blender's own ``bl_operators``). They are thin: read their
settings, call their service (imported inside the method that runs, so
registering the add-on imports no service), report (:mod:`.base`)."""

import importlib

import bpy

_MODULE_NAMES = ("sliders", "rig", "parts", "analysis", "markers", "correspond", "replace",
                 "render", "bake", "drive")
_classes = []


def register():
    _classes.clear()
    for name in _MODULE_NAMES:
        module = importlib.import_module(f".{name}", __package__)
        for cls in module.classes:
            bpy.utils.register_class(cls)
            _classes.append(cls)


def unregister():
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
    _classes.clear()
