# SPDX-License-Identifier: GPL-3.0-or-later
"""Every tooltip is there and reads as one line: the description of every
registered ``dmorph.*`` operator and of every property a user sees (not
HIDDEN) of the operators and of every PropertyGroup the extension
registers, as Blender holds them (``bl_rna``), not as the source spells them."""

import bpy


def clean_line(text):
    return bool(text) and text == text.strip() and "\n" not in text and "  " not in text


def property_groups(ext):
    """The extension's registered PropertyGroup classes, nested ones too."""
    return [cls for cls in ext.properties.classes if issubclass(cls, bpy.types.PropertyGroup)]


def missing(struct, owner):
    return [f"{owner}.{p.identifier}" for p in struct.properties
            if p.identifier != "rna_type" and not p.is_hidden and not clean_line(p.description)]


def test_every_operator_has_a_one_line_description(ext):
    names = dir(bpy.ops.dmorph)
    assert len(names) >= 25
    bad = {}
    for name in names:
        description = getattr(bpy.ops.dmorph, name).get_rna_type().description
        if not clean_line(description):
            bad[name] = description
    assert bad == {}


def test_every_operator_property_has_a_description(ext):
    bad = []
    for name in dir(bpy.ops.dmorph):
        bad += missing(getattr(bpy.ops.dmorph, name).get_rna_type(), f"dmorph.{name}")
    assert bad == []


def test_every_settings_property_has_a_description(ext):
    groups = property_groups(ext)
    # Every group hung on Object is among them, and really registered.
    assert {bpy.types.Object.bl_rna.properties[name].fixed_type.identifier
            for name in ext.properties.ON_OBJECT} <= {cls.__name__ for cls in groups}
    bad = []
    for cls in groups:
        bad += missing(cls.bl_rna, cls.__name__)
    # Settings Blender adds to its own types (PoseBone.dmorph_*).
    for struct in (bpy.types.PoseBone.bl_rna,):
        bad += [f"{struct.identifier}.{p.identifier}" for p in struct.properties
                if p.identifier.startswith("dmorph") and not clean_line(p.description)]
    assert bad == []
