# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import rotation


def random_rotations(k, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(k, 4))
    return rotation.quaternion_to_matrix(q)


def axis_angle(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def test_polar_reproduces_q_with_a_proper_rotation():
    rng = np.random.default_rng(1)
    Q = rng.normal(size=(500, 3, 3))
    Q[:10] *= -1  # some reflecting matrices too
    R, S = rotation.polar(Q)
    assert np.abs(R @ S - Q).max() < 1e-12
    assert np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max() < 1e-12
    assert np.abs(np.linalg.det(R) - 1).max() < 1e-12
    assert np.abs(S - np.swapaxes(S, 1, 2)).max() < 1e-12


def test_polar_of_rotation_times_stretch_recovers_both():
    R0 = random_rotations(50, seed=2)
    rng = np.random.default_rng(3)
    A = rng.normal(size=(50, 3, 3))
    S0 = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(3)  # symmetric positive definite
    R, S = rotation.polar(R0 @ S0)
    assert np.abs(R - R0).max() < 1e-10
    assert np.abs(S - S0).max() < 1e-10


def test_quaternion_round_trip_at_every_angle_including_180():
    R = random_rotations(2000, seed=4)
    specials = np.stack([axis_angle([1, 0, 0], np.pi), axis_angle([0, 1, 1], np.pi),
                         axis_angle([1, 2, 3], np.pi - 1e-9), np.eye(3),
                         axis_angle([0, 0, 1], 1e-12)])
    R = np.concatenate([R, specials])
    q = rotation.matrix_to_quaternion(R)
    assert np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-12
    assert (q[:, 0] >= 0).all()
    assert np.abs(rotation.quaternion_to_matrix(q) - R).max() < 1e-12
    # And quaternion -> matrix -> quaternion (up to sign).
    q0 = np.random.default_rng(5).normal(size=(300, 4))
    q0 /= np.linalg.norm(q0, axis=1, keepdims=True)
    q1 = rotation.matrix_to_quaternion(rotation.quaternion_to_matrix(q0))
    assert np.abs(np.abs(np.sum(q0 * q1, axis=1)) - 1).max() < 1e-12


def test_slerp_endpoints_halfway_and_shortest_arc():
    R0, R1 = random_rotations(2, seed=6)
    q0, q1 = rotation.matrix_to_quaternion(np.stack([R0, R1]))
    assert np.allclose(rotation.quaternion_to_matrix(rotation.slerp(q0, q1, 0.0)), R0, atol=1e-12)
    assert np.allclose(rotation.quaternion_to_matrix(rotation.slerp(q0, q1, 1.0)), R1, atol=1e-12)
    half = rotation.quaternion_to_matrix(rotation.slerp(q0, q1, 0.5))
    total = rotation.rotation_angle(R0.T @ R1)
    assert rotation.rotation_angle(R0.T @ half) == pytest.approx(total / 2, abs=1e-10)
    assert rotation.rotation_angle(half.T @ R1) == pytest.approx(total / 2, abs=1e-10)
    # -q1 is the same rotation: the shortest arc is the same either way.
    m = rotation.quaternion_to_matrix
    assert np.allclose(m(rotation.slerp(q0, -q1, 0.3)), m(rotation.slerp(q0, q1, 0.3)), atol=1e-12)
    # Without the flip, -q1 goes the long way round: a different path.
    long_way = m(rotation.slerp(q0, -q1 if q0 @ q1 > 0 else q1, 0.5, shortest=False))
    assert rotation.rotation_angle(R0.T @ long_way) == pytest.approx(np.pi - total / 2, abs=1e-9)


def test_slerp_from_identity_turns_a_third_of_120_degrees():
    R = axis_angle([0, 0, 1], np.radians(120))
    q = rotation.matrix_to_quaternion(R)
    for t in (0.25, 0.5, 0.75):
        Rt = rotation.quaternion_to_matrix(rotation.quaternion_power(q, t))
        assert np.allclose(Rt, axis_angle([0, 0, 1], np.radians(120) * t), atol=1e-12)
    # Batched t against one quaternion.
    Rs = rotation.quaternion_to_matrix(rotation.quaternion_power(q[None], np.array([0.0, 1.0])))
    assert np.allclose(Rs[0], np.eye(3)) and np.allclose(Rs[1], R)


def test_kabsch_recovers_a_known_rotation_and_translation():
    rng = np.random.default_rng(7)
    P = rng.normal(size=(200, 3))
    R0 = axis_angle([1, -2, 0.5], 2.5)
    t0 = np.array([0.3, -1.0, 2.0])
    Q = P @ R0.T + t0
    R, t = rotation.kabsch(P, Q)
    assert np.abs(R - R0).max() < 1e-12 and np.abs(t - t0).max() < 1e-12
    # Weighted, with noise on points of weight 0 only.
    w = np.ones(len(P))
    w[:50] = 0.0
    Qn = Q.copy()
    Qn[:50] += rng.normal(size=(50, 3))
    R, t = rotation.kabsch(P, Qn, w)
    assert np.abs(R - R0).max() < 1e-12
    # Never a reflection, even for a mirrored set.
    R, _ = rotation.kabsch(P, P * [-1, 1, 1])
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_consistent_quaternions_make_neighbours_agree():
    # A chain of rotations near 180 degrees whose shortest-arc signs alternate.
    angles = np.radians(np.linspace(170, 190, 41))
    R = np.stack([axis_angle([0, 0, 1], a) for a in angles])
    q = rotation.matrix_to_quaternion(R)
    pairs = np.stack([np.arange(40), np.arange(1, 41)], axis=1)
    assert (np.sum(q[pairs[:, 0]] * q[pairs[:, 1]], axis=1) < 0).any()
    qc = rotation.consistent_quaternions(q, pairs)
    assert (np.sum(qc[pairs[:, 0]] * qc[pairs[:, 1]], axis=1) > 0).all()
    assert np.allclose(rotation.quaternion_to_matrix(qc), R)
    # Halfway rotations now vary smoothly along the chain (no 180-degree jump).
    half = rotation.quaternion_to_matrix(rotation.quaternion_power(qc, 0.5))
    steps = rotation.rotation_angle(np.swapaxes(half[:-1], 1, 2) @ half[1:])
    assert steps.max() < np.radians(1.0)


def test_consistent_signs_survive_noisy_items():
    # A 30x30 grid of items turning smoothly from 150° to 210° about z, with
    # 15% of them replaced by random rotations (a real mesh's slivers). The
    # signs of all clean neighbours must still agree: a noisy item must not
    # pass a flipped sign on to the items behind it.
    n = 30
    idx = np.arange(n * n).reshape(n, n)
    pairs = np.concatenate([np.stack([idx[:-1].ravel(), idx[1:].ravel()], 1),
                            np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1)])
    angles = np.radians(np.linspace(150, 210, n))[None].repeat(n, 0).ravel()
    R = np.stack([axis_angle([0, 0, 1], a) for a in angles])
    rng = np.random.default_rng(8)
    noisy = rng.random(n * n) < 0.15
    R[noisy] = random_rotations(noisy.sum(), seed=9)
    qc = rotation.consistent_quaternions(rotation.matrix_to_quaternion(R), pairs)
    clean = ~noisy[pairs[:, 0]] & ~noisy[pairs[:, 1]]
    dots = np.sum(qc[pairs[clean, 0]] * qc[pairs[clean, 1]], axis=1)
    assert (dots > 0).all()


def test_exp_and_log_are_inverse_up_to_and_at_a_half_turn():
    rng = np.random.default_rng(7)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    # Small angles, ordinary ones, and the last microradians before 180°.
    angles = np.concatenate([[0.0, 1e-9, 1e-4], rng.uniform(0, np.pi, 193),
                             np.pi - np.array([1e-3, 1e-6, 1e-9, 1e-12])])[:200]
    w = axes * angles[:, None]
    R = rotation.rotvec_to_matrix(w)
    for k in range(0, 200, 37):
        assert np.allclose(R[k], axis_angle(axes[k], angles[k]), atol=1e-12)
    back = rotation.matrix_to_rotvec(R)
    assert np.abs(back - w).max() < 1e-9
    # At exactly 180° the axis is kept (either sign is the same rotation).
    half = rotation.matrix_to_rotvec(axis_angle([1.0, 2.0, -2.0], np.pi))
    assert np.allclose(np.abs(half), np.pi * np.abs([1, 2, -2]) / 3, atol=1e-12)


def test_left_jacobian_of_the_exponential():
    rng = np.random.default_rng(8)
    w = rng.normal(size=(20, 3))
    R, J = rotation.exp_and_left_jacobian(w)
    assert np.allclose(R, rotation.rotvec_to_matrix(w), atol=1e-14)
    d = 1e-6 * rng.normal(size=(20, 3))
    turn = rotation.rotvec_to_matrix(w + d) @ np.swapaxes(R, 1, 2)
    assert np.abs(rotation.matrix_to_rotvec(turn) - np.einsum("kij,kj->ki", J, d)).max() < 1e-11


def test_rotation_between_and_euler_angles():
    for u, v in ([1, 0, 0], [-1, 0, 0]), ([0, 0, 1], [0, 0, 1]), ([1, 2, 3], [-3, 1, 0.5]):
        R = rotation.rotation_between(u, v)
        assert np.allclose(R @ (np.array(u) / np.linalg.norm(u)), np.array(v) / np.linalg.norm(v))
        assert np.isclose(np.linalg.det(R), 1.0)
    e = np.array([0.3, -0.7, 1.1])
    Rx, Ry, Rz = (axis_angle(np.eye(3)[i], a) for i, a in enumerate(e))
    assert np.allclose(rotation.euler_xyz_to_matrix(e), Rz @ Ry @ Rx, atol=1e-12)
    assert np.allclose(rotation.matrix_to_euler_xyz(Rz @ Ry @ Rx), e, atol=1e-12)
