# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import mesh, parts, regions, rotation
from deformation_morph.core.meshfile import read_mesh
from dmtest import bend, shared_data, tube


# ---------------------------------------------------------------- made meshes

def bent_tube_pair(degrees=120.0, z0=1.4, rho=0.4):
    """A straight tube and the same tube with its end part turned about a
    joint; parts base / end and the joint as conjunction (vertex masks)."""
    V, F = tube()
    theta = np.radians(degrees)
    M = bend(V, z0, rho, theta)
    z = V[:, 2]
    base = z < z0 - 1e-9
    end = z > z0 + rho * theta + 1e-9
    return V, F, M, base, end, ~base & ~end


def revolve(r, z, n_around=40):
    """Closed surface of revolution about z from a profile running pole to pole."""
    t = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    rr, zz = r[1:-1], z[1:-1]
    V = np.stack([np.outer(rr, np.cos(t)).ravel(), np.outer(rr, np.sin(t)).ravel(),
                  np.repeat(zz, n_around)], 1)
    V = np.vstack([[0, 0, z[0]], V, [0, 0, z[-1]]])
    idx = 1 + np.arange(len(rr) * n_around).reshape(len(rr), n_around)
    j = np.arange(n_around)
    faces = [np.stack([np.zeros(n_around, int), idx[0, (j + 1) % n_around], idx[0, j]], 1)]
    for k in range(len(rr) - 1):
        a, b = idx[k, j], idx[k, (j + 1) % n_around]
        c, d = idx[k + 1, j], idx[k + 1, (j + 1) % n_around]
        faces += [np.stack([a, b, d], 1), np.stack([a, d, c], 1)]
    top = np.full(n_around, len(V) - 1)
    faces.append(np.stack([top, idx[-1, j], idx[-1, (j + 1) % n_around]], 1))
    return V, np.concatenate(faces)


def creature(n_profile=90, n_around=40):
    """A two-part creature: a capsule body (radius 0.5, z 0..1.7), shoulders
    narrowing to a neck (radius 0.2), a spherical head (radius 0.45) on top.
    Parts head (z > 2.45) and body (z < 1.9), the neck between as conjunction."""
    pts = []
    a = np.linspace(-np.pi / 2, 0, 60)
    pts += list(zip(0.5 * np.cos(a), 0.5 + 0.5 * np.sin(a)))
    pts += [(0.5, z) for z in np.linspace(0.5, 1.7, 60)[1:]]
    pts += [(0.2 + 0.15 * (1 + np.cos(np.pi * (z - 1.7) / 0.5)), z)
            for z in np.linspace(1.7, 2.2, 60)[1:]]
    pts += [(0.2, z) for z in np.linspace(2.2, 2.35, 20)[1:]]
    c = 2.35 + np.sqrt(0.45 ** 2 - 0.2 ** 2)
    a = np.linspace(np.arcsin((2.35 - c) / 0.45), np.pi / 2, 80)[1:]
    pts += list(zip(0.45 * np.cos(a), c + 0.45 * np.sin(a)))
    P = np.array(pts)
    s = np.r_[0, np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))]
    u = np.linspace(0, s[-1], n_profile)  # even spacing along the profile
    r, z = np.interp(u, s, P[:, 0]), np.interp(u, s, P[:, 1])
    r[0] = r[-1] = 0.0
    V, F = revolve(r, z, n_around)
    head, body = V[:, 2] > 2.45, V[:, 2] < 1.9
    return V, F, head, body, ~head & ~body


def smoothstep(x, a, b):
    t = np.clip((x - a) / (b - a), 0, 1)
    return t * t * (3 - 2 * t)


def flipped(X, F, reference_normals):
    """Triangles whose normal turned by more than 90° from the reference."""
    return int((np.sum(mesh.face_normals(X, F) * reference_normals, axis=1) <= 0).sum())


# ---------------------------------------------------------------- eq. 8 pieces

def test_pose_separated_blend_reproduces_both_ends_and_rotates_a_rigid_part():
    V, F, M, base, end, conj = bent_tube_pair(120)
    morpher = parts.Morpher(V, F, M)
    _, Wv, Wf = regions.conjunction_weights(V, F, {"base": base * 1.0, "end": end * 1.0}, [conj])
    R = parts.part_rotations(V, M, end[None] * 1.0)[0]
    assert rotation.rotation_angle(R) == pytest.approx(np.radians(120), abs=1e-9)
    q = parts.face_rotation_field(R[None], Wf[1:2])
    blend = parts.pose_separated_blend(morpher.Q, q)
    assert np.abs(blend.matrices(0.0) - np.eye(3)).max() < 1e-12
    assert np.abs(blend.matrices(1.0) - morpher.Q).max() < 1e-12
    # On the rigid part Q = R exactly, so at ω the matrices are slerp(I, R, ω).
    Qh = blend.matrices(np.array([0.25, 0.5]))
    endf = end[F].all(axis=1)
    for w, Qw in zip((0.25, 0.5), Qh):
        angle = rotation.rotation_angle(Qw[endf])
        assert np.abs(angle - np.radians(120) * w).max() < 1e-9
    # Halfway between the identity and the part's rotation in the joint's ramp.
    half = parts.face_rotation_field(R[None], np.array([[0.5]]))
    assert rotation.rotation_angle(rotation.quaternion_to_matrix(half))[0] == pytest.approx(
        np.radians(60), abs=1e-9)


def test_linear_and_rotation_aware_modes_agree_where_nothing_turns():
    V, F, _, _, _ = creature(40, 16)
    A = V * [1.2, 0.9, 1.1] + 0.05 * np.sin(3 * V)
    morpher = parts.Morpher(V, F, A)
    lin = morpher.blend_function("linear")(0.4)
    tri = morpher.blend_function("triangle")(0.4)
    # Small rotations only: the modes differ at second order, not more.
    assert np.abs(lin - tri).max() < 0.02 * mesh.bounding_box_diagonal(V)
    for mode in ("linear", "triangle"):
        f = morpher.blend_function(mode)
        assert np.abs(f(1.0) - A).max() < 1e-9 and np.abs(f(0.0) - V).max() < 1e-9


# ---------------------------------------------------------------- collapse

def part_area_report(X, F, faces, A_template, A_mean):
    a = mesh.face_areas(X, F)[faces]
    return a.sum() / A_mean, float((a / A_template).min())


def test_collapse_rotation_aware_modes_keep_the_turning_part_whole():
    V, F, M, base, end, conj = bent_tube_pair(120)
    _, Wv, _ = regions.conjunction_weights(V, F, {"base": base * 1.0, "end": end * 1.0}, [conj])
    morpher = parts.Morpher(V, F, M)
    endf = end[F].all(axis=1)
    A0 = mesh.face_areas(V, F)[endf]
    A_mean = 0.5 * (A0.sum() + mesh.face_areas(M, F)[endf].sum())
    out = {}
    print("\nend part of a tube bent 120° at a joint, at ω = 0.5:")
    for mode in ("linear", "pose", "triangle"):
        f = morpher.blend_function(mode, rotation_weights=Wv[1:2], rotation_parts=end[None] * 1.0,
                                   hold_weights=base * 1.0)
        X = f(0.5)
        out[mode] = part_area_report(X, F, endf, A0, A_mean)
        print(f"  {mode:9s} area / mean of the ends {out[mode][0]:.4f}, "
              f"smallest triangle area ratio {out[mode][1]:.4f}")
        assert np.abs(f(1.0) - M).max() < 1e-9
    for mode in ("pose", "triangle"):
        assert abs(out[mode][0] - 1) < 0.05 and out[mode][1] > 0.9
    assert out["linear"][0] < 0.95 and out["linear"][1] < 0.9


def test_per_triangle_signs_matter_at_a_half_turn():
    # At 180° the shortest arc of each triangle is a coin toss; without
    # consistent signs neighbours turn opposite ways and the tube collapses.
    V, F, M, base, end, conj = bent_tube_pair(180)
    morpher = parts.Morpher(V, F, M)
    endf = end[F].all(axis=1)
    A0 = mesh.face_areas(V, F)[endf]
    X = morpher.blend_function("triangle")(0.5)
    good = mesh.face_areas(X, F)[endf].sum() / A0.sum()
    R, S = rotation.polar(morpher.Q)
    naive = parts.RotationAwareBlend(rotation.matrix_to_quaternion(R), S)
    Xn = morpher.solve(naive.matrices(0.5), morpher.reference(0.5)[0])
    bad = mesh.face_areas(Xn, F)[endf].sum() / A0.sum()
    print(f"\n180° bend at ω = 0.5, end part area ratio: consistent signs {good:.4f}, "
          f"independent shortest arcs {bad:.4f}")
    assert abs(good - 1) < 0.05
    assert bad < 0.9


def test_collapse_on_scape_forearm_turning_165_degrees():
    data = shared_data("scape")
    T = read_mesh(data / "mesh000.off")
    V0, F = T.V, T.triangles()[0]
    V1 = read_mesh(data / "mesh005.off").V
    lm = np.loadtxt(data / "landmarks" / "1.pid", usecols=0).astype(np.int64)
    # Forearm and hand: geodesically nearer the right middle finger (landmark
    # 11) than 0.85 of the way to the outer right elbow (13); the elbow band
    # is the conjunction; the rest is the body.
    d_tip = regions.geodesic_distance(V0, F, [lm[11]])
    reach = d_tip[lm[13]]
    arm = d_tip < 0.85 * reach
    elbow = (d_tip >= 0.85 * reach) & (d_tip <= 1.15 * reach)
    body = ~arm & ~elbow
    Rb, _ = rotation.kabsch(V0[body], V1[body])
    Ra, _ = rotation.kabsch(V0[arm], V1[arm])
    turn = np.degrees(rotation.rotation_angle(Rb.T @ Ra))
    assert turn > 90, f"mesh005's forearm turns only {turn:.0f}° against the body"
    _, Wv, _ = regions.conjunction_weights(V0, F, {"body": body * 1.0, "arm": arm * 1.0}, [elbow])
    armf = arm[F].all(axis=1)
    A0 = mesh.face_areas(V0, F)[armf]
    A_mean = 0.5 * (A0.sum() + mesh.face_areas(V1, F)[armf].sum())
    morpher = parts.Morpher(V0, F, V1)
    print(f"\nSCAPE mesh000 -> mesh005, forearm turns {turn:.0f}° against the body; at ω = 0.5:")
    out = {}
    for mode in ("linear", "pose", "triangle"):
        f = morpher.blend_function(mode, rotation_weights=Wv,
                                   rotation_parts=np.stack([body, arm]) * 1.0)
        X = f(0.5)
        out[mode] = part_area_report(X, F, armf, A0, A_mean)
        print(f"  {mode:9s} forearm area / mean of the ends {out[mode][0]:.4f}, "
              f"smallest triangle area ratio {out[mode][1]:.4f}")
        assert np.abs(f(1.0) - V1).max() < 1e-6 * mesh.bounding_box_diagonal(V1)
    for mode in ("pose", "triangle"):
        assert abs(out[mode][0] - 1) < 0.05
    assert out["linear"][0] < 0.95


def test_collapse_on_lowpoly_cat_run_cycle():
    # Frames 1 and 19 of the low-poly cat's run cycle: legs and tail swing,
    # 283 of 794 triangles turn by more than 90°. The per-triangle mode needs
    # no painted parts.
    data = shared_data("lowpoly_cat_dog", "cat", "animation")
    A = read_mesh(data / "cat_000001.obj")
    F = A.triangles()[0]
    A = A.V
    B = read_mesh(data / "cat_000019.obj").V
    morpher = parts.Morpher(A, F, B)
    R, _ = rotation.polar(morpher.Q)
    turning = np.degrees(rotation.rotation_angle(R)) > 90
    assert turning.sum() > 100
    A0 = mesh.face_areas(A, F)[turning]
    A_mean = 0.5 * (A0.sum() + mesh.face_areas(B, F)[turning].sum())
    out = {}
    print(f"\nlow-poly cat frames 1 -> 19, the {turning.sum()} triangles turning > 90°, "
          "at ω = 0.5:")
    for mode in ("linear", "triangle"):
        out[mode] = part_area_report(morpher.blend_function(mode)(0.5), F, turning, A0, A_mean)
        print(f"  {mode:9s} area / mean of the ends {out[mode][0]:.4f}, "
              f"smallest triangle area ratio {out[mode][1]:.4f}")
    assert abs(out["triangle"][0] - 1) < 0.05
    assert out["linear"][0] < 0.95


# ---------------------------------------------------------------- size

def test_size_head_scales_body_stays_neck_does_not_flip():
    V, F, head, body, neck = creature()
    _, Wv, _ = regions.conjunction_weights(V, F, {"body": body * 1.0, "head": head * 1.0}, [neck])
    diag = mesh.bounding_box_diagonal(V)
    n0 = mesh.face_normals(V, F)
    neckf = ~head[F].all(axis=1) & ~body[F].all(axis=1)
    ext0 = np.ptp(V[head], axis=0)
    print()
    for s in (0.5, 2.0):
        for hold in ("fixed", "centroid"):
            X = parts.resize_part(V, F, Wv[1], s, hold=hold)
            ratio = np.ptp(X[head], axis=0) / ext0 / s
            moved = np.linalg.norm(X[body] - V[body], axis=1).max() / diag
            flips = flipped(X[None][0], F, n0)
            print(f"s = {s}, hold {hold:8s}: head extent / (s · template) {np.round(ratio, 4)}, "
                  f"body moves {moved:.2e} of the diagonal, flipped triangles {flips}")
            assert np.abs(ratio - 1).max() < 0.02
            assert flipped(X, F[neckf], n0[neckf]) == 0
            if hold == "fixed":
                assert moved < 0.005
        # The head is a scaled copy of itself, up to what the neck's ramp
        # pushes into its lowest rings.
        X = parts.resize_part(V, F, Wv[1], s)
        Y = (X[head] - X[head].mean(0)) / s + V[head].mean(0)
        R, t = rotation.kabsch(Y, V[head])
        shape_err = np.linalg.norm(Y @ R.T + t - V[head], axis=1).max() / diag
        print(f"s = {s}: head shape, scaled back and aligned, within {shape_err:.4f} "
              "of the diagonal")
        assert shape_err < 0.02


def test_size_ramp_modes():
    w = np.array([0.0, 0.5, 1.0])
    assert np.allclose(parts.scale_factors(w, 4.0, "power"), [1, 2, 4])
    assert np.allclose(parts.scale_factors(w, 4.0, "linear"), [1, 2.5, 4])
    with pytest.raises(ValueError):
        parts.scale_factors(w, -1.0)


def test_pinned_reconstruction_holds_the_fixed_vertices_exactly():
    V, F, head, body, neck = creature(40, 16)
    W = V * [1.3, 1.0, 0.8] + 0.1 * np.sin(2 * V)
    morpher = parts.Morpher(V, F, W)
    X = morpher.solve(morpher.Q, W, fixed=body)
    assert np.abs(X - W).max() < 1e-9  # compatible edges: the exact model
    Y = morpher.solve(np.eye(3) * 1.5 + 0 * morpher.Q, V, fixed=body)
    assert np.abs(Y[body] - V[body]).max() < 1e-12


# ---------------------------------------------------------------- merge

def creature_models(V):
    """Two made models of the creature: A with a long, snouted, raised head
    on a slim body; B with a fat body and a small head."""
    z = V[:, 2]
    h = smoothstep(z, 2.0, 2.5)
    A = V.copy()
    A[:, 0] *= 1 - 0.2 * (1 - h) + 0.15 * h
    A[:, 1] = A[:, 1] * (1 + 0.5 * h) + 0.4 * h * np.clip(z - 2.3, 0, None)
    A[:, 2] += 0.3 * h * (z - 2.3)
    B = V.copy()
    belly = np.sin(np.clip(z, 0, 1.9) / 1.9 * np.pi) ** 0.5
    B[:, :2] *= (1 + 0.35 * (1 - h) * belly - 0.2 * h)[:, None]
    return A, B


@pytest.mark.parametrize("mode", ["linear", "polar"])
def test_merge_takes_each_part_from_its_model(mode):
    V, F, head, body, neck = creature()
    A, B = creature_models(V)
    _, Wv, Wf = regions.conjunction_weights(V, F, {"body": body * 1.0, "head": head * 1.0}, [neck])
    X = parts.merge(V, F, np.stack([B, A]), Wv, mode=mode)
    # Each part is its model's after the models are brought to the body's size.
    (B, A), _ = parts.normalise_sizes(np.stack([B, A]), F, Wv)
    print()
    for name, sel, M in (("head", head, A), ("body", body, B)):
        R, t = rotation.kabsch(X[sel], M[sel])
        err = (np.linalg.norm(X[sel] @ R.T + t - M[sel], axis=1).max()
               / mesh.bounding_box_diagonal(M))
        print(f"merge ({mode}): {name} against its model after rigid alignment: "
              f"{err:.4f} of the diagonal")
        assert err < 0.01
    source_normals = np.where((Wf[1] > 0.5)[:, None], mesh.face_normals(A, F),
                              mesh.face_normals(B, F))
    assert flipped(X, F, source_normals) == 0


def dihedral_change(X, V, F, pairs):
    """|dihedral angle of X - that of V| across each pair of adjacent faces."""
    def angle(P):
        n = mesh.face_normals(P, F)
        return np.arccos(np.clip(np.sum(n[pairs[:, 0]] * n[pairs[:, 1]], axis=1), -1, 1))
    return np.abs(angle(X) - angle(V))


def test_merge_leaves_no_seam_across_the_conjunction():
    V, F, head, body, neck = creature()
    A, B = creature_models(V)
    _, Wv, Wf = regions.conjunction_weights(V, F, {"body": body * 1.0, "head": head * 1.0}, [neck])
    X = parts.merge(V, F, np.stack([B, A]), Wv)
    # The same merge without a ramp: each face wholly from one model, the
    # switch in the middle of the neck.
    Q = np.stack([parts.Morpher(V, F, M).Q for M in (B, A)])
    hard = (Wf[1] > 0.5).astype(float)
    X_hard = parts.Morpher(V, F).solve(parts.merge_matrices(Q, np.stack([1 - hard, hard])),
                                       np.einsum("kn,kni->ni", Wv, np.stack([B, A])))
    pairs = mesh.face_adjacency(F)
    neck_faces = ~head[F].all(axis=1) & ~body[F].all(axis=1)
    across = neck_faces[pairs[:, 0]] | neck_faces[pairs[:, 1]]

    def bend(Y):  # how much the neck's surface bends away from the template's
        return np.percentile(dihedral_change(Y, V, F, pairs)[across], 99)

    own = max(bend(A), bend(B))
    print(f"\nneck bending change (99th percentile, rad): models {bend(A):.3f} / {bend(B):.3f}, "
          f"ramped merge {bend(X):.3f}, hard switch {bend(X_hard):.3f}")
    assert bend(X) <= own
    assert bend(X_hard) > 1.2 * own  # the measure does see a seam when there is one


def test_merge_three_models_by_parts():
    V, F, head, body, neck = creature(60, 24)
    A, B = creature_models(V)
    C = V * [1.0, 1.0, 1.0] + [0, 0, 0]
    # Three parts: the upper body from the template itself.
    upper = body & (V[:, 2] > 1.0)
    lower = body & ~upper
    parts_w = {"lower": lower * 1.0, "upper": upper * 1.0, "head": head * 1.0}
    seam = (V[:, 2] > 0.85) & (V[:, 2] < 1.15)
    names, Wv, Wf = regions.conjunction_weights(
        V, F, {k: np.where(seam | neck, 0, w) for k, w in parts_w.items()}, [seam, neck])
    assert np.allclose(Wv.sum(axis=0), 1)
    X = parts.merge(V, F, np.stack([B, C, A]), Wv)
    (B, C, A), _ = parts.normalise_sizes(np.stack([B, C, A]), F, Wv)
    for sel, M in ((head, A), (lower & (V[:, 2] < 0.7), B)):
        R, t = rotation.kabsch(X[sel], M[sel])
        err = np.linalg.norm(X[sel] @ R.T + t - M[sel], axis=1).max()
        assert err < 0.01 * mesh.bounding_box_diagonal(M)


# ---------------------------------------------------------------- sampler

def test_sampler_reproduces_the_direct_solve_at_samples_and_converges_between():
    V, F, M, base, end, conj = bent_tube_pair(120)
    _, Wv, _ = regions.conjunction_weights(V, F, {"base": base * 1.0, "end": end * 1.0}, [conj])
    morpher = parts.Morpher(V, F, M)
    f = morpher.blend_function("pose", rotation_weights=Wv[1:2], rotation_parts=end[None] * 1.0,
                               hold_weights=base * 1.0)
    diag = mesh.bounding_box_diagonal(V)
    fine = np.linspace(0, 1, 101)
    direct = f(fine)
    errors = []
    print("\npose-separated slider, tube bent 120°: hat-weighted in-betweens against the "
          "direct solve")
    for N in (2, 3, 5, 9, 17):
        slider = parts.sample_slider(f, N)
        # At every sample: the shape-key mix (basis + hat-weighted deltas) is the solve.
        at_samples = slider.evaluate(slider.omegas, basis=V)
        exact = f(slider.omegas)
        assert np.abs(at_samples - exact).max() < 1e-6 * diag
        h = slider.key_weights(slider.omegas)
        assert np.allclose(h, np.eye(N))
        between = np.abs(slider.evaluate(fine, basis=V) - direct).max() / diag
        errors.append(between)
        print(f"  N = {N:2d}: largest error between samples {between:.2e} of the diagonal")
    assert all(b < a for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 0.2 * errors[1]


def test_hat_weights_and_keyframes():
    slider = parts.SampledSlider(np.array([0.0, 0.5, 1.0]), np.zeros((3, 1, 3)))
    w = slider.key_weights(np.array([-1.0, 0.0, 0.25, 0.5, 0.9, 2.0]))
    assert np.allclose(w.sum(axis=1), 1) and (w >= 0).all()
    assert np.allclose(w[2], [0.5, 0.5, 0]) and np.allclose(w[4], [0, 0.2, 0.8])
    assert np.allclose(w[0], [1, 0, 0]) and np.allclose(w[5], [0, 0, 1])  # constant beyond the ends
    keys = slider.keyframes()
    assert keys[0].tolist() == [[0.0, 1.0], [0.5, 0.0]]
    assert keys[1].tolist() == [[0.0, 0.0], [0.5, 1.0], [1.0, 0.0]]
    assert keys[2].tolist() == [[0.5, 0.0], [1.0, 1.0]]
    # The keyframes, read as a linear F-curve with constant extrapolation, are the weights.
    for j, k in enumerate(keys):
        x = np.array([-1.0, 0.0, 0.25, 0.5, 0.9, 2.0])
        assert np.allclose(np.interp(x, k[:, 0], k[:, 1]), w[:, j])
    with pytest.raises(ValueError):
        parts.sample_slider(lambda w: w, 1)


def test_samples_hold_the_rest_pose():
    """0 is a sample whenever the range holds it: the rest pose plays exactly."""
    assert parts.sample_values(0.0, 1.0, 3).tolist() == [0.0, 0.5, 1.0]
    assert np.allclose(parts.sample_values(-1.0, 1.0, 4), [-1.0, -1 / 3, 0.0, 1.0])
    assert parts.sample_values(-1.0, 0.5, 2).tolist() == [-1.0, 0.0, 0.5]   # one added
    slider = parts.sample_slider(lambda w: np.repeat(w[:, None, None], 3, axis=2), 4, -1.0, 1.0)
    assert 0.0 in slider.omegas.tolist() and np.allclose(slider.evaluate(0.0), 0.0)


def test_merge_on_sumner_horse_poses():
    # Real meshes of one topology: the head of horse-01 on the body of
    # horse-04 (the poses differ in the legs and body). Parts are painted
    # geodesically from the ear markers (4054, 5267): head within 0.22, neck
    # conjunction to 0.36, body beyond.
    data = shared_data("sumner_deftransfer", "horse")
    T = read_mesh(data / "horse-reference.obj")
    V, F = T.V, T.triangles()[0]
    d = regions.geodesic_distance(V, F, [4054, 5267])
    head, neck, body = d < 0.22, (d >= 0.22) & (d <= 0.36), d > 0.36
    _, Wv, Wf = regions.conjunction_weights(V, F, {"body": body * 1.0, "head": head * 1.0}, [neck])

    def check(ka, kb, mode):
        A = read_mesh(data / f"horse-{ka:02d}.obj").V
        B = read_mesh(data / f"horse-{kb:02d}.obj").V
        X = parts.merge(V, F, np.stack([B, A]), Wv, mode=mode)
        errors, turns = [], []
        for sel, M in ((head, A), (body, B)):
            R, t = rotation.kabsch(X[sel], M[sel])
            errors.append(np.linalg.norm(X[sel] @ R.T + t - M[sel], axis=1).max()
                          / mesh.bounding_box_diagonal(M))
            turns.append(R)
        # Flipped: a face's normal, put in its source's frame by that part's
        # rigid alignment, more than 90° from the source's normal.
        lead_head = (Wf[1] > 0.5)[:, None]
        nX = mesh.face_normals(X, F)
        nX = np.where(lead_head, nX @ turns[0].T, nX @ turns[1].T)
        src = np.where(lead_head, mesh.face_normals(A, F), mesh.face_normals(B, F))
        return errors, int((np.sum(nX * src, axis=1) <= 0).sum()), (A, B, X)

    pairs = mesh.face_adjacency(F)
    neck_faces = ~head[F].all(axis=1) & ~body[F].all(axis=1)
    across = neck_faces[pairs[:, 0]] | neck_faces[pairs[:, 1]]

    def bend(Y):  # 99th percentile of the neck's change in dihedral angle
        return np.percentile(dihedral_change(Y, V, F, pairs)[across], 99)

    print()
    for mode in ("linear", "polar"):
        (e_head, e_body), flips, (A, B, X) = check(1, 4, mode)
        print(f"horse-01 head on horse-04 body ({mode}): head {e_head:.4f}, body {e_body:.4f} of "
              f"the diagonal after rigid alignment; flipped triangles {flips}; neck bending "
              f"change {bend(X):.3f} rad against the models' {bend(A):.3f} / {bend(B):.3f}")
        assert e_head < 0.01 and e_body < 0.01 and flips == 0
        # No seam: the neck bends no more than in the models themselves.
        assert bend(X) <= max(bend(A), bend(B))
    # Known limit, printed only: a head turned far sideways (horse-03) on
    # another body makes the neck bend by least squares, and the parts next
    # to it give a little (about 2.5% of the diagonal).
    (e_head, e_body), flips, _ = check(3, 5, "polar")
    print(f"horse-03 head (turned sideways) on horse-05 body (polar): head {e_head:.4f}, "
          f"body {e_body:.4f}; flipped {flips}")


def test_hat_functions_for_uneven_samples():
    om = np.array([0.0, 0.2, 0.7, 1.0])
    x = np.linspace(-0.5, 1.5, 41)
    w = parts.hat_weights(om, x)
    assert np.allclose(w.sum(axis=1), 1) and (w >= 0).all()
    assert ((w > 0).sum(axis=1) <= 2).all()
    assert np.allclose(parts.hat_weights(om, 0.45), [0, 0.5, 0.5, 0])
    for j, k in enumerate(parts.hat_keyframes(om)):
        assert np.allclose(np.interp(x, k[:, 0], k[:, 1]), w[:, j])
    with pytest.raises(ValueError, match="increasing"):
        parts.hat_weights([0.0, 0.0, 1.0], 0.5)


def test_slider_field_limits_the_blend_to_its_part():
    V, F, M, base, end, conj = bent_tube_pair(120)
    _, Wv, Wf = regions.conjunction_weights(V, F, {"base": base * 1.0, "end": end * 1.0}, [conj])
    morpher = parts.Morpher(V, F, M)
    field = Wf[1]  # the slider acts on the end part, ramping in through the joint
    for blend in (parts.per_triangle_blend(morpher.Q, F),
                  parts.pose_separated_blend(morpher.Q, parts.face_rotation_field(
                      parts.part_rotations(V, M, end[None] * 1.0), Wf[1:2]))):
        Qs = blend.matrices(np.array([0.3, 1.0]), field)
        off = field == 0
        assert np.abs(Qs[:, off] - np.eye(3)).max() < 1e-12
        full = field == 1
        assert np.abs(Qs[1, full] - morpher.Q[full]).max() < 1e-12
    with pytest.raises(ValueError, match="field"):
        blend.matrices(0.5, np.ones(3))


def test_rotation_aware_blends_between_two_models():
    # From a tube bent 60° to one bent 150°: halfway the end part is turned
    # 105° and whole, in both modes; the ends are each model exactly.
    V, F, A, base, end_a, conj_a = bent_tube_pair(60)
    _, _, B, _, end_b, conj_b = bent_tube_pair(150)
    QA, QB = parts.Morpher(V, F, A).Q, parts.Morpher(V, F, B).Q
    morpher = parts.Morpher(V, F)
    end = end_a & end_b
    endf = end[F].all(axis=1)
    A0 = mesh.face_areas(V, F)[endf].sum()

    def rotation_field(M, end_part, conj):
        _, _, Wf = regions.conjunction_weights(V, F, {"base": base * 1.0, "end": end_part * 1.0},
                                               [conj])
        return parts.face_rotation_field(parts.part_rotations(V, M, end_part[None] * 1.0), Wf[1:2])

    blends = {
        "triangle": parts.per_triangle_blend(QB, F, Q_start=QA),
        "pose": parts.pose_separated_blend(QB, rotation_field(B, end_b, conj_b),
                                           Q_start=QA, q_start=rotation_field(A, end_a, conj_a)),
    }
    print()
    for mode, blend in blends.items():
        assert np.abs(blend.matrices(0.0) - QA).max() < 1e-10
        assert np.abs(blend.matrices(1.0) - QB).max() < 1e-10
        X = morpher.solve(blend.matrices(0.5), 0.5 * (A + B))
        area = mesh.face_areas(X, F)[endf].sum() / A0
        R, _ = rotation.kabsch(V[end], X[end])
        turn = np.degrees(rotation.rotation_angle(R))
        print(f"{mode}: 60° -> 150° at ω = 0.5: end part turned {turn:.1f}°, "
              f"area ratio {area:.4f}")
        assert abs(area - 1) < 0.02
        assert abs(turn - 105) < 3
    # Linear blending of the same two models shrinks the end part.
    X = morpher.solve(0.5 * (QA + QB), 0.5 * (A + B))
    assert mesh.face_areas(X, F)[endf].sum() / A0 < 0.9


def test_pinned_reconstruction_places_a_piece_with_nothing_fixed():
    V, F, head, body, neck = creature(30, 12)
    V2 = np.vstack([V, V + [3.0, 0, 0]])
    F2 = np.vstack([F, F + len(V)])
    fixed = np.r_[body, np.zeros(len(V), dtype=bool)]  # nothing fixed on the copy
    Q = np.broadcast_to(np.eye(3) * 1.2, (len(F2), 3, 3))
    morpher = parts.Morpher(V2, F2)
    X = morpher.solve(Q, V2, fixed=fixed)
    assert np.abs(X[fixed] - V2[fixed]).max() < 1e-12
    copy = slice(len(V), None)
    # The free copy is scaled by 1.2 about its own centroid, which stays put.
    assert np.allclose(X[copy].mean(0), V2[copy].mean(0))
    assert np.allclose(X[copy] - X[copy].mean(0), 1.2 * (V2[copy] - V2[copy].mean(0)))


def test_merge_horse_head_on_cat_body_after_correspondence():
    # The merge: the horse is the template, the cat is wrapped by
    # it (core.correspond, Sumner's horse-cat markers), the head (painted
    # geodesically from the ear markers) from the horse, the rest from the cat.
    from deformation_morph.core import correspond
    data = shared_data("sumner_deftransfer")
    H = read_mesh(data / "horse" / "horse-reference.obj")
    V, F = H.V, H.triangles()[0]
    C = read_mesh(data / "cat" / "cat-reference.obj")
    markers = correspond.read_markers(data / "markers" / "horse_cat_markers.txt")
    cat = correspond.correspond(V, F, C.V, C.triangles()[0], markers).in_template_frame()
    d = regions.geodesic_distance(V, F, [4054, 5267])
    head, neck, body = d < 0.2, (d >= 0.2) & (d <= 0.4), d > 0.4
    _, Wv, Wf = regions.conjunction_weights(V, F, {"body": body * 1.0, "head": head * 1.0}, [neck])
    pairs = mesh.face_adjacency(F)
    neck_faces = ~head[F].all(axis=1) & ~body[F].all(axis=1)
    across = neck_faces[pairs[:, 0]] | neck_faces[pairs[:, 1]]
    print()
    for stiffness in (1.0, 5.0):
        X = parts.merge(V, F, np.stack([cat, V]), Wv, part_stiffness=stiffness)
        # The horse brought to the cat's size first (a cat-sized horse head).
        (cat_n, horse_n), factors = parts.normalise_sizes(np.stack([cat, V]), F, Wv)
        errors, turns = {}, {}
        for name, sel, M in (("head", head, horse_n), ("body", body, cat_n)):
            R, t = rotation.kabsch(X[sel], M[sel])
            turns[name] = R
            errors[name] = (np.linalg.norm(X[sel] @ R.T + t - M[sel], axis=1).max()
                            / mesh.bounding_box_diagonal(M))
        # Flipped: facing away from both sources, each put in the merged frame
        # by its part's rigid alignment.
        nX = mesh.face_normals(X, F)
        away_head = np.sum(nX @ turns["head"].T * mesh.face_normals(V, F), axis=1) <= 0
        away_cat = np.sum(nX @ turns["body"].T * mesh.face_normals(cat, F), axis=1) <= 0
        flips = int((away_head & away_cat).sum())
        bend = np.percentile(dihedral_change(X, V, F, pairs)[across], 99)
        own = np.percentile(dihedral_change(cat, V, F, pairs)[across], 99)
        print(f"horse head on cat body, part stiffness {stiffness:g}: head {errors['head']:.4f}, "
              f"body {errors['body']:.4f} of the diagonal after rigid alignment; flipped {flips}; "
              f"neck bending change {bend:.3f} rad (the cat's own {own:.3f})")
        assert flips == 0 and bend <= own
        if stiffness > 1:
            assert errors["head"] < 0.01 and errors["body"] < 0.01


@pytest.mark.parametrize("sizes", ["normalise", "keep"])
def test_merge_brings_a_donor_twice_the_size_to_the_body_scale_unless_kept(sizes):
    # §3.1: every model normalised before blending, so a head from a creature
    # twice the size comes at the body's scale; "keep" keeps the donor's.
    from deformation_morph.core import part_spec, primitives
    V, F = primitives.creature(primitives.CAT, resolution=1)
    found = part_spec.evaluate_groups(
        {"head": {"around": ["marker.nose"], "radius": 0.12},
         "neck": {"difference": [{"around": ["marker.nose"], "radius": 0.22}, "head"]}},
        V, F, {"marker.nose": int(np.argmax(V[:, 0]))})
    head, neck = found["head"] > 0, found["neck"] > 0
    _, Wv, _ = regions.conjunction_weights(
        V, F, {"body": (~head & ~neck) * 1.0, "head": head * 1.0}, [neck])
    donor = 2.0 * V + [0.3, -0.2, 0.5]
    X = parts.merge(V, F, np.stack([V, donor]), Wv, sizes=sizes)
    ratio = mesh.bounding_box_diagonal(X[head]) / mesh.bounding_box_diagonal(V[head])
    print(f"\nmerged head / body model's head extent, sizes {sizes}: {ratio:.3f}")
    if sizes == "normalise":
        assert abs(ratio - 1.0) < 0.1
        assert np.abs(X - X.mean(0) - (V - V.mean(0))).max() < 1e-6 * mesh.bounding_box_diagonal(V)
    else:
        assert abs(ratio - 2.0) < 0.2
