# SPDX-License-Identifier: GPL-3.0-or-later
"""Every PropertyGroup of the extension: the settings (and last results)
that the panels show and the operators read, stored in the .blend.

``template`` (``Object.dmorph``: sliders, method, parts), ``correspond``
(``Object.dmorph_correspond``), ``transfer`` (``Object.dmorph_transfer``, on
the target that receives the keys), ``analysis`` (``Object.dmorph_analysis``),
``replace`` (``Object.dmorph_replace`` and the pose bones' depth signs).
The groups live on the object they belong to (:data:`ON_OBJECT`): the
template's sliders, correspondence and analysis settings, the armature's
photograph settings.
"""

import bpy
from bpy.props import PointerProperty

from . import analysis, correspond, replace, template, transfer

# Nested groups before the groups that hold them.
classes = (template.DMORPH_PG_merge_part, template.DMORPH_PG_slider, template.DMORPH_PG_template,
           correspond.DMORPH_PG_correspond, transfer.DMORPH_PG_transfer,
           analysis.DMORPH_PG_analysis_row,
           analysis.DMORPH_PG_analysis, replace.DMORPH_PG_replace)

# ``Object.<name>`` of each settings group.
ON_OBJECT = {"dmorph": template.DMORPH_PG_template,
             "dmorph_correspond": correspond.DMORPH_PG_correspond,
             "dmorph_transfer": transfer.DMORPH_PG_transfer,
             "dmorph_analysis": analysis.DMORPH_PG_analysis,
             "dmorph_replace": replace.DMORPH_PG_replace}


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    for name, cls in ON_OBJECT.items():
        setattr(bpy.types.Object, name, PointerProperty(type=cls))


def unregister():
    for name in ON_OBJECT:
        delattr(bpy.types.Object, name)
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
