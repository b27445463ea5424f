# SPDX-License-Identifier: GPL-3.0-or-later
"""The correspondence operator ``dmorph.correspond`` in real bpy (issue 3).

A made cat is wrapped onto a made dog that Blender's Decimate has given
another topology, placed elsewhere in the scene by its object transform.
The made creatures of one resolution share vertex numbering, so every cat
vertex has a known place on the dog (the undecimated dog's vertex of the
same index) and markers come from that correspondence.
"""

import types

import bpy
from dmtest import RecordingLayout, farthest_points, shared_data
import numpy as np
import pytest

from deformation_morph.core.primitives import CAT, DOG, creature


def prepare(ext, template, target):
    """What the operator's invoke makes before its worker starts: a checked job."""
    scene = ext.services.correspond_scene
    return scene.prepare(template, target, scene.options_from_settings(template.dmorph_correspond))


def decimate(ob, ratio=0.5):
    with bpy.context.temp_override(object=ob, active_object=ob, selected_objects=[ob]):
        bpy.ops.object.modifier_add(type='DECIMATE')
        ob.modifiers[-1].ratio = ratio
        bpy.ops.object.modifier_apply(modifier=ob.modifiers[-1].name)


@pytest.fixture
def scene(ext):
    """Cat template (3,106 vertices) with a Basis and a user key; the dog
    decimated to half (1,554 vertices), moved, turned and scaled; 30 marker
    pairs from the known correspondence, each dog marker on the decimated
    vertex nearest the true place (1.1% of the diagonal off it on average).

    Returns (cat, dog, truth): truth (n, 3) is where each cat vertex belongs,
    in the dog's local frame.
    """
    Vc, Fc = creature(CAT, resolution=2)
    Vd, Fd = creature(DOG, resolution=2)
    cat = ext.bridge.mesh.new_mesh_object("Cat", Vc, Fc)
    ext.bridge.shape_keys.ensure_basis(cat)
    ext.bridge.shape_keys.write_key(cat, "Smile", Vc + [0, 0, 0.1])
    dog = ext.bridge.mesh.new_mesh_object("Dog", Vd, Fd)
    decimate(dog)
    dog.location = (4.0, 1.0, -0.5)
    dog.rotation_euler = (0.0, 0.0, 0.7)
    dog.scale = (1.5, 1.5, 1.5)
    bpy.context.view_layer.update()
    Vdec = ext.bridge.mesh.read_vertices(dog)
    assert len(Vdec) < 0.8 * len(Vd)   # another topology
    picked = farthest_points(Vc, 30)
    nearest = np.argmin(np.linalg.norm(Vdec[None] - Vd[picked][:, None], axis=2), axis=1)
    for k, (a, b) in enumerate(zip(picked, nearest)):
        ext.bridge.markers.add_marker(cat, f"marker.{k:03d}", int(a))
        ext.bridge.markers.add_marker(dog, f"marker.{k:03d}", int(b))
    return cat, dog, Vd


def snapshot(ext):
    """What an operator that fails must leave as it was."""
    state = {}
    for ob in bpy.data.objects:
        entry = {"groups": [g.name for g in ob.vertex_groups]}
        if ob.type == 'MESH':
            entry["co"] = ext.bridge.mesh.read_vertices(ob).tobytes()
            entry["keys"] = [(kb.name, ext.bridge.shape_keys.read_key(ob, kb.name).tobytes())
                             for kb in ext.bridge.shape_keys.key_blocks(ob)]
            keys = ob.data.shape_keys
            entry["fit"] = keys.get(ext.services.correspond_scene.FIT_PROPERTY) is not None if keys else False
        state[ob.name] = entry
    return state


def run(template, other=None, **props):
    selected = [template] + ([other] if other is not None else [])
    with bpy.context.temp_override(object=template, active_object=template,
                                   selected_objects=selected):
        return bpy.ops.dmorph.correspond(**props)


def world(ob, V):
    M = np.array(ob.matrix_world)
    return V @ M[:3, :3].T + M[:3, 3]


def test_wraps_cat_onto_decimated_dog(ext, scene):
    cat, dog, truth = scene
    basis = ext.bridge.shape_keys.read_key(cat, "Basis")
    smile = ext.bridge.shape_keys.read_key(cat, "Smile")
    mesh_co = ext.bridge.mesh.read_vertices(cat)
    assert run(cat, dog) == {'FINISHED'}
    assert ext.bridge.shape_keys.key_names(cat) == ["Basis", "Smile", "Dog"]
    # Basis, the other key and the template's vertices: bit-identical.
    assert ext.bridge.shape_keys.read_key(cat, "Basis").tobytes() == basis.tobytes()
    assert ext.bridge.shape_keys.read_key(cat, "Smile").tobytes() == smile.tobytes()
    assert ext.bridge.mesh.read_vertices(cat).tobytes() == mesh_co.tobytes()
    assert cat.data.shape_keys.key_blocks["Dog"].value == 0.0

    report = ext.services.correspond_scene.stored_report(cat, "Dog")
    assert report["mean_distance_rel"] < 0.005, report        # measured 0.0002
    assert report["max_distance_rel"] < 0.05, report
    assert report["matched"] > 0.95 and report["flipped"] < 0.03, report
    assert report["markers"] == 30 and report["seconds"] > 0
    assert report["target"] == "Dog" and report["frame"] == 'TEMPLATE'
    assert "mean distance" in cat.dmorph_correspond.status

    # At the template's placement: the similarity of the markers takes the key
    # onto the dog where it stands, and there each vertex is where it belongs.
    key = ext.bridge.shape_keys.read_key(cat, "Dog")
    s = report["similarity_scale"]
    R = np.array(report["similarity_rotation"]).reshape(3, 3)
    t = np.array(report["similarity_translation"])
    on_dog = s * key @ R.T + t                           # the cat's local frame, at the dog
    truth_here = np.linalg.inv(np.array(cat.matrix_world)) @ np.array(dog.matrix_world)
    truth_here = truth @ truth_here[:3, :3].T + truth_here[:3, 3]
    diag = np.linalg.norm(truth_here.max(0) - truth_here.min(0))
    err = np.linalg.norm(on_dog - truth_here, axis=1) / diag
    # Measured 0.0086: closer than the markers themselves are to the truth (0.011).
    assert err.mean() < 0.011, err.mean()
    # The key has the template's size and place, not the (1.5x) dog's.
    extent = np.linalg.norm(key.max(0) - key.min(0))
    assert 0.8 < extent / np.linalg.norm(basis.max(0) - basis.min(0)) < 1.25


def test_at_target_places_the_key_on_the_dog(ext, scene):
    cat, dog, truth = scene
    cat.dmorph_correspond.frame = 'TARGET'
    assert run(cat, dog) == {'FINISHED'}
    key_world = world(cat, ext.bridge.shape_keys.read_key(cat, "Dog"))
    truth_world = world(dog, truth)
    diag = np.linalg.norm(truth_world.max(0) - truth_world.min(0))
    assert np.linalg.norm(key_world - truth_world, axis=1).mean() / diag < 0.011


def test_rerun_overwrites_its_own_key_only(ext, scene):
    cat, dog, _ = scene
    cat.dmorph_correspond.target = dog      # no selection needed then
    assert run(cat) == {'FINISHED'}
    first = ext.bridge.shape_keys.read_key(cat, "Dog")
    cat.data.shape_keys.key_blocks["Dog"].value = 0.4
    cat.dmorph_correspond.schedule = 'PAPER'
    assert cat.dmorph_correspond.max_angle == 90.0 and cat.dmorph_correspond.reverse == 0.0
    assert run(cat) == {'FINISHED'}
    assert ext.bridge.shape_keys.key_names(cat) == ["Basis", "Smile", "Dog"]
    assert cat.data.shape_keys.key_blocks["Dog"].value == pytest.approx(0.4)
    assert not np.array_equal(first, ext.bridge.shape_keys.read_key(cat, "Dog"))
    report = ext.services.correspond_scene.stored_report(cat, "Dog")
    assert report["setting_schedule"] == 'PAPER' and report["setting_closest_last"] == 50.0
    assert report["mean_distance_rel"] < 0.005, report


def test_rigidity_is_the_cores_rotation_term(ext, scene):
    cat, dog, _ = scene
    cat.dmorph_correspond.iterations = 1
    assert run(cat, dog) == {'FINISHED'}
    plain = ext.bridge.shape_keys.read_key(cat, "Dog")
    cat.dmorph_correspond.rigidity = 0.5
    assert run(cat, dog) == {'FINISHED'}
    rigid = ext.bridge.shape_keys.read_key(cat, "Dog")
    assert ext.services.correspond_scene.stored_report(cat, "Dog")["setting_rigidity"] == 0.5
    diag = np.linalg.norm(plain.max(0) - plain.min(0))
    assert np.abs(rigid - plain).max() > 1e-3 * diag


def test_unpaired_markers_warn_and_the_pairs_are_used(ext, scene, capfd):
    cat, dog, _ = scene
    ext.bridge.markers.add_marker(cat, "marker.lonely", 5)
    assert run(cat, dog) == {'FINISHED'}
    out = capfd.readouterr().out
    assert "no partner on 'Dog'" in out and "marker.lonely" in out
    assert ext.services.correspond_scene.stored_report(cat, "Dog")["markers"] == 30


def test_a_holed_non_manifold_target_still_works(ext):
    Vc, Fc = creature(CAT, resolution=1)
    Vd, Fd = creature(DOG, resolution=1)
    cat = ext.bridge.mesh.new_mesh_object("Cat", Vc, Fc)
    # A hole (triangles around vertex 100 gone) and a fin: a triangle on an
    # existing edge makes it non-manifold.
    keep = ~np.any(Fd == 100, axis=1)
    a, b = Fd[0, 0], Fd[0, 1]
    Vfin = np.vstack([Vd, (Vd[a] + Vd[b]) / 2 + [0, 0, 0.05]])
    Ffin = np.vstack([Fd[keep], [[a, b, len(Vd)]]])
    dog = ext.bridge.mesh.new_mesh_object("Dog", Vfin, Ffin)
    picked = farthest_points(Vc, 30)
    for k, v in enumerate(picked):
        ext.bridge.markers.add_marker(cat, f"marker.{k:03d}", int(v))
        ext.bridge.markers.add_marker(dog, f"marker.{k:03d}", int(v))
    assert run(cat, dog) == {'FINISHED'}
    assert ext.services.correspond_scene.stored_report(cat, "Dog")["mean_distance_rel"] < 0.005


def test_cancel_after_the_first_step_writes_nothing(ext, scene):
    cat, dog, _ = scene
    before = snapshot(ext)
    assert run(cat, dog, cancel_after=1) == {'CANCELLED'}
    assert snapshot(ext) == before


def test_the_worker_thread_cancels_and_finishes(ext, scene):
    """The modal path's worker (invoke cannot run headless): Esc sets the
    flag the core asks between steps; a finished worker's result is the
    synchronous one."""
    cat, dog, _ = scene
    CorrespondenceCancelled = ext.core.correspond.CorrespondenceCancelled
    job = prepare(ext, cat, dog)
    worker = ext.services.correspond.BackgroundRun(job)
    worker.cancel_requested = True
    worker.thread.start()
    worker.thread.join(60)
    assert isinstance(worker.error, CorrespondenceCancelled) and worker.result is None

    worker = ext.services.correspond.BackgroundRun(job)
    worker.thread.start()
    worker.thread.join(120)
    assert worker.error is None and worker.fraction == 1.0
    direct = ext.services.correspond.run(job)
    assert np.allclose(worker.result.vertices, direct.vertices)


def _error_case(ext, scene, case):
    cat, dog, _ = scene
    if case == "two pairs":
        for name in ext.bridge.markers.marker_group_names(cat)[2:]:
            ext.bridge.markers.remove_marker(cat, name)
        return cat, dog, "share 2 marker pairs; aligning .* needs at least 3"
    if case == "empty group":
        ext.bridge.markers.remove_marker(dog, "marker.004")
        dog.vertex_groups.new(name="marker.004")
        return cat, dog, "'Dog': marker group 'marker.004' holds no vertex"
    if case == "not a mesh":
        curve = bpy.data.objects.new("Curve", bpy.data.curves.new("Curve", 'CURVE'))
        bpy.context.scene.collection.objects.link(curve)
        return cat, curve, "'Curve' is a curve object, not a mesh"
    if case == "nan target":
        V = ext.bridge.mesh.read_vertices(dog)
        V[3] = np.nan
        ext.bridge.mesh.write_vertices(dog.data, V)
        return cat, dog, "'Dog': 1 vertices have NaN"
    if case == "empty target":
        empty = ext.bridge.mesh.new_mesh_object("Nothing", np.zeros((0, 3)), np.zeros((0, 3), int))
        return cat, empty, "'Nothing': has no vertices"
    if case == "loose piece":
        V = ext.bridge.mesh.read_vertices(cat)
        F = ext.bridge.mesh.read_mesh(cat).F
        far = V[F[:4].ravel()] + [40.0, 0, 0]            # four loose triangles far away
        V2 = np.vstack([V, far])
        F2 = np.vstack([F, len(V) + np.arange(12).reshape(4, 3)])
        other = ext.bridge.mesh.new_mesh_object("CatPlus", V2, F2)
        for name in ext.bridge.markers.marker_group_names(cat):
            idx = ext.bridge.markers.marker_vertices(cat, [name])[name][0]
            ext.bridge.markers.add_marker(other, name, int(idx[0]))
        return other, dog, "'CatPlus': a piece of 3 vertices .* has no marker .* does not " \
                           "overlap 'Dog'"
    if case == "edit mode":
        bpy.context.view_layer.objects.active = cat
        for ob in bpy.context.view_layer.objects:
            ob.select_set(ob == cat)
        bpy.ops.object.mode_set(mode='EDIT')
        return cat, dog, "'Cat' is in Edit Mode"
    if case == "same mesh":
        return cat, cat, "is the template itself"
    if case == "absolute keys":
        # Relative off: the wrap's key joined the cat's key sequence.
        cat.data.shape_keys.use_relative = False
        return cat, dog, "the template 'Cat': its shape keys are absolute"
    if case == "target called Basis":
        # The cat with no keys yet: the wrap's Basis would take the name of
        # the key to write, and the dog became the cat's rest shape.
        cat.shape_key_clear()
        dog.name = "Basis"
        return cat, dog, ("the target 'Basis' has the name of the Basis key of 'Cat' \\(or of "
                          "the one the wrap makes when it has none\\)")
    if case == "inside-out target":
        dog.data.flip_normals()
        return cat, dog, "'Cat' faces outward and 'Dog' faces inward .* Recalculate Outside"
    if case == "shifted markers":
        shift_markers(ext, dog)
        return cat, dog, ("'Cat' -> 'Dog': only .*% of the template's vertices matched the "
                          "target .* markers on the wrong places")
    raise AssertionError(case)


def shift_markers(ext, ob):
    """Each marker group of ``ob`` takes the next one's name: every pair then
    joins different places, and the wrap fails (58.6% of the cat matched the
    scene's dog so)."""
    names = ext.bridge.markers.marker_group_names(ob)
    groups = [ob.vertex_groups[name] for name in names]
    for group in groups:
        group.name = "moving." + group.name
    for group, name in zip(groups, names[1:] + names[:1]):
        group.name = name


@pytest.mark.parametrize("case", ["two pairs", "empty group", "not a mesh", "nan target",
                                  "empty target", "loose piece", "edit mode", "same mesh",
                                  "target called Basis", "absolute keys",
                                  "inside-out target", "shifted markers"])
def test_errors_name_the_object_and_change_nothing(ext, scene, case):
    template, target, message = _error_case(ext, scene, case)
    before = snapshot(ext)
    with pytest.raises(RuntimeError, match=message):
        run(template, target, target=target.name)
    if template.mode == 'EDIT':
        bpy.ops.object.mode_set(mode='OBJECT')
    assert snapshot(ext) == before


def test_panel_draws_settings_markers_and_the_report(ext, scene):
    cat, dog, _ = scene
    run(cat, dog)
    log = []
    context = types.SimpleNamespace(object=cat, selected_objects=[cat, dog])
    cat.active_shape_key_index = 2
    for schedule in ('DEFAULT', 'PAPER'):
        cat.dmorph_correspond.schedule = schedule
        bpy.types.VIEW3D_PT_dmorph_correspond.draw(
            types.SimpleNamespace(layout=RecordingLayout(log)), context)
    drawn = {entry[1] for entry in log}
    assert {"target", "vertex_groups", "schedule", "iterations", "w_smooth", "closest_last",
            "marker_after", "max_angle", "max_distance", "reverse", "rigidity", "frame",
            "dmorph.correspond", "dmorph.marker_add", "dmorph.markers_import",
            "Fit 'Dog'"} <= drawn
    assert any(t.startswith("mean distance") for t in drawn if isinstance(t, str))


def load_obj(ext, name, *parts):
    from deformation_morph.core.meshfile import read_mesh

    mesh = read_mesh(shared_data(*parts))
    polygons = np.split(mesh.loop_vertices, mesh.loop_starts[1:])
    return ext.bridge.mesh.new_mesh_object(name, mesh.V, polygons)


def test_horse_onto_camel_with_the_107_markers(ext):
    """Sumner's horse (8,431 vertices, holed) onto the camel (21,887,
    non-manifold), markers imported from the shared .cons file."""
    horse = load_obj(ext, "Horse", "sumner_deftransfer", "horse", "horse-reference.obj")
    camel = load_obj(ext, "Camel", "sumner_deftransfer", "camel", "camel-reference.obj")
    cons = shared_data("sumner_deftransfer", "markers", "horse_camel.cons")
    with bpy.context.temp_override(object=horse, active_object=horse,
                                   selected_objects=[horse, camel]):
        assert bpy.ops.dmorph.markers_import(filepath=str(cons)) == {'FINISHED'}
        assert len(ext.bridge.markers.marker_group_names(camel)) == 107
        assert bpy.ops.dmorph.correspond() == {'FINISHED'}
    report = ext.services.correspond_scene.stored_report(horse, "Camel")
    print("horse -> camel through the operator:", {k: report[k] for k in (
        "mean_distance_rel", "max_distance_rel", "matched", "flipped", "seconds")})
    assert report["mean_distance_rel"] < 0.0027, report   # the bound; measured 0.0005
    assert report["flipped"] < 0.035, report                # measured 0.024 (core test's bound)
    assert report["markers"] == 107


def drive_modal(ext, job, events):
    """Run the operator's modal() on a stand-in for the operator instance
    (Blender makes instances only for a real invoke, which headless Blender
    does not run), feeding it events until it ends."""
    import time

    from dmtest import modal_stand_in

    cls = bpy.types.DMORPH_OT_correspond
    fake, reports = modal_stand_in(cls, _worker=ext.services.correspond.BackgroundRun(job))
    bpy.context.window_manager.progress_begin(0, 100)
    fake._worker.thread.start()
    results = []
    for event in events:
        results.append(cls.modal(fake, bpy.context, event))
        if results[-1] != {'RUNNING_MODAL'} and results[-1] != {'PASS_THROUGH'}:
            return results, reports
    while True:
        time.sleep(0.05)
        results.append(cls.modal(fake, bpy.context, types.SimpleNamespace(type='TIMER',
                                                                          value='NOTHING')))
        if results[-1] != {'RUNNING_MODAL'}:
            return results, reports


def test_modal_runs_to_the_end_and_writes(ext, scene):
    cat, dog, _ = scene
    job = prepare(ext, cat, dog)
    mouse = types.SimpleNamespace(type='MOUSEMOVE', value='NOTHING')
    results, reports = drive_modal(ext, job, [mouse])
    assert results[0] == {'PASS_THROUGH'}           # the viewport stays usable meanwhile
    assert results[-1] == {'FINISHED'}, reports
    assert "Dog" in ext.bridge.shape_keys.key_names(cat) and ext.services.correspond_scene.stored_report(cat, "Dog") is not None


def test_modal_escape_cancels_and_writes_nothing(ext, scene):
    cat, dog, _ = scene
    job = prepare(ext, cat, dog)
    before = snapshot(ext)
    esc = types.SimpleNamespace(type='ESC', value='PRESS')
    results, reports = drive_modal(ext, job, [esc])
    assert results[0] == {'RUNNING_MODAL'} and results[-1] == {'CANCELLED'}
    assert any("cancelled: nothing written on 'Cat'" in text for _, text in reports)
    assert snapshot(ext) == before


def test_a_user_key_of_the_targets_name_is_never_overwritten(ext, scene):
    """Issue 12: a key 'Dog' the user made is kept bit for bit; the result is
    'Dog.001', and a warning says so. A key of ours the user changed since is
    the user's too; one left as written is ours to replace."""
    cat, dog, _ = scene
    keys = ext.bridge.shape_keys
    mine = keys.read_key(cat, "Smile") * 1.01
    keys.write_key(cat, "Dog", mine)
    assert run(cat, dog, target="Dog") == {'FINISHED'}
    assert keys.key_names(cat) == ["Basis", "Smile", "Dog", "Dog.001"]
    assert np.array_equal(keys.read_key(cat, "Dog"), mine.astype(np.float32))
    scene_service = ext.services.correspond_scene
    assert scene_service.stored_report(cat, "Dog") is None
    assert scene_service.is_own_key(cat, "Dog.001") and not scene_service.is_own_key(cat, "Dog")

    ours = keys.read_key(cat, "Dog.001")
    sculpted = ours.copy()
    sculpted[0] += 0.01                                  # the user edits our key
    keys.write_key(cat, "Dog.001", sculpted)
    assert not scene_service.is_own_key(cat, "Dog.001")
    assert scene_service.key_name_to_write(cat, "Dog") == "Dog.002"
    keys.write_key(cat, "Dog.001", ours)                 # as written: ours again
    assert scene_service.key_name_to_write(cat, "Dog") == "Dog.001"
    assert run(cat, dog, target="Dog") == {'FINISHED'}   # a rerun replaces its own key
    assert keys.key_names(cat) == ["Basis", "Smile", "Dog", "Dog.001"]
    assert np.array_equal(keys.read_key(cat, "Dog"), mine.astype(np.float32))


def test_the_result_follows_the_template_through_a_rename(ext, scene):
    """Issue 12: renamed during the run, and another mesh of the vertex count
    given its old name, the template still gets the key; the other is untouched."""
    cat, dog, _ = scene
    job = prepare(ext, cat, dog)
    cat.name = "Renamed"
    V, F = ext.bridge.mesh.read_vertices(cat), ext.bridge.mesh.read_mesh(cat).F
    impostor = ext.bridge.mesh.new_mesh_object("Cat", V, F)
    assert impostor.name == "Cat"
    results, reports = drive_modal(ext, job, [])
    assert results[-1] == {'FINISHED'}, reports
    assert "Dog" in ext.bridge.shape_keys.key_names(cat)
    assert impostor.data.shape_keys is None
    assert any("'Renamed' -> key 'Dog'" in text for _, text in reports)


def test_a_failed_wrap_in_the_worker_is_reported_and_writes_nothing(ext, scene):
    """The modal path: the refusal of a result that matched too little comes
    from the worker thread, and the key is not written."""
    cat, dog, _ = scene
    shift_markers(ext, dog)
    job = prepare(ext, cat, dog)
    before = snapshot(ext)
    results, reports = drive_modal(ext, job, [])
    assert results[-1] == {'CANCELLED'}
    assert any(kind == {'ERROR'} and "of the template's vertices matched the target" in text
               for kind, text in reports), reports
    assert snapshot(ext) == before


def test_flip_target_wraps_an_inside_out_target_and_leaves_its_mesh(ext, scene):
    cat, dog, _ = scene
    dog.data.flip_normals()
    F = ext.bridge.mesh.read_mesh(dog).F
    cat.dmorph_correspond.flip_target = True
    assert run(cat, dog) == {'FINISHED'}
    report = ext.services.correspond_scene.stored_report(cat, "Dog")
    assert report["matched"] > 0.95 and report["flipped"] < 0.03, report
    assert report["setting_flip_target"] == 1
    assert np.array_equal(ext.bridge.mesh.read_mesh(dog).F, F)   # the dog as it was
    dog.data.flip_normals()                                          # outward again: the flip
    with pytest.raises(RuntimeError, match="'Dog', wound the other way round for the wrap"):
        run(cat, dog)                                                # would turn it inward


def test_a_mirrored_target_is_wrapped_as_blender_draws_it(ext, scene):
    """A target mirrored by its object's scale, its mesh mirrored and wound
    back so it looks right: in the template's frame its faces would point
    inward unless the mirror's reversal of the winding is taken into account."""
    cat, dog, _ = scene
    V = ext.bridge.mesh.read_vertices(dog)
    ext.bridge.mesh.write_vertices(dog.data, V * [1.0, -1.0, 1.0])
    dog.data.flip_normals()
    dog.scale = (1.5, -1.5, 1.5)
    bpy.context.view_layer.update()
    assert run(cat, dog) == {'FINISHED'}
    report = ext.services.correspond_scene.stored_report(cat, "Dog")
    assert report["matched"] > 0.95 and report["flipped"] < 0.03, report


def test_a_target_shown_otherwise_than_its_mesh_is_wrapped_as_its_mesh_with_a_warning(
        ext, scene, capfd):
    """The dog with a Subdivision modifier and a key at 1 that scales it:
    the wrap reads its mesh (the key is what a wrap of the mesh gives), and
    says that the viewport shows another shape, naming what makes it."""
    cat, dog, _ = scene
    assert run(cat, dog) == {'FINISHED'}
    plain = ext.bridge.shape_keys.read_key(cat, "Dog")
    capfd.readouterr()
    keys = ext.bridge.shape_keys
    keys.ensure_basis(dog)
    keys.write_key(dog, "Big", keys.read_key(dog, "Basis") * 1.3).value = 1.0
    dog.modifiers.new("Smooth it", 'SUBSURF')
    dog.modifiers.new("Normals", 'WEIGHTED_NORMAL')          # moves nothing: not named
    assert run(cat, dog) == {'FINISHED'}
    out = capfd.readouterr().out
    assert ("'Dog': the viewport shows it changed by its modifier 'Smooth it', shape key "
            "'Big' at 1.00; the wrap reads its mesh without them") in out, out
    assert "Normals" not in out
    assert np.array_equal(ext.bridge.shape_keys.read_key(cat, "Dog"), plain)
    dog.modifiers["Smooth it"].show_viewport = False
    dog.data.shape_keys.key_blocks["Big"].mute = True
    assert run(cat, dog) == {'FINISHED'}
    assert "viewport shows" not in capfd.readouterr().out
