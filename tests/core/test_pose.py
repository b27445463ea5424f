# SPDX-License-Identifier: GPL-3.0-or-later
"""core.pose: Taylor's scaled orthographic reconstruction, joints of a bone
tree, rotations for posing, on made skeletons whose answer is known."""

import dataclasses

import numpy as np
import pytest

import pose_subject
from deformation_morph.core import pose
from deformation_morph.core.rotation import axis_angle
from deformation_morph.core.skeleton import Pose, Skeleton, pose_rotations, posed_joints


def rest_frames(heads, tails):
    """A rest frame per bone, y along the bone (what Blender's matrix_local holds)."""
    out = []
    for h, t in zip(heads, tails):
        y = (t - h) / np.linalg.norm(t - h)
        ref = np.array([0.0, 0.0, 1.0]) if abs(y[2]) < 0.9 else np.array([0.0, -1.0, 0.0])
        x = np.cross(y, ref)
        x /= np.linalg.norm(x)
        out.append(np.stack([x, y, np.cross(x, y)], axis=1))
    return np.array(out)


def random_pose(seed, n, in_plane_spine=True, max_angle=0.7):
    rng = np.random.default_rng(seed)
    local = np.array([axis_angle(rng.normal(size=3), rng.uniform(0, max_angle))
                      for _ in range(n)])
    if in_plane_spine:
        # hips turn about their own vertical axis, spine unbent: one segment in the image plane
        local[0] = axis_angle([0, 1, 0], rng.uniform(-1, 1))
        local[1] = np.eye(3)
    return local


@pytest.fixture
def humanoid():
    names, parents, heads, tails, radii = pose_subject.humanoid_skeleton(1.8)
    R = rest_frames(heads, tails)
    tree = pose.joint_tree(names, parents, heads, tails)
    return dict(names=names, parents=parents, heads=heads, tails=tails, R=R, tree=tree,
                skeleton=Skeleton(names, parents, heads, tails, R))


def posed_camera_joints(h, local):
    """Joints of a posed humanoid seen from the front: x right, y up, z toward the viewer."""
    H, T, _ = posed_joints(h["skeleton"], Pose(local))
    tree = h["tree"]
    J = np.zeros((tree.n_joints, 3))
    J[tree.head_joint] = H
    J[tree.tail_joint] = T
    # Blender's front view looks along +y: image x = x, image y = z, toward viewer = -y.
    cam = np.stack([J[:, 0], J[:, 2], -J[:, 1]], axis=1)
    return cam - cam[tree.root_joint]


def test_joint_tree_of_the_humanoid(humanoid):
    tree = humanoid["tree"]
    b = len(humanoid["names"])
    # Heads on a parent's tail share that joint; thighs and shoulders are offset.
    assert tree.n_joints == b + 1 + 4
    assert len(tree.segment_length) == b + 4
    assert tree.segment_is_offset.sum() == 4
    offset_bones = {tree.bone_names[i] for i in tree.segment_bone[tree.segment_is_offset]}
    assert offset_bones == {"thigh.L", "thigh.R", "shoulder.L", "shoulder.R"}
    assert ("shoulder.L.tail", "upper_arm.L.head") in tree.joint_names
    # Walking order: every segment starts at the root or at an earlier segment's end.
    seen = {tree.root_joint}
    for a, e in zip(tree.segment_start, tree.segment_end):
        assert a in seen
        seen.add(e)
    assert seen == set(range(tree.n_joints))
    # Offset lengths are the rest distances.
    thigh = humanoid["names"].index("thigh.L")
    i = np.flatnonzero(tree.segment_is_offset & (tree.segment_bone == thigh))[0]
    assert np.isclose(tree.segment_length[i], np.hypot(0.10, 0.03))


@pytest.mark.parametrize("seed", range(6))
def test_exact_marks_recover_the_pose(humanoid, seed):
    tree = humanoid["tree"]
    cam = posed_camera_joints(humanoid, random_pose(seed, len(humanoid["names"])))
    s_true = 37.5
    points = cam[:, :2] * s_true + np.array([120.0, -40.0])
    signs = pose.depth_signs(tree, cam)
    rec = pose.reconstruct(tree, points, signs)
    # The spine lies in the image plane, so Taylor's smallest scale is the true one.
    assert rec.scale == pytest.approx(s_true, rel=1e-9)
    # sqrt(l² - d²/s²) of an in-plane segment turns rounding (1e-16) into ~1e-8.
    assert np.abs(rec.joints - cam).max() < 1e-6 * 1.8
    assert np.allclose(np.abs(rec.depths), np.abs(cam[tree.segment_end, 2]
                                                   - cam[tree.segment_start, 2]))


def test_given_scale_recovers_any_pose(humanoid):
    # No segment in the image plane: the smallest scale underestimates, the true one is exact.
    tree = humanoid["tree"]
    cam = posed_camera_joints(humanoid, random_pose(3, len(humanoid["names"]),
                                                    in_plane_spine=False))
    points = cam[:, :2] * 2.0
    signs = pose.depth_signs(tree, cam)
    exact = pose.reconstruct(tree, points, signs, scale=2.0)
    assert np.abs(exact.joints - cam).max() < 1e-6
    flat = pose.reconstruct(tree, points, signs, refine=False)
    assert flat.scale < 2.0
    assert flat.slack.min() == 0.0  # the smallest scale puts one segment in the plane


def test_flipping_one_sign_mirrors_that_segment_only(humanoid):
    tree = humanoid["tree"]
    cam = posed_camera_joints(humanoid, random_pose(1, len(humanoid["names"])))
    signs = pose.depth_signs(tree, cam)
    i = tree.bone_names.index("forearm.L")
    k = np.flatnonzero((tree.segment_bone == i) & ~tree.segment_is_offset)[0]
    flipped = signs.copy()
    flipped[k] *= -1
    a = pose.reconstruct(tree, cam[:, :2], signs)
    b = pose.reconstruct(tree, cam[:, :2], flipped)
    end = tree.segment_end[k]
    assert np.isclose(b.joints[end, 2] - b.joints[tree.segment_start[k], 2], -a.depths[k])
    others = np.delete(np.arange(tree.n_joints), end)
    assert np.allclose(a.joints[others], b.joints[others])


def test_noise_of_one_percent_of_the_height_taylor_alone(humanoid):
    """Taylor's closed form alone (refine=False). Measured, not ideal: depth is
    ill-conditioned for segments near the image plane,
    so 2D noise of 1% of the height gives a few % of 3D error; the tolerance keeps the
    short segments from inflating the scale."""
    tree = humanoid["tree"]
    errors, errors_taylor = [], []
    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        cam = posed_camera_joints(humanoid, random_pose(seed, len(humanoid["names"])))
        signs = pose.depth_signs(tree, cam)
        noisy = cam[:, :2] + rng.normal(scale=0.018 / np.sqrt(2), size=(tree.n_joints, 2))
        rec = pose.reconstruct(tree, noisy, signs, tolerance=0.036, refine=False)
        errors.append(np.linalg.norm(rec.joints - cam, axis=1).mean() / 1.8)
        taylor = pose.reconstruct(tree, noisy, signs, refine=False)
        errors_taylor.append(np.linalg.norm(taylor.joints - cam, axis=1).mean() / 1.8)
    print(f"1% noise: mean joint error {100 * np.mean(errors):.2f}% of the height with a "
          f"2% tolerance, {100 * np.mean(errors_taylor):.2f}% with Taylor's bare scale")
    assert np.mean(errors) < 0.05
    assert np.mean(errors) < np.mean(errors_taylor)


def noisy_cases(humanoid, seeds, noise=0.01):
    """(truth (J, 3), noisy marks (J, 2), true signs) per seed: 2D noise of ``noise`` of the
    height (RMS length of the 2D error per joint)."""
    tree = humanoid["tree"]
    for seed in seeds:
        rng = np.random.default_rng(100 + seed)
        cam = posed_camera_joints(humanoid, random_pose(seed, len(humanoid["names"])))
        noisy = cam[:, :2] + rng.normal(scale=noise * 1.8 / np.sqrt(2), size=(tree.n_joints, 2))
        yield cam, noisy, pose.depth_signs(tree, cam)


def test_refinement_of_noisy_marks_beats_taylor(humanoid):
    """The default: the likeliest scale, then the whole rigid skeleton fitted to all the
    marks. Measured on these 20 poses: mean joint error 3.77% of the height (Taylor with
    the same tolerance 4.38%), worst joint 15.6% (18.3%). Depth near the image plane
    stays ill-conditioned (a segment of length l whose image is off by e has its depth
    off by about sqrt(2 l e)), so the issue's 1% is out of reach at this noise."""
    tree = humanoid["tree"]
    refined, taylor, worst_refined, worst_taylor = [], [], [], []
    for cam, noisy, signs in noisy_cases(humanoid, range(20)):
        rec = pose.reconstruct(tree, noisy, signs, tolerance=0.036)
        start = pose.reconstruct(tree, noisy, signs, tolerance=0.036, refine=False)
        assert rec.refined and not start.refined
        e = np.linalg.norm(rec.joints - cam, axis=1) / 1.8
        e0 = np.linalg.norm(start.joints - cam, axis=1) / 1.8
        refined.append(e.mean())
        taylor.append(e0.mean())
        worst_refined.append(e.max())
        worst_taylor.append(e0.max())
        # Rigid bones: every segment keeps its length, the root stays at the origin.
        lengths = np.linalg.norm(rec.joints[tree.segment_end] - rec.joints[tree.segment_start],
                                 axis=1)
        assert np.allclose(lengths, tree.segment_length, rtol=1e-9)
        assert np.allclose(rec.joints[tree.root_joint], 0.0)
        # The fitted projection stays near the marks (noise 0.018 per joint).
        fitted = rec.scale * rec.joints[:, :2] + rec.root_point
        assert np.allclose(np.linalg.norm(fitted - noisy, axis=1), rec.reprojection)
        assert np.sqrt(np.mean(rec.reprojection ** 2)) < 0.018
    print(f"1% noise: mean joint error {100 * np.mean(refined):.2f}% refined, "
          f"{100 * np.mean(taylor):.2f}% Taylor; worst {100 * np.max(worst_refined):.2f}% "
          f"against {100 * np.max(worst_taylor):.2f}%")
    assert np.mean(refined) < 0.04
    assert np.mean(refined) < 0.9 * np.mean(taylor)
    assert np.max(worst_refined) < 0.17


def test_what_the_marks_cannot_tell_the_floor_at_one_percent_noise(humanoid):
    """How close any fit to the marks alone can come: the same least-squares fit
    started from the *true* pose with the *true* scale (an oracle no user has) settles
    where the noisy marks put it. Measured on these 20 poses: oracle 2.24% of the
    height, ours given the true scale 2.34%, ours with the likeliest scale 3.77%; the
    error within the image plane alone is 1.2%. So the issue's 1% at 1% noise needs
    knowledge beyond the marks (a prior on poses), and the refinement is within a
    few % of the oracle once the scale is right."""
    tree = humanoid["tree"]
    oracle, given = [], []
    for cam, noisy, signs in noisy_cases(humanoid, range(20)):
        segments = cam[tree.segment_end] - cam[tree.segment_start]
        truth = pose.Reconstruction(joints=cam.copy(), scale=1.0, depths=segments[:, 2],
                                    signs=signs, slack=np.zeros(len(signs)),
                                    root_point=np.zeros(2))
        best = pose.refine(tree, noisy, truth)
        oracle.append(np.linalg.norm(best.joints - cam, axis=1).mean() / 1.8)
        # Taylor with the true scale (every segment allowed into the image plane).
        ours = pose.reconstruct(tree, noisy, signs, scale=1.0, tolerance=np.inf)
        given.append(np.linalg.norm(ours.joints - cam, axis=1).mean() / 1.8)
    print(f"1% noise: oracle fit {100 * np.mean(oracle):.2f}% of the height, ours with the "
          f"true scale {100 * np.mean(given):.2f}%")
    assert np.mean(given) < 1.1 * np.mean(oracle)
    # The floor itself: well above 1%, so the goal is beyond the information in the marks.
    assert np.mean(oracle) > 0.015


def test_likeliest_scale_is_nearer_the_truth(humanoid):
    """Taylor's smallest scale is set by the worst noisy segment; the marginal likelihood
    (every direction integrated out) uses all of them. Measured: mean |s - 1| 0.031
    against 0.052 for the smallest scale with a 2-sigma tolerance."""
    tree = humanoid["tree"]
    ours, smallest = [], []
    for cam, noisy, signs in noisy_cases(humanoid, range(20)):
        ours.append(abs(pose.likeliest_scale(tree, noisy, noise=0.018) - 1.0))
        smallest.append(abs(pose.smallest_scale(tree, noisy, tolerance=0.036) - 1.0))
    print(f"scale error: likeliest {np.mean(ours):.4f}, smallest {np.mean(smallest):.4f}")
    assert np.mean(ours) < 0.8 * np.mean(smallest)
    # No noise: Taylor's scale.
    cam, _, _ = next(noisy_cases(humanoid, [0]))
    assert pose.likeliest_scale(tree, cam[:, :2], noise=0.0) == pose.smallest_scale(tree,
                                                                                 cam[:, :2])


def test_refinement_keeps_exact_marks_and_honours_the_signs(humanoid):
    tree = humanoid["tree"]
    cam = posed_camera_joints(humanoid, random_pose(2, len(humanoid["names"])))
    signs = pose.depth_signs(tree, cam)
    rec = pose.reconstruct(tree, cam[:, :2], signs)
    assert rec.refined and np.abs(rec.joints - cam).max() < 1e-6 * 1.8
    # Noisy marks: the depths keep the given signs wherever they are not tiny.
    for cam, noisy, signs in noisy_cases(humanoid, range(5)):
        rec = pose.reconstruct(tree, noisy, signs, tolerance=0.036)
        wrong = rec.signs * rec.depths < 0
        assert np.all(np.abs(rec.depths[wrong]) < 0.02)
    # A tree made by hand without rest joints is not refined.
    bare = dataclasses.replace(tree, rest_joints=None)
    assert not pose.reconstruct(bare, noisy, signs, tolerance=0.036).refined
    with pytest.raises(pose.PoseError, match="rest joints"):
        pose.refine(bare, noisy, pose.reconstruct(bare, noisy, signs))


def test_clear_errors(humanoid):
    tree = humanoid["tree"]
    cam = posed_camera_joints(humanoid, random_pose(0, len(humanoid["names"])))
    marks = {aliases[-1]: p for aliases, p in zip(tree.joint_names, cam[:, :2])}
    # Any alias marks a joint.
    assert np.allclose(pose.gather_points(tree, marks), cam[:, :2])
    del marks["head.tail"], marks["foot.R.tail"]
    with pytest.raises(pose.MissingJointsError, match="head.tail") as info:
        pose.gather_points(tree, marks)
    assert sorted(info.value.missing) == ["foot.R.tail", "head.tail"]
    with pytest.raises(pose.PoseError, match=r"infeasible.*needs s >="):
        pose.reconstruct(tree, cam[:, :2], scale=0.5)
    names, parents, heads, tails = (humanoid[k] for k in ("names", "parents", "heads", "tails"))
    zero = tails.copy()
    zero[3] = heads[3]
    with pytest.raises(pose.PoseError, match="zero length.*neck"):
        pose.joint_tree(names, parents, heads, zero)
    two_roots = parents.copy()
    two_roots[5] = -1
    with pytest.raises(pose.PoseError, match="exactly one root"):
        pose.joint_tree(names, two_roots, heads, tails)
    with pytest.raises(pose.PoseError, match="coincide"):
        pose.reconstruct(tree, np.zeros((tree.n_joints, 2)))


def test_any_tree_a_branching_chain():
    # A small non-humanoid tree: a root with three branches of different depths.
    names = ["root", "a1", "a2", "b1", "c1", "c2", "c3"]
    parents = np.array([-1, 0, 1, 0, 0, 4, 5])
    heads = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 2], [0.3, 0, 0.5], [0, 0, 1],
                      [1, 0, 1], [2, 0, 1]], dtype=float)
    tails = np.array([[0, 0, 1], [0, 0, 2], [0, 0, 3], [1, 0, 0.5], [1, 0, 1],
                      [2, 0, 1], [2, 0, 2]], dtype=float)
    tree = pose.joint_tree(names, parents, heads, tails)
    R = rest_frames(heads, tails)
    local = random_pose(5, len(names), in_plane_spine=False, max_angle=1.0)
    local[0] = np.eye(3)
    H, T, _ = posed_joints(Skeleton(names, parents, heads, tails, R), Pose(local))
    J = np.zeros((tree.n_joints, 3))
    J[tree.head_joint], J[tree.tail_joint] = H, T
    J -= J[tree.root_joint]
    rec = pose.reconstruct(tree, J[:, :2] * 3.0, pose.depth_signs(tree, J), scale=3.0)
    assert np.abs(rec.joints - J).max() < 1e-6


@pytest.mark.parametrize("seed", range(4))
def test_rotations_reproduce_the_joints(humanoid, seed):
    h = humanoid
    local = random_pose(seed, len(h["names"]), in_plane_spine=False, max_angle=1.2)
    H, T, Q = posed_joints(h["skeleton"], Pose(local))
    got, Qgot = pose_rotations(h["skeleton"], H, T)
    H2, T2, _ = posed_joints(h["skeleton"], Pose(got))
    assert np.abs(H2 - H).max() < 1e-9 and np.abs(T2 - T).max() < 1e-9
    # Rotations are proper.
    assert np.allclose(np.einsum("bij,bkj->bik", got, got), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(got), 1.0)
    # Where offset children pin the twist (hips, chest), the full rotation is recovered.
    for name in ("hips", "chest"):
        i = h["names"].index(name)
        assert np.allclose(Qgot[i], Q[i], atol=1e-9)


def test_a_single_bone_swings_minimally(humanoid):
    # Forearm alone moved: its local rotation axis is perpendicular to the bone (no twist).
    h = humanoid
    i = h["names"].index("forearm.L")
    H, T = h["heads"].copy(), h["tails"].copy()
    T[i] = H[i] + np.array([0.0, -0.26, 0.0])  # point forward instead of sideways
    local, _ = pose_rotations(h["skeleton"], H, T)
    others = np.delete(np.arange(len(local)), i)
    assert np.allclose(local[others], np.eye(3), atol=1e-12)
    w, v = np.linalg.eig(local[i])
    axis = np.real(v[:, np.argmin(np.abs(w - 1))])
    assert abs(axis @ np.array([0.0, 1.0, 0.0])) < 1e-9  # y is the bone in its own frame
    assert np.isclose(np.degrees(np.arccos((np.trace(local[i]) - 1) / 2)), 90.0)


def test_capsule_body_is_closed_and_outward(humanoid):
    V, F, owner = pose_subject.capsule_body(humanoid["heads"], humanoid["tails"],
                                            np.full(len(humanoid["names"]), 0.05))
    assert owner.max() == len(humanoid["names"]) - 1 and len(owner) == len(V)
    # Closed: every edge used twice, once each way.
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    keys = set(map(tuple, e))
    assert len(keys) == len(e) and all((b, a) in keys for a, b in keys)
    # Outward: positive signed volume per capsule.
    for b in range(len(humanoid["names"])):
        f = F[owner[F[:, 0]] == b]
        vol = np.einsum("ij,ij->i", V[f[:, 0]], np.cross(V[f[:, 1]], V[f[:, 2]])).sum() / 6
        assert vol > 0
