# SPDX-License-Identifier: GPL-3.0-or-later
"""Replace in Image, in real bpy, on a made case whose answer is known.

A humanoid armature with a capsule body (bound by Blender's automatic
weights) is posed with known angles and rendered from an orthographic
"photo" camera: that render is the photograph, shown on a reference-image
empty placed anywhere in the scene. The true joints, projected by the photo
camera, become the ``joint.*`` marks on that image (exactly, or with noise
of 1% of the body height) and the true depth signs go into the pose bones'
flip toggles. The armature is put back in its rest pose and the operator
poses it again from the marks alone, places its camera and renders over the
photograph. Checked: the recovered 3D joints against the true ones (as a
fraction of the height), and the silhouette of the re-posed body seen by
the operator's camera against the photograph's silhouette (IoU), both masks
rendered by Workbench, flat, at the photograph's size.

``DMORPH_WRITE_DOCS=1`` also writes docs/replace.png (photograph beside the
character rendered over it).
"""

import math
import os

import bpy
from dmtest import RecordingLayout, assert_progress_shown
import numpy as np
import pytest
from mathutils import Euler

import pose_subject
from dmtest import REPO
from deformation_morph.core.rotation import axis_angle

HEIGHT = 1.8
PHOTO_SIZE = (160, 200)      # pixels: small, the masks are what is compared
PHOTO_ORTHO = 2.3            # photo camera's ortho_scale (its larger side, metres)

# The known pose: (axis in the bone's rest frame, degrees) per bone, applied in order.
# The hips only turn about their own (vertical) axis, so the spine stays in the
# image plane and Taylor's smallest feasible scale is the true one.
KNOWN_POSE = {
    "hips": [((0, 1, 0), 25)],
    "chest": [((1, 0, 0), 10)],
    "neck": [((1, 0, 0), -15)],
    "head": [((0, 0, 1), 10)],
    "upper_arm.L": [((0, 0, 1), 50), ((1, 0, 0), 30)],
    "forearm.L": [((1, 0, 0), 40)],
    "upper_arm.R": [((0, 0, 1), -40)],
    "forearm.R": [((0, 0, 1), -30), ((1, 0, 0), 20)],
    "thigh.L": [((1, 0, 0), 30)],
    "shin.L": [((1, 0, 0), -45)],
    "thigh.R": [((1, 0, 0), -20), ((0, 0, 1), 10)],
    "shin.R": [((1, 0, 0), -20)],
    "foot.L": [((1, 0, 0), 15)],
}


def _axis_angle(axis, degrees):
    return axis_angle(axis, math.radians(degrees))


def _known_rotations(names):
    out = []
    for n in names:
        R = np.eye(3)
        for axis, deg in KNOWN_POSE.get(n, []):
            R = _axis_angle(axis, deg) @ R
        out.append(R)
    return np.array(out)


def _world_joints(arm_io, core_pose, arm_ob, tree):
    heads, tails = arm_io.posed_joints(arm_ob)
    M = np.array(arm_ob.matrix_world)
    J = np.zeros((tree.n_joints, 3))
    J[tree.head_joint] = heads @ M[:3, :3].T + M[:3, 3]
    J[tree.tail_joint] = tails @ M[:3, :3].T + M[:3, 3]
    return J


def _photo_camera(scene, size):
    cam = bpy.data.objects.new("PhotoCam", bpy.data.cameras.new("PhotoCam"))
    scene.collection.objects.link(cam)
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = PHOTO_ORTHO
    cam.data.clip_end = 100.0
    # Looks along +y (at the body's front), turned 20 degrees about the vertical.
    cam.rotation_euler = Euler((math.radians(90), 0.0, math.radians(20)))
    view = np.array(cam.rotation_euler.to_matrix())
    cam.location = (np.array([0.0, 0.0, 0.95]) + 10.0 * view[:, 2]).tolist()
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    bpy.context.view_layer.update()
    return cam


def _project(cam, P, size):
    """Camera-frame coordinates (n, 3) and pixel positions (n, 2) of world points."""
    M = np.array(cam.matrix_world)
    X = (P - M[:3, 3]) @ M[:3, :3]
    px = X[:, :2] / PHOTO_ORTHO * max(size) + 0.5 * np.array(size)
    return X, px


def _make_photo(images, gt_mask, path):
    """A "photograph": a grey figure (the silhouette) on a blue-to-sand gradient."""
    h, w = gt_mask.shape
    t = np.linspace(0.0, 1.0, h)[:, None, None]
    sky = (1 - t) * np.array([0.85, 0.75, 0.55]) + t * np.array([0.35, 0.55, 0.85])
    rgba = np.ones((h, w, 4), dtype=np.float32)
    rgba[..., :3] = np.broadcast_to(sky, (h, w, 3))
    rgba[gt_mask, :3] = np.array([0.25, 0.22, 0.2])
    return images.save_png(rgba, path)


def _subject(ext, name):
    """The posing subject as an armature ``name`` and its capsule body 'Body'
    (not bound yet): (arm_ob, body, owner bone of each body vertex, bone
    names, parents, body vertices)."""
    names, parents, heads, tails, radii = pose_subject.humanoid_skeleton(HEIGHT)
    arm_ob = ext.bridge.armature.new_armature(name, names, parents, heads, tails)
    V, F, owner = pose_subject.capsule_body(heads, tails, radii)
    return arm_ob, ext.bridge.mesh.new_mesh_object("Body", V, F), owner, names, parents, V


@pytest.fixture
def photo_size():
    return PHOTO_SIZE


@pytest.fixture
def arm_transform():
    """Location, Euler rotation (degrees) and uniform scale of the armature object."""
    return None


@pytest.fixture
def case(ext, tmp_path, photo_size, arm_transform):
    """The scene with the posed truth rendered as a photo; the armature back at rest."""
    arm_io = ext.bridge.armature
    mesh_io = ext.bridge.mesh
    core_pose = ext.core.pose
    replace = ext.services.replace
    scene = bpy.context.scene

    arm_ob, body = _subject(ext, "Character")[:2]
    if arm_transform is not None:
        location, degrees, scale = arm_transform
        for ob in (arm_ob, body):
            ob.location = location
            ob.rotation_euler = Euler([math.radians(a) for a in degrees])
            ob.scale = (scale,) * 3
        bpy.context.view_layer.update()
    used = arm_io.bind_mesh(body, arm_ob, 'AUTO')

    order = [b.name for b in arm_ob.data.bones]
    arm_io.apply_pose(arm_ob, _known_rotations(order), names=order)
    tree = replace.joint_tree_of(arm_ob)
    truth_world = _world_joints(arm_io, core_pose, arm_ob, tree)

    cam = _photo_camera(scene, photo_size)
    scene.camera = cam
    gt_mask = ext.bridge.render.render_rgba(scene, flat=True)[..., 3] > 0.5
    photo_path = _make_photo(ext.bridge.images, gt_mask, str(tmp_path / "photo.png"))
    truth_cam, truth_px = _project(cam, truth_world, photo_size)

    # The photograph on an image empty somewhere else, tilted and scaled.
    image_ob = bpy.data.objects.new("Photo", None)
    image_ob.empty_display_type = 'IMAGE'
    image_ob.data = bpy.data.images.load(photo_path)
    image_ob.empty_display_size = 3.0
    image_ob.location = (2.0, 3.0, 1.5)
    image_ob.rotation_euler = Euler((math.radians(70), math.radians(10), math.radians(35)))
    image_ob.scale = (1.5, 1.5, 1.5)
    scene.collection.objects.link(image_ob)
    bpy.context.view_layer.update()

    arm_io.reset_pose(arm_ob)
    return dict(arm_io=arm_io, core_pose=core_pose, replace=replace, images=ext.bridge.images,
                render=ext.bridge.render, mesh_io=mesh_io, scene=scene, arm=arm_ob,
                body=body, image=image_ob, tree=tree, truth_cam=truth_cam, truth_px=truth_px,
                gt_mask=gt_mask, photo_cam=cam, bind_used=used, tmp=tmp_path)


def _place_marks(c, pixels):
    frame = c["replace"].image_frame(c["image"])
    world = frame.to_world(frame.from_pixels(pixels))
    for aliases, p in zip(c["tree"].joint_names, world):
        ob = bpy.data.objects.new(c["replace"].JOINT_PREFIX + aliases[0], None)
        ob.empty_display_size = 0.02
        ob.location = p.tolist()
        c["scene"].collection.objects.link(ob)
    bpy.context.view_layer.update()


def _set_true_signs(c):
    signs = c["core_pose"].depth_signs(c["tree"], c["truth_cam"])
    c["replace"].set_flips_from_signs(c["arm"], c["tree"], signs)


def _run_operator(c, out):
    settings = c["arm"].dmorph_replace
    settings.image = c["image"]
    settings.output = str(out)
    with bpy.context.temp_override(object=c["arm"], active_object=c["arm"]):
        assert bpy.ops.dmorph.replace_render() == {'FINISHED'}


def _joint_error(c):
    """Recovered joints (root-relative, image frame) against the truth (photo camera frame),
    per joint, as a fraction of the height."""
    frame = c["replace"].image_frame(c["image"])
    J = _world_joints(c["arm_io"], c["core_pose"], c["arm"], c["tree"])
    root = c["tree"].root_joint
    got = (J - J[root]) @ frame.axes
    want = c["truth_cam"] - c["truth_cam"][root]
    height = HEIGHT * np.linalg.norm(np.array(c["arm"].matrix_world)[:3, 0])
    return np.linalg.norm(got - want, axis=1) / height


def _iou(c):
    mask = c["render"].render_rgba(c["scene"], flat=True)[..., 3] > 0.5
    gt = c["gt_mask"]
    assert mask.shape == gt.shape
    return float((mask & gt).sum() / (mask | gt).sum())


def test_bind_uses_blender_automatic_weights_headless(case):
    # Bone heat works in the bpy module: every vertex weighted, an Armature modifier.
    assert case["bind_used"] == 'AUTO'
    body, arm = case["body"], case["arm"]
    assert body.parent == arm
    assert [m.type for m in body.modifiers] == ['ARMATURE']
    assert {g.name for g in body.vertex_groups} >= {"forearm.L", "shin.R", "head"}


def test_distance_weights_fallback_binds_and_deforms(ext):
    arm_io = ext.bridge.armature
    vertex_groups = ext.bridge.vertex_groups
    arm_ob, body, owner, names, parents, V = _subject(ext, "Rig")
    assert arm_io.bind_mesh(body, arm_ob, 'DISTANCE') == 'DISTANCE'
    order = [b.name for b in arm_ob.data.bones]
    W = vertex_groups.read_group_weights(body, order)
    # Stored to 1/1000 per group; the Armature modifier divides by the total anyway.
    assert np.allclose(W.sum(axis=0), 1.0, atol=1e-2)
    # Vertices lean most on their own bone or one it joins (the capsules are all caps, and
    # a cap around a joint is as near to both bones); the few others are where capsules
    # overlap (the spine's lower cap reaches between the thighs).
    strongest = [order[k] for k in W.argmax(axis=0)]
    own = 0
    for i, b in enumerate(owner):
        near = {names[b]} | {names[c] for c in np.flatnonzero(parents == b)}
        if parents[b] >= 0:
            near.add(names[parents[b]])
        own += strongest[i] in near
    assert own / len(owner) > 0.93  # measured 95.4%
    # Bending the left knee moves the shin's vertices and leaves the right leg alone.
    R = np.tile(np.eye(3), (len(order), 1, 1))
    R[order.index("shin.L")] = _axis_angle((1, 0, 0), 60)
    arm_io.apply_pose(arm_ob, R, names=order)
    deps = bpy.context.evaluated_depsgraph_get()
    posed = body.evaluated_get(deps).to_mesh()
    P = np.array([v.co for v in posed.vertices])
    body.evaluated_get(deps).to_mesh_clear()
    moved = np.linalg.norm(P - V, axis=1)
    assert moved[owner == names.index("foot.L")].min() > 0.1
    assert moved[owner == names.index("shin.R")].max() < 1e-6


@pytest.mark.parametrize("arm_transform", [None, ((0.1, 0.2, -0.05), (0, 0, 30), 0.9)],
                         ids=["at-origin", "moved-turned-scaled"])
def test_exact_marks_recover_joints_and_silhouette(case, tmp_path, arm_transform, window_manager):
    _place_marks(case, case["truth_px"])
    _set_true_signs(case)
    out = tmp_path / "replaced.png"
    _run_operator(case, out)
    # Pose, render, written: Blender's progress over the run, taken down after.
    assert assert_progress_shown(window_manager.calls, at_least=3)[-1] == 100
    err = _joint_error(case)
    where = 'moved' if arm_transform else 'origin'
    print(f"exact marks ({where}): joint error mean {100 * err.mean():.3f}% "
          f"max {100 * err.max():.3f}% "
          f"of the height")
    assert err.max() < 0.01
    # Posed by rotations only: the bones' rest (edit) positions are untouched.
    names, parents, heads, tails, _ = pose_subject.humanoid_skeleton(HEIGHT)
    skel = case["arm_io"].read_skeleton(case["arm"])
    order = [names.index(n) for n in skel.names]
    assert np.allclose(skel.heads, heads[order], atol=1e-6)
    # The camera looks along the image normal and the render composites at the photo's size.
    cam = case["scene"].camera
    assert cam.name == case["replace"].CAMERA_NAME and cam.data.type == 'ORTHO'
    frame = case["replace"].image_frame(case["image"])
    view = np.array(cam.matrix_world)[:3, :3]
    assert np.allclose(view[:, 2] / np.linalg.norm(view[:, 2]), frame.axes[:, 2], atol=1e-6)
    assert cam.data.background_images[0].image == case["image"].data
    image = bpy.data.images.load(str(out))
    assert tuple(image.size) == PHOTO_SIZE
    iou = _iou(case)
    print(f"exact marks ({'moved' if arm_transform else 'origin'}): silhouette IoU {iou:.4f}")
    assert iou >= 0.95


def _dilate(mask, r):
    out = mask.copy()
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out |= np.roll(np.roll(mask, dy, axis=0), dx, axis=1)
    return out


def test_photo_as_an_orthographic_camera_background(case, tmp_path):
    """The other way in: the photograph behind the camera that took it; marks placed in
    its view at any depth (here, the true joints themselves)."""
    replace = case["replace"]
    cam = case["photo_cam"]
    bg = cam.data.background_images.new()
    bg.image = case["image"].data
    bg.frame_method = 'FIT'
    cam.data.show_background_images = True
    frame = replace.image_frame(cam, case["scene"])
    # Pixel positions of the truth, put back at the camera's mark height.
    marks = frame.to_world(frame.from_pixels(case["truth_px"]), frame.mark_height)
    for aliases, p in zip(case["tree"].joint_names, marks):
        ob = bpy.data.objects.new(replace.JOINT_PREFIX + aliases[0], None)
        ob.location = p.tolist()
        case["scene"].collection.objects.link(ob)
    bpy.context.view_layer.update()
    _set_true_signs(case)
    settings = case["arm"].dmorph_replace
    settings.image = cam
    settings.output = str(tmp_path / "cam.png")
    with bpy.context.temp_override(object=case["arm"], active_object=case["arm"]):
        assert bpy.ops.dmorph.replace_render() == {'FINISHED'}
    case["image"] = cam  # the frame the errors are measured in
    err = _joint_error(case)
    iou = _iou(case)
    print(f"camera background: joint error max {100 * err.max():.3f}%, IoU {iou:.4f}")
    assert err.max() < 0.01 and iou >= 0.95
    # A render size of another shape would move the background under the marks: refused.
    case["scene"].render.resolution_x = 300
    with pytest.raises(replace.ReplaceError, match="shape of the photo"):
        replace.image_frame(cam, case["scene"])


def test_composite_keeps_the_photo_where_the_render_is_empty(case, tmp_path):
    _place_marks(case, case["truth_px"])
    _set_true_signs(case)
    out = tmp_path / "replaced.png"
    _run_operator(case, out)
    image = bpy.data.images.load(str(out))
    composite = case["images"].image_pixels(image)
    photo = case["images"].image_pixels(case["image"].data)
    mask = case["render"].render_rgba(case["scene"], flat=True)[..., 3] > 0.5
    near = _dilate(mask, 2)  # the shaded render is anti-aliased, the mask is not
    far = ~near
    # Away from the character, the photograph comes through (8-bit round trip).
    assert np.abs(composite[far, :3] - photo[far, :3]).max() < 2.5 / 255
    # Inside it, the render replaced the photograph's grey figure.
    inside = mask & case["gt_mask"]
    assert np.abs(composite[inside, :3] - photo[inside, :3]).mean() > 0.1


def _noisy_marks(case, given_scale):
    """Marks moved by 2D noise of 1% of the height (RMS per joint), the true depth
    signs, the mark tolerance twice the noise and, if ``given_scale``, the true scale.

    Returns
    -------
    noise : (J, 2) float array, pixels
    height_px : float
    """
    rng = np.random.default_rng(7)
    px_per_metre = max(PHOTO_SIZE) / PHOTO_ORTHO
    height_px = HEIGHT * px_per_metre
    noise = rng.normal(scale=0.01 * height_px / math.sqrt(2), size=case["truth_px"].shape)
    _place_marks(case, case["truth_px"] + noise)
    _set_true_signs(case)
    settings = case["arm"].dmorph_replace
    settings.tolerance = 2 * 0.01 * height_px
    if given_scale:
        frame = case["replace"].image_frame(case["image"])
        settings.use_scale = True
        settings.scale = px_per_metre * frame.extent[0] / frame.pixels[0]
    return noise, height_px


@pytest.mark.parametrize("given_scale", [False, True], ids=["smallest-scale", "given-scale"])
def test_noisy_marks_stay_close(case, given_scale):
    """Marks moved by noise of 1% of the height (RMS length of the 2D error per joint),
    the mark tolerance set to twice that; the scale the likeliest or the true one, then
    the whole skeleton refined (core.pose.refine)."""
    noise, height_px = _noisy_marks(case, given_scale)
    _run_operator(case, case["tmp"] / "noisy.png")
    err = _joint_error(case)
    iou = _iou(case)
    noise_rms = float(np.sqrt((noise ** 2).sum(axis=1).mean()) / height_px)
    print(f"noisy marks, {'given' if given_scale else 'smallest'} scale (2D noise RMS "
          f"{100 * noise_rms:.2f}% of the height): joint error mean {100 * err.mean():.3f}% "
          f"max {100 * err.max():.3f}%, IoU {iou:.4f}")
    # Measured with the refinement: mean 3.21% / 2.84%, max 6.5% / 5.6%, IoU 0.887 / 0.891
    # (Taylor alone: mean 4.26% / 3.99%, max 8.9% / 9.5%, IoU 0.827 / 0.884).
    assert err.mean() < 0.04
    assert err.max() < 0.08
    assert iou >= 0.85


def test_noisy_marks_against_an_oracle(case, monkeypatch):
    """The floor under the noisy case: the operator's own least-squares fit
    (core.pose.refine) started from the true pose at the true scale, which no user
    has, on the same noisy marks. Measured: both settle in the same minimum, joint
    error mean 2.83% of the height, IoU 0.891. So at 1% noise neither the 1% joint
    error nor IoU 0.95 is in the marks: the fit that best explains them is that far
    from the truth, and only a prior on poses could do better."""
    _noisy_marks(case, given_scale=True)
    _run_operator(case, case["tmp"] / "ours.png")
    ours_err, ours_iou = _joint_error(case), _iou(case)

    core_pose, tree = case["core_pose"], case["tree"]
    truth = case["truth_cam"] - case["truth_cam"][tree.root_joint]
    # In the armature's units: the operator's scale maps them to the image plane.
    truth = truth / np.linalg.norm(np.array(case["arm"].matrix_world)[:3, 0])

    calls = []

    def oracle(tree, marks, signs, scale=None, tolerance=0.0, **_):
        calls.append(scale)
        segments = truth[tree.segment_end] - truth[tree.segment_start]
        start = core_pose.Reconstruction(
            joints=truth.copy(), scale=float(scale), depths=segments[:, 2],
            signs=np.asarray(signs, dtype=float), slack=np.zeros(len(segments)),
            root_point=np.asarray(marks)[tree.root_joint].copy())
        return core_pose.refine(tree, marks, start)

    monkeypatch.setattr(core_pose, "reconstruct", oracle)
    _run_operator(case, case["tmp"] / "oracle.png")
    best_err, best_iou = _joint_error(case), _iou(case)
    assert len(calls) == 1
    print(f"noisy marks, given scale: ours mean {100 * ours_err.mean():.2f}% IoU {ours_iou:.4f}; "
          f"oracle mean {100 * best_err.mean():.2f}% IoU {best_iou:.4f}")
    assert best_err.mean() > 0.01 and best_iou < 0.95  # the goals are below the floor
    assert ours_err.mean() < 1.05 * best_err.mean()
    assert ours_iou > best_iou - 0.01


def test_missing_marks_are_listed_and_refused(case):
    _place_marks(case, case["truth_px"])
    replace = case["replace"]
    bpy.data.objects.remove(bpy.data.objects["joint.forearm.L.tail"])
    assert replace.missing_marks(case["arm"]) == ["forearm.L.tail"]
    case["arm"].dmorph_replace.image = case["image"]
    with bpy.context.temp_override(object=case["arm"], active_object=case["arm"]):
        with pytest.raises(RuntimeError, match="forearm.L.tail"):
            bpy.ops.dmorph.replace_pose()
    assert "forearm.L.tail" in case["arm"].dmorph_replace.status
    # Add Missing Marks drops exactly the missing one, on the image plane.
    with bpy.context.temp_override(object=case["arm"], active_object=case["arm"]):
        bpy.ops.dmorph.replace_add_marks()
    added = bpy.data.objects["joint.forearm.L.tail"]
    frame = replace.image_frame(case["image"])
    offset = (np.array(added.location) - frame.origin) @ frame.axes[:, 2]
    assert abs(offset) < 1e-6
    assert replace.missing_marks(case["arm"]) == []


def test_given_scale_too_small_is_refused(case):
    _place_marks(case, case["truth_px"])
    settings = case["arm"].dmorph_replace
    settings.image = case["image"]
    settings.use_scale = True
    settings.scale = 0.1
    with bpy.context.temp_override(object=case["arm"], active_object=case["arm"]):
        with pytest.raises(RuntimeError, match="infeasible"):
            bpy.ops.dmorph.replace_pose()


def test_unevenly_scaled_armature_is_refused(case):
    _place_marks(case, case["truth_px"])
    case["arm"].scale = (1.0, 2.0, 1.0)
    bpy.context.view_layer.update()
    with pytest.raises(case["replace"].ReplaceError, match="scaled unevenly"):
        case["replace"].pose_from_marks(case["arm"], case["image"])


def test_flipping_a_sign_moves_that_limb_in_depth(case):
    _place_marks(case, case["truth_px"])
    _set_true_signs(case)
    arm = case["arm"]
    arm.dmorph_replace.image = case["image"]
    with bpy.context.temp_override(object=arm, active_object=arm):
        bpy.ops.dmorph.replace_pose()
    before = _joint_error(case)
    pb = arm.pose.bones["forearm.L"]
    pb.dmorph_flip_depth = not pb.dmorph_flip_depth
    with bpy.context.temp_override(object=arm, active_object=arm):
        bpy.ops.dmorph.replace_pose()
    after = _joint_error(case)
    j = case["tree"].tail_joint[[b.name for b in arm.data.bones].index("forearm.L")]
    assert after[j] > before[j] + 0.02
    others = np.delete(np.arange(len(after)), j)
    assert np.allclose(after[others], before[others], atol=1e-6)


def test_panel_lists_missing_joints_and_sign_toggles(case):
    import types

    _place_marks(case, case["truth_px"])
    bpy.data.objects.remove(bpy.data.objects["joint.head.tail"])
    arm = case["arm"]
    arm.dmorph_replace.image = case["image"]
    log = []
    context = types.SimpleNamespace(object=arm, scene=case["scene"])
    bpy.types.VIEW3D_PT_dmorph_replace.draw(types.SimpleNamespace(layout=RecordingLayout(log)),
                                            context)
    labels = [text for kind, text in log if kind == "label"]
    assert any(t.startswith(f"Joints: {case['tree'].n_joints - 1} of") for t in labels)
    drawn = {text for _, text in log}
    assert {"dmorph_flip_depth", "dmorph_flip_head_depth", "dmorph.replace_render",
            "dmorph.replace_add_marks", "dmorph.bind_mesh", "dmorph.drive_depth",
            "image"} <= drawn


def _cat_head(core_pose, heads, tails, names):
    """The made cat's head (core.primitives.creature), cut at the neck, turned to face -y
    and sat on the humanoid's head bone: (V, F)."""
    from deformation_morph.core import primitives

    V, F = primitives.creature(primitives.CAT)
    keep = (V[F][:, :, 0] > 0.78).all(axis=1)      # faces of the head and ears
    F = F[keep]
    used = np.unique(F)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(len(used))
    V, F = V[used], remap[F]
    V = V - np.array([V[:, 0].min(), 0.0, V[:, 2].min()])   # the neck cut at the origin
    turn = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # +x -> -y
    i = names.index("head")
    return (V @ turn.T) * 1.15 + heads[i] + np.array([0.0, 0.08, -0.04]), F


@pytest.mark.skipif(not os.environ.get("DMORPH_WRITE_DOCS"), reason="set DMORPH_WRITE_DOCS=1")
@pytest.mark.parametrize("photo_size", [(288, 360)])
def test_write_docs_image(case):
    """docs/replace.png: the photograph, and a cat-headed character rendered over it."""
    _place_marks(case, case["truth_px"])
    _set_true_signs(case)
    arm_io, core_pose = case["arm_io"], case["core_pose"]
    mesh_io = case["mesh_io"]
    names, parents, heads, tails, radii = pose_subject.humanoid_skeleton(HEIGHT)
    # The character: the capsule body without its head capsule, and the cat's head.
    case["body"].hide_render = True
    V, F, owner = pose_subject.capsule_body(heads, tails, radii)
    head = names.index("head")
    F = F[owner[F[:, 0]] != head]
    body = mesh_io.new_mesh_object("Character Body", V, F)
    arm_io.bind_mesh(body, case["arm"], 'AUTO')
    HV, HF = _cat_head(core_pose, heads, tails, names)
    cat = mesh_io.new_mesh_object("Cat Head", HV, HF)
    order = [b.name for b in case["arm"].data.bones]
    arm_io.bind_rigid(cat, case["arm"], np.full(len(HV), order.index("head")))
    skin = bpy.data.materials.new("Suit")
    skin.diffuse_color = (0.25, 0.4, 0.75, 1.0)
    fur = bpy.data.materials.new("Fur")
    fur.diffuse_color = (0.95, 0.55, 0.2, 1.0)
    body.data.materials.append(skin)
    cat.data.materials.append(fur)
    replace = case["replace"]
    result = replace.pose_from_marks(case["arm"], case["image"], objects=case["scene"].objects)
    replace.place_camera(case["scene"], result)
    composite, _ = replace.render_over_image(case["scene"], case["image"],
                                             str(case["tmp"] / "c.png"))
    photo = case["images"].image_pixels(case["image"].data)
    gap = np.ones((photo.shape[0], 6, 4), dtype=np.float32)
    case["images"].save_png(np.concatenate([photo, gap, composite], axis=1),
                            str(REPO / "docs" / "replace.png"))
