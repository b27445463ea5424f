# SPDX-License-Identifier: GPL-3.0-or-later
"""Data linked from a library, or a library override: Blender reads it again
from the library when the file opens, so a shape key or modifier written on
it is gone after a save. The workflows that write there refuse first, naming
the object and the library; the ones that only read it work as on local data."""

import bpy
import numpy as np
import pytest
from dmtest import farthest_points, made_cat_and_dog_keys, made_dog

from deformation_morph.core.primitives import CAT, DOG, creature


def library(tmp_path):
    path = tmp_path / "lib.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_homefile(use_empty=True)
    return str(path)


def load(path, linked=(), appended=()):
    """The objects ``linked`` linked from ``path`` and ``appended`` made local, in the scene."""
    objects = {}
    for names, link in ((linked, True), (appended, False)):
        if names:
            with bpy.data.libraries.load(path, link=link) as (_, data_to):
                data_to.objects = list(names)
            for ob in data_to.objects:
                bpy.context.scene.collection.objects.link(ob)
                objects[ob.name] = ob
    return objects


def keys_of(ob):
    keys = ob.data.shape_keys
    return None if keys is None else [kb.name for kb in keys.key_blocks]


@pytest.fixture
def cat_and_dog(ext, tmp_path):
    """A library holding the made cat and dog with 30 marker pairs."""
    Vc, Fc = creature(CAT, resolution=1)
    cat = ext.bridge.mesh.new_mesh_object("Cat", Vc, Fc)
    dog = ext.bridge.mesh.new_mesh_object("Dog", *creature(DOG, resolution=1))
    for k, v in enumerate(farthest_points(Vc, 30)):
        ext.bridge.markers.add_marker(cat, f"marker.{k:03d}", int(v))
        ext.bridge.markers.add_marker(dog, f"marker.{k:03d}", int(v))
    return library(tmp_path)


def wrap(template, target):
    with bpy.context.temp_override(object=template, active_object=template,
                                   selected_objects=[template, target]):
        return bpy.ops.dmorph.correspond(target=target.name)


def test_the_wrap_refuses_a_linked_or_overridden_template_and_reads_a_linked_target(
        ext, cat_and_dog):
    objects = load(cat_and_dog, linked=["Cat"], appended=["Dog"])
    cat, dog = objects["Cat"], objects["Dog"]
    with pytest.raises(RuntimeError, match=r"the template 'Cat': its mesh 'Cat' is linked from "
                                           r"the library '.*lib.blend', where a shape key "
                                           r"written is not saved: make it local first"):
        wrap(cat, dog)
    assert keys_of(cat) is None
    assert wrap(dog, cat) == {'FINISHED'}            # a linked target is only read
    assert keys_of(dog) == ["Basis", "Cat"]

    # The override of the cat and its mesh: editable here, but a key added to
    # the overridden mesh is gone once the file is saved and opened again.
    override = cat.override_create(remap_local_usages=True)
    override.data.override_create(remap_local_usages=True)
    assert override.data.override_library is not None and override.data.library is None
    with pytest.raises(RuntimeError, match="the template 'Cat': its mesh 'Cat' is a library "
                                           "override, where a shape key written is not saved"):
        wrap(override, dog)
    assert keys_of(override) is None


def test_the_transfer_refuses_a_linked_target_and_reads_a_linked_source(ext, tmp_path):
    made_cat_and_dog_keys(ext)
    path = library(tmp_path)
    objects = load(path, linked=["Dog"], appended=["Cat"])
    cat, dog = objects["Cat"], objects["Dog"]
    with bpy.context.temp_override(object=dog, active_object=dog, selected_objects=[dog, cat]):
        with pytest.raises(RuntimeError, match="the target 'Dog': its mesh 'Dog' is linked from "
                                               "the library"):
            bpy.ops.dmorph.transfer_shape_keys(source="Cat")
    assert keys_of(dog) == ["Basis", "Own"]

    bpy.ops.wm.read_homefile(use_empty=True)
    objects = load(path, linked=["Cat"], appended=["Dog"])
    cat, dog = objects["Cat"], objects["Dog"]
    dog.dmorph_transfer.quality = 'FAST'
    with bpy.context.temp_override(object=dog, active_object=dog, selected_objects=[dog, cat]):
        assert bpy.ops.dmorph.transfer_shape_keys(source="Cat") == {'FINISHED'}
    assert keys_of(dog) == ["Basis", "Own", "Nod", "Blink", "Fix"]


def test_the_rig_and_the_bake_refuse_a_linked_template(ext, tmp_path):
    ob = made_dog(ext)[0]
    bpy.context.view_layer.objects.active = ob
    ext.services.sliders.add_slider(ob, "Cat", model_key="Cat")
    assert bpy.ops.dmorph.rig_build() == {'FINISHED'}, ob.dmorph.status
    dog = load(library(tmp_path), linked=["Dog"])["Dog"]
    keys_before = keys_of(dog)
    rig = ext.services.rig
    with pytest.raises(rig.RigError, match="the template 'Dog': its mesh 'Dog' is linked from "
                                           "the library"):
        rig.build_rig(dog)
    cache = tmp_path / "dog.pc2"
    with pytest.raises(rig.RigError, match="the template 'Dog' is linked from the library .*, "
                                           "where the bake's modifier is not saved"):
        ext.services.bake.bake_point_cache(dog, str(cache), 1, 3)
    assert not cache.exists() and not dog.modifiers and keys_of(dog) == keys_before
    assert not any(kb.mute for kb in dog.data.shape_keys.key_blocks)


def test_the_marker_operators_refuse_linked_objects(ext, cat_and_dog, tmp_path):
    """Markers are vertex groups: on a linked object they were written, the
    wrap used them, and a save lost them. Adding, importing, renaming and
    removing refuse, naming the object; nothing is written."""
    objects = load(cat_and_dog, linked=["Dog"], appended=["Cat"])
    cat, dog = objects["Cat"], objects["Dog"]
    markers = ext.services.markers
    groups = {ob.name: [g.name for g in ob.vertex_groups] for ob in (cat, dog)}
    refused = r"'Dog': its object is linked from the library .*, where marker groups are not saved"
    with pytest.raises(ext.bridge.markers.MarkerError, match=refused):
        markers.add_pair(cat, dog, 5, 7, "new")
    pairs = tmp_path / "pairs.txt"
    pairs.write_text("5 7\n")
    with pytest.raises(ext.bridge.markers.MarkerError, match=refused):
        markers.import_pairs(cat, dog, str(pairs), replace=True)
    with pytest.raises(ext.bridge.markers.MarkerError, match=refused):
        markers.rename_pair(cat, dog, "marker.000", "first")
    with bpy.context.temp_override(object=cat, active_object=cat, selected_objects=[cat, dog]):
        with pytest.raises(ext.bridge.markers.MarkerError, match=refused):
            markers.remove_pair(bpy.context, cat, "marker.000", "Dog")
    assert {ob.name: [g.name for g in ob.vertex_groups] for ob in (cat, dog)} == groups
    # A marker only the local cat has is its own to remove.
    ext.bridge.markers.add_marker(cat, "marker.mine", 3)
    with bpy.context.temp_override(object=cat, active_object=cat, selected_objects=[cat, dog]):
        assert markers.remove_pair(bpy.context, cat, "marker.mine", "Dog") == ["Cat"]
