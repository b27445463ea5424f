# SPDX-License-Identifier: GPL-3.0-or-later
"""Panels and lists, one module per concern, each with a ``classes`` tuple;
they only draw."""

import importlib

import bpy

_MODULE_NAMES = ("morph", "parts", "output", "analysis", "correspond", "replace")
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
