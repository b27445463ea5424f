# SPDX-License-Identifier: GPL-3.0-or-later
"""The live wrap (Correspondence › Live): a change of the marker pairs wraps
the template again from the last result and updates its key, after the
depsgraph update that follows the change (``view_layer.update()`` here, as
Blender's event loop does after an edit)."""

import bmesh
import bpy
from dmtest import farthest_points
import numpy as np
import pytest

from deformation_morph.core.primitives import CAT, DOG, creature, subdivide


@pytest.fixture
def pair(ext):
    """The made cat (template) and the made dog split 1:4 (another topology,
    the dog's own vertices keep their numbers: the cat's vertex i belongs at
    the dog's vertex i), 24 marker pairs, the dog set as the target."""
    Vc, Fc = creature(CAT, resolution=1)
    Vd, Fd = subdivide(*creature(DOG, resolution=1), 1, method="midpoint")
    cat = ext.bridge.mesh.new_mesh_object("Cat", Vc, Fc)
    dog = ext.bridge.mesh.new_mesh_object("Dog", Vd, Fd)
    picked = farthest_points(Vc, 27)
    for k, v in enumerate(picked[:24]):
        ext.bridge.markers.add_marker(cat, f"marker.{k:02d}", int(v))
        ext.bridge.markers.add_marker(dog, f"marker.{k:02d}", int(v))
    cat.dmorph_correspond.target = dog
    cat.dmorph_correspond.frame = 'TARGET'
    return cat, dog, picked


def settle():
    bpy.context.view_layer.update()


def key(ext, ob, name):
    return ext.bridge.shape_keys.read_key(ob, name)


def cold_wrap(ext, cat, dog):
    """The Wrap button's result for the pairs as they are now (arrays only)."""
    scene = ext.services.correspond_scene
    job = scene.prepare(cat, dog, scene.options_from_settings(cat.dmorph_correspond))
    return ext.services.correspond.run(job).vertices


def test_turning_live_on_wraps_and_a_moved_marker_rewraps_warm(ext, pair):
    cat, dog, picked = pair
    settle()
    assert cat.data.shape_keys is None            # nothing until Live is on
    cat.dmorph_correspond.live = True
    settle()
    first = key(ext, cat, "Dog")
    assert cat.dmorph_correspond.status.startswith("Live: mean distance")
    assert "warm start" not in cat.dmorph_correspond.status   # the first wrap is cold
    # A marker's target end moves to the neighbouring vertex: wrapped again, warm.
    group = dog.vertex_groups["marker.05"]
    old = int(picked[5])
    F = ext.bridge.mesh.read_mesh(dog).F
    around = np.unique(F[np.any(F == old, axis=1)])
    new = int(around[around != old][0])
    group.remove([old])
    group.add([new], 1.0, 'REPLACE')
    settle()
    status = cat.dmorph_correspond.status
    assert "warm start" in status, status
    moved = key(ext, cat, "Dog")
    assert np.abs(moved - first).max() > 0
    # Where the Wrap button puts it with the new pairs, to a small share of the diagonal.
    diag = np.linalg.norm(np.ptp(first, axis=0))
    gap = np.linalg.norm(moved - cold_wrap(ext, cat, dog), axis=1) / diag
    assert gap.mean() < 3e-3, gap.mean()
    # The stored fit report is the Wrap button's, for the new pairs.
    report = ext.services.correspond_scene.stored_report(cat, "Dog")
    assert report["markers"] == 24 and report["mean_distance_rel"] < 2e-3


def test_an_added_and_a_removed_marker_rewrap(ext, pair):
    cat, dog, picked = pair
    cat.dmorph_correspond.live = True
    settle()
    before = key(ext, cat, "Dog")
    ext.bridge.markers.add_marker(cat, "marker.new", int(picked[25]))
    settle()
    assert cat.dmorph_correspond.status.startswith("Live:")
    assert np.array_equal(key(ext, cat, "Dog"), before)   # one side only: no new pair yet
    ext.bridge.markers.add_marker(dog, "marker.new", int(picked[25]))
    settle()
    assert ext.services.correspond_scene.stored_report(cat, "Dog")["markers"] == 25
    cat.vertex_groups.remove(cat.vertex_groups["marker.03"])
    settle()
    assert ext.services.correspond_scene.stored_report(cat, "Dog")["markers"] == 24
    assert "warm start" in cat.dmorph_correspond.status


def test_nothing_changed_nothing_rewrapped_and_live_off_leaves_the_key(ext, pair):
    cat, dog, picked = pair
    cat.dmorph_correspond.live = True
    settle()
    written = ext.services.correspond_scene.stored_report(cat, "Dog")["written"]
    first = key(ext, cat, "Dog")
    dog.location.x += 1.0          # an update of the target that is no marker change
    settle()
    settle()
    assert np.array_equal(key(ext, cat, "Dog"), first)
    assert ext.services.correspond_scene.stored_report(cat, "Dog")["written"] == written
    cat.dmorph_correspond.live = False
    dog.vertex_groups["marker.01"].add([int(picked[26])], 1.0, 'REPLACE')
    dog.vertex_groups["marker.01"].remove([int(picked[1])])
    settle()
    assert np.array_equal(key(ext, cat, "Dog"), first)


def test_a_bad_change_is_reported_and_writes_nothing(ext, pair):
    cat, dog, picked = pair
    cat.dmorph_correspond.live = True
    settle()
    first = key(ext, cat, "Dog")
    for name in [g.name for g in cat.vertex_groups][2:]:
        cat.vertex_groups.remove(cat.vertex_groups[name])      # 2 pairs left: too few
    settle()
    status = cat.dmorph_correspond.status
    assert status.startswith("Error:") and "'Cat'" in status and "at least 3" in status, status
    assert np.array_equal(key(ext, cat, "Dog"), first)


def test_unchanged_meshes_are_not_checked_again_and_a_changed_one_is(ext, pair, monkeypatch):
    """A marker change re-prepares the same meshes: their checks stand (they
    are most of a refresh's reading time on SCAPE). A mesh that changed is
    checked afresh: the dog wound inside out is refused, and nothing is
    written."""
    cat, dog, picked = pair
    scene, wrap = ext.services.correspond_scene, ext.services.correspond
    checks, pieces = [], []
    real, real_pieces = scene.check_sides, wrap.vertex_components
    monkeypatch.setattr(scene, "check_sides", lambda *a: checks.append(a) or real(*a))
    monkeypatch.setattr(wrap, "vertex_components", lambda *a: pieces.append(a) or real_pieces(*a))
    cat.dmorph_correspond.live = True
    settle()
    assert len(checks) == 1 and len(pieces) == 1
    first = key(ext, cat, "Dog")
    dog.vertex_groups["marker.01"].add([int(picked[26])], 1.0, 'REPLACE')
    dog.vertex_groups["marker.01"].remove([int(picked[1])])
    settle()
    assert "warm start" in cat.dmorph_correspond.status
    assert len(checks) == 1 and len(pieces) == 1  # the template's pieces are taken over too
    moved = key(ext, cat, "Dog")
    assert not np.array_equal(moved, first)
    bm = bmesh.new()
    bm.from_mesh(dog.data)
    bmesh.ops.reverse_faces(bm, faces=bm.faces[:])
    bm.to_mesh(dog.data)
    bm.free()
    dog.data.update()
    settle()
    assert len(checks) == 2
    status = cat.dmorph_correspond.status
    assert status.startswith("Error:") and "'Dog'" in status and "faces" in status, status
    assert np.array_equal(key(ext, cat, "Dog"), moved)


def test_a_settings_change_rewraps_cold_under_the_new_settings(ext, pair):
    """A warm start reuses the matrices and factorisation of the wrap it
    starts from. After Rigidity 0 -> 1 and a new marker, it landed 4x as far
    from the wrap of the new settings as a warm start usually lands (mean
    0.0020 against 0.0005 of the diagonal) while the stored report said
    Rigidity 1. A settings change alone left the key of the old settings."""
    cat, dog, picked = pair
    live = ext.services.live_wrap
    live.refresh(cat, dog)
    cat.dmorph_correspond.rigidity = 1.0
    report = live.refresh(cat, dog)                     # no marker change: wrapped again
    assert report is not None and "warm_start" not in report
    assert report["setting_rigidity"] == 1.0
    assert np.array_equal(key(ext, cat, "Dog"), cold_wrap(ext, cat, dog).astype(np.float32))
    assert live.refresh(cat, dog) is None               # nothing changed since
    ext.bridge.markers.add_marker(cat, "marker.24", int(picked[24]))
    ext.bridge.markers.add_marker(dog, "marker.24", int(picked[24]))
    cat.dmorph_correspond.iterations = 1
    report = live.refresh(cat, dog)
    assert "warm_start" not in report
    assert np.array_equal(key(ext, cat, "Dog"), cold_wrap(ext, cat, dog).astype(np.float32))
    # Where the result is put is no setting of the core's: wrapped again, warm.
    cat.dmorph_correspond.frame = 'TEMPLATE'
    report = live.refresh(cat, dog)
    assert "warm_start" in report and report["frame"] == 'TEMPLATE'
