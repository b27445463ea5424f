# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators, one module per concern, each with a ``classes`` tuple
(the layout of Blender's own ``bl_operators``). They are thin: read their
settings, call their service (imported inside the method that runs, so
registering the add-on imports no service), report (:mod:`.base`)."""

from . import (analysis, bake, correspond, drive, markers, parts, render, replace, rig, sliders,
               transfer)

classes = (*sliders.classes, *rig.classes, *parts.classes, *analysis.classes, *markers.classes,
           *correspond.classes, *transfer.classes, *replace.classes, *render.classes, *bake.classes,
           *drive.classes)
