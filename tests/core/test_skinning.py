# SPDX-License-Identifier: GPL-3.0-or-later
"""core.skinning: LBS, forward kinematics and articulated fitting to depth frames.

The fitting tests make a depth sequence of the made humanoid in a known
animation (tests/drive_sequence.py: numpy z-buffer, 16-bit PNG in mm), read
it back through the real reader and require, on every frame, a mean
joint-angle error under 5° and a mean point-to-surface distance under 1% of
the body's height."""

import numpy as np
import pytest

import drive_sequence
from deformation_morph.core import depth as core_depth
from deformation_morph.core import humanoid, skinning
from deformation_morph.core.rotation import euler_xyz_to_matrix, matrix_to_euler_xyz, rotvec_to_matrix
from deformation_morph.core.skeleton import Pose, Skeleton, SkeletonError, forward_kinematics
from deformation_morph.core.closest import SurfaceQuery


def test_euler_and_axis_angle():
    rng = np.random.default_rng(0)
    e = rng.uniform(-1.4, 1.4, size=(50, 3))
    R = euler_xyz_to_matrix(e)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(matrix_to_euler_xyz(R), e, atol=1e-10)
    # XYZ order: X applied first, R = Rz Ry Rx.
    Rx, Ry, Rz = (rotvec_to_matrix(np.eye(3)[i] * a) for i, a in enumerate(e[0]))
    np.testing.assert_allclose(R[0], Rz @ Ry @ Rx, atol=1e-12)


def test_rest_pose_is_identity_and_children_turn_about_their_heads():
    model = humanoid.humanoid(0.6)
    sk = model.skeleton
    np.testing.assert_allclose(model.posed(Pose.rest(sk)), model.V_rest, atol=1e-12)
    pose = Pose.rest(sk)
    k = sk.index("forearm.L")
    pose.rotations[k] = euler_xyz_to_matrix([0, 0, -1.0])
    G, _ = forward_kinematics(sk, pose)
    G0, _ = forward_kinematics(sk, Pose.rest(sk))
    np.testing.assert_allclose(G[k, :3, 3], G0[k, :3, 3], atol=1e-12)  # the elbow stays put
    hand = sk.index("hand.L")
    assert np.linalg.norm(G[hand, :3, 3] - G0[hand, :3, 3]) > 0.1  # the hand swings with it
    # Vertices wholly on the upper arm do not move.
    V = model.posed(pose)
    upper = model.weights[:, sk.index("upper_arm.L")] > 0.999
    np.testing.assert_allclose(V[upper], model.V_rest[upper], atol=1e-12)
    # Root translation moves everything.
    pose.translation = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(model.posed(pose)[upper], model.V_rest[upper] + [0.1, 0.2, 0.3],
                               atol=1e-12)


def test_bad_skeletons_and_weights_are_refused():
    sk = humanoid.humanoid_skeleton()
    with pytest.raises(SkeletonError, match="must come before"):
        Skeleton.from_rest(["a", "b"], [1, -1], np.tile(np.eye(4), (2, 1, 1)), [1, 1])
    with pytest.raises(skinning.SkinningError, match="weights have shape"):
        skinning.SkinnedModel(np.zeros((4, 3)), np.array([[0, 1, 2]]), np.ones((4, 3)), sk)
    with pytest.raises(skinning.SkinningError, match="no bone weight"):
        skinning.SkinnedModel(np.zeros((2, 3)), np.array([[0, 1, 1]]), np.zeros((2, 16)), sk)


def _fit_and_measure(tmp_path, model, poses, **noise):
    view = drive_sequence.view()
    paths = drive_sequence.write_sequence(tmp_path, model, poses, **noise)
    frames = []
    for path in paths:
        d = core_depth.read_depth_png(path)  # the real reader
        frame = view.frame(d, near=0.5, far=6.0, threshold=noise.get("background", 10.0) - 0.1)
        frame["visibility"] = view.visibility(model.F)
        frames.append(frame)
    done = []
    fitted, reports = skinning.fit_sequence(model, frames, Pose.rest(model.skeleton),
                                            progress=lambda i, r: done.append(i))
    assert done == list(range(1, len(poses) + 1))
    angle, distance = [], []
    for pose, truth, frame in zip(fitted, poses, frames):
        angle.append(np.degrees(skinning.joint_angle_errors(pose, truth)).mean())
        surface = SurfaceQuery(model.posed(pose), model.F)
        distance.append(surface.distances(frame["points"]).mean() / model.height)
    return np.array(angle), np.array(distance), fitted, reports


def test_fit_recovers_a_known_animation_from_depth_pngs(tmp_path):
    model = humanoid.humanoid(0.8)
    poses = humanoid.walk_animation(model.skeleton, 8)
    angle, distance, fitted, reports = _fit_and_measure(tmp_path, model, poses)
    print("mean joint-angle error per frame (deg):", np.round(angle, 2))
    print("mean point-to-surface distance per frame (% of height):", np.round(100 * distance, 3))
    assert np.all(angle < 5.0)
    assert np.all(distance < 0.01)
    # The motion was really there to recover: the last frame is far from the rest pose.
    assert np.degrees(skinning.joint_angle_errors(poses[-1], poses[0])).max() > 40
    for pose, truth in zip(fitted, poses):
        assert np.linalg.norm(pose.translation - truth.translation) < 0.01 * model.height


def test_fit_with_noise_missing_pixels_and_a_wall_behind(tmp_path):
    model = humanoid.humanoid(0.8)
    poses = humanoid.walk_animation(model.skeleton, 6)
    angle, distance, _, _ = _fit_and_measure(tmp_path, model, poses, noise=0.004, dropout=0.15,
                                             seed=3, background=4.5)
    print("noisy: angle (deg)", np.round(angle, 2), "distance (%)", np.round(100 * distance, 3))
    assert np.all(angle < 5.0)
    assert np.all(distance < 0.01)


def test_joint_limits_hold_and_locked_axes_stay_locked(tmp_path):
    model = humanoid.humanoid(0.6)
    sk = model.skeleton
    # Ask for a knee bent the wrong way (forwards): the hinge limit keeps it at >= 0.
    truth = Pose.rest(sk)
    truth.rotations[sk.index("shin.L")] = euler_xyz_to_matrix([-0.3, 0, 0])
    free = humanoid.humanoid(0.6, limits=False)
    view = drive_sequence.view()
    frame = view.frame(view.render(free.posed(truth), free.F))
    pose, _ = skinning.fit_pose(model, frame["points"], Pose.rest(sk),
                                point_normals=frame["point_normals"],
                                visibility=view.visibility(model.F))
    euler = matrix_to_euler_xyz(pose.rotations)
    lim = sk.limits
    limited = np.isfinite(lim[..., 0])
    assert np.all(euler[limited] >= lim[..., 0][limited] - 1e-9)
    assert np.all(euler[limited] <= lim[..., 1][limited] + 1e-9)
    knee = sk.index("shin.L")
    np.testing.assert_allclose(euler[knee, 1:], 0.0, atol=1e-9)


def test_cancel_between_frames_keeps_the_frames_done(tmp_path):
    model = humanoid.humanoid(0.6)
    poses = humanoid.walk_animation(model.skeleton, 4)
    view = drive_sequence.view()
    frames = [dict(view.frame(view.render(model.posed(p), model.F)),
                   visibility=view.visibility(model.F)) for p in poses]
    asked = []

    def cancel():
        asked.append(1)
        return len(asked) > 2

    with pytest.raises(skinning.FitCancelled) as info:
        skinning.fit_sequence(model, frames, cancel=cancel)
    assert len(info.value.poses) == 2


def test_an_empty_frame_is_an_error():
    model = humanoid.humanoid(0.6)
    with pytest.raises(skinning.SkinningError, match="only 3 depth points"):
        skinning.fit_pose(model, np.zeros((3, 3)), Pose.rest(model.skeleton))


def test_fit_drives_scape_mesh000_with_automatic_weights(tmp_path):
    from dmtest import shared_data
    model = drive_sequence.scape_body(shared_data("scape", "mesh000.off"))
    assert len(model.V_rest) == 12500
    poses = humanoid.walk_animation(model.skeleton, 6)
    angle, distance, _, _ = _fit_and_measure(tmp_path, model, poses)
    print("SCAPE: angle (deg)", np.round(angle, 2), "distance (%)", np.round(100 * distance, 3))
    assert np.all(angle < 5.0)
    assert np.all(distance < 0.01)


def test_a_wall_left_in_the_points_is_out_of_reach(tmp_path):
    model = humanoid.humanoid(0.6)
    truth = humanoid.walk_animation(model.skeleton, 4)[1]
    view = drive_sequence.view()
    d = view.render(model.posed(truth), model.F)
    d[d == 0] = 4.5  # no foreground threshold: the wall stays in the cloud
    frame = view.frame(d)
    pose, report = skinning.fit_pose(model, frame["points"], Pose.rest(model.skeleton),
                                     point_normals=frame["point_normals"],
                                     visibility=view.visibility(model.F))
    assert report.points < 0.2 * len(frame["points"])  # the body, not the wall
    assert np.degrees(skinning.joint_angle_errors(pose, truth)).mean() < 5.0


def test_the_floor_is_found_and_removed_from_the_points():
    model = humanoid.humanoid(0.6)
    poses = humanoid.walk_animation(model.skeleton, 4)
    view = drive_sequence.view()
    frames = []
    for pose in poses:
        d = drive_sequence.with_floor(view, view.render(model.posed(pose), model.F))
        frame = view.frame(d, remove_floor=True)
        normal, offset = frame["floor"]
        # The floor is z = 0 (the rest feet's lowest point): found to a millimetre.
        np.testing.assert_allclose(normal, [0, 0, 1], atol=1e-3)
        assert abs(offset) < 1e-3
        assert frame["points"][:, 2].min() > 0.01
        frame["visibility"] = view.visibility(model.F)
        frames.append(frame)
    fitted, _ = skinning.fit_sequence(model, frames)
    for pose, truth in zip(fitted, poses):
        assert np.degrees(skinning.joint_angle_errors(pose, truth)).mean() < 5.0
    # Without a floor in view nothing is taken for one (the flat chest faces the camera).
    d = view.render(model.posed(poses[0]), model.F)
    assert view.frame(d, remove_floor=True)["floor"] is None


def test_a_first_frame_settled_from_the_rest_pose_lands_where_one_fit_falls_short():
    """One fit from the rig's rest pose is pulled back towards rest by the prior; the
    rounds of settle_pose, each anchored where the last ended, go on to the points."""
    model = humanoid.humanoid(0.6)
    truth = humanoid.walk_animation(model.skeleton, 4)[3]
    view = drive_sequence.view()
    frame = view.frame(view.render(model.posed(truth), model.F))
    frame["visibility"] = view.visibility(model.F)
    rest = Pose.rest(model.skeleton)
    once, _ = skinning.fit_pose(model, frame["points"], rest, point_normals=frame["point_normals"],
                                visibility=frame["visibility"])
    settled, report = skinning.settle_pose(model, frame, rest)
    surface = SurfaceQuery(model.posed(truth), model.F)
    off = [surface.distances(model.posed(p)).mean() / model.height for p in (once, settled)]
    angles = [np.degrees(skinning.joint_angle_errors(p, truth)).mean() for p in (once, settled)]
    print("one fit / settled: vertex-to-surface (% of height)", np.round(100 * np.array(off), 3),
          "joint angle (deg)", np.round(angles, 2), "iterations", report.iterations)
    assert off[1] < 0.7 * off[0]
    assert angles[1] < angles[0]  # what the depth cannot see has not run off either
    assert report.iterations < 40 * 30  # the rounds stopped on their own
