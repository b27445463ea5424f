# SPDX-License-Identifier: GPL-3.0-or-later
"""Panels and lists, one module per concern, each with a ``classes`` tuple;
they only draw, reading state through services and properties. The menus
(:mod:`.menus`) register themselves: they also append to Blender's menus."""

from . import analysis, correspond, morph, output, parts, replace, transfer

# The Morph panel before its sub-panels.
classes = (*morph.classes, *parts.classes, *output.classes, *analysis.classes,
           *correspond.classes, *transfer.classes, *replace.classes)
