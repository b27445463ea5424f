# SPDX-License-Identifier: GPL-3.0-or-later
"""What the operators and panels act on, read from Blender's context."""


def active_template(context):
    """The active object when it is a mesh (the template every tool works on), else None."""
    ob = context.object
    return ob if ob is not None and ob.type == 'MESH' else None


def active_armature(context):
    """The active object when it is an armature (the character to pose), else None."""
    ob = context.object
    return ob if ob is not None and ob.type == 'ARMATURE' else None
