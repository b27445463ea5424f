# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import collide, mesh
from dmtest import uv_sphere


def ear_into_head(depth=0.15, tilt_degrees=30.0):
    """A head (unit sphere) and an ear (a thin closed ellipsoid, 0.15 x 0.15 x
    0.6) leaning on it with its tip ``depth`` inside the head: what a morph
    leaves when a dog's ear turns into a cat's. One mesh, two components.

    Returns V, F, ear vertex indices, head vertex indices, head faces mask.
    """
    Vh, Fh = uv_sphere(48, 32, 1.0)
    Ve, Fe = uv_sphere(24, 12, 1.0)
    Ve = Ve * [0.15, 0.15, 0.6]
    a = np.radians(tilt_degrees)
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Ve = Ve @ Rx.T
    # Slide the ear along its axis towards the head until the tip is `depth` in.
    axis = Rx @ [0, 0, 1.0]
    centre = axis * 1.6
    for _ in range(60):
        tip = (Ve + centre)[np.argmin(np.linalg.norm(Ve + centre, axis=1))]
        centre -= axis * (depth - (1 - np.linalg.norm(tip))) * 0.5
    V = np.vstack([Vh, Ve + centre])
    F = np.vstack([Fh, Fe + len(Vh)])
    ear = np.arange(len(Vh), len(V))
    head = np.arange(len(Vh))
    head_faces = np.zeros(len(F), dtype=bool)
    head_faces[:len(Fh)] = True
    return V, F, ear, head, head_faces


def test_winding_number_of_a_closed_mesh():
    V, F = uv_sphere(32, 24, 1.0)
    rng = np.random.default_rng(0)
    P = rng.uniform(-1.5, 1.5, size=(2000, 3))
    r = np.linalg.norm(P, axis=1)
    clear = np.abs(r - 1) > 0.02  # away from the faceted surface
    w = collide.winding_number(P[clear], V, F)
    assert np.allclose(w[r[clear] < 1], 1.0, atol=1e-9)
    assert np.allclose(w[r[clear] > 1], 0.0, atol=1e-9)
    assert (collide.inside_closed_mesh(P[clear], V, F) == (r[clear] < 1)).all()
    # Chunking does not change the answer.
    assert np.allclose(collide.winding_number(P[:50], V, F, chunk_elements=1),
                       collide.winding_number(P[:50], V, F))


def test_nearest_vertex_test_agrees_with_winding_number_on_a_sphere():
    V, F = uv_sphere(32, 24, 1.0)
    N = mesh.vertex_normals(V, F)
    rng = np.random.default_rng(1)
    P = rng.normal(size=(2000, 3))
    P *= (rng.uniform(0.5, 1.5, 2000) / np.linalg.norm(P, axis=1))[:, None]
    clear = np.abs(np.linalg.norm(P, axis=1) - 1) > 0.03
    inside, _, _ = collide.inside_by_nearest(P[clear], V, N)
    assert (inside == collide.inside_closed_mesh(P[clear], V, F)).all()


def test_ear_is_pushed_out_of_the_head():
    V, F, ear, head, head_faces = ear_into_head(depth=0.15)
    Vh, Fh = V[head], F[head_faces]
    before = collide.inside_closed_mesh(V[ear], Vh, Fh)
    assert before.sum() > 10
    depth = (1 - np.linalg.norm(V[ear], axis=1)).max()
    eps = 0.01
    result = collide.refine_interpenetration(V, F, ear, head, epsilon=eps, w_s=1.0, w_d=0.1)
    after = collide.inside_closed_mesh(result.V[ear], Vh, Fh)
    moved = np.linalg.norm(result.V - V, axis=1)
    diag = mesh.bounding_box_diagonal(V)
    print(f"\near {before.sum()} of {len(ear)} vertices inside, deepest {depth:.3f}; after "
          f"{result.iterations} solves {after.sum()} inside "
          f"(inside counts {result.inside_counts}); largest displacement "
          f"{result.max_displacement:.3f} ({result.max_displacement / diag:.3f} "
          f"of the diagonal), mean over the ear {moved[ear].mean():.4f}")
    assert result.converged and after.sum() == 0
    assert np.abs(result.V[head] - V[head]).max() == 0  # the head does not move
    # Small: no more than the penetration plus the margin, with some slack
    # for the smooth field; the far end of the ear barely moves.
    assert result.max_displacement < 1.5 * (depth + eps)
    far_end = ear[np.argsort(np.linalg.norm(V[ear], axis=1))[-20:]]
    assert moved[far_end].max() < 0.25 * result.max_displacement
    # The ear keeps its shape: no triangle flips.
    ear_faces = ~head_faces
    n0, n1 = mesh.face_normals(V, F[ear_faces]), mesh.face_normals(result.V, F[ear_faces])
    assert (np.sum(n0 * n1, axis=1) > 0).all()


def test_smoothing_weight_spreads_the_push():
    V, F, ear, head, _ = ear_into_head(depth=0.1)
    stiff = collide.refine_interpenetration(V, F, ear, head, 0.01, w_s=10.0, w_d=0.01)
    loose = collide.refine_interpenetration(V, F, ear, head, 0.01, w_s=0.0, w_d=0.01)
    moved_stiff = np.linalg.norm(stiff.V - V, axis=1)[ear]
    moved_loose = np.linalg.norm(loose.V - V, axis=1)[ear]
    # Without smoothing only the offending vertices move; with it, many more.
    assert (moved_stiff > 1e-3).sum() > 2 * (moved_loose > 1e-3).sum()
    assert stiff.converged and loose.converged


def test_nothing_inside_leaves_the_mesh_alone():
    V, F, ear, head, _ = ear_into_head(depth=-0.1)  # tip 0.1 outside
    result = collide.refine_interpenetration(V, F, ear, head, 0.01)
    assert result.iterations == 0 and result.converged
    assert np.array_equal(result.V, V)


def test_bad_parts_are_reported():
    V, F, ear, head, _ = ear_into_head()
    with pytest.raises(ValueError, match="share"):
        collide.refine_interpenetration(V, F, ear, np.r_[head, ear[:1]], 0.01)
    with pytest.raises(ValueError, match="damping"):
        collide.refine_interpenetration(V, F, ear, head, 0.01, w_d=0.0)


def test_refine_shapes_handles_each_sample():
    V, F, ear, head, head_faces = ear_into_head(depth=0.1)
    V_out, _, _, _, _ = ear_into_head(depth=-0.1)
    X, results = collide.refine_shapes(np.stack([V, V_out]), F, ear, head, 0.01)
    assert results[0].iterations > 0 and results[1].iterations == 0
    assert not collide.inside_closed_mesh(X[0][ear], V[head], F[head_faces]).any()
    assert np.array_equal(X[1], V_out)


def horned_head_bent_in(bend_degrees=170.0):
    """One closed mesh: a unit sphere with a horn-like ear (1.4 long) grown
    from its north pole, the ear then bent over about a hinge at its base so
    its tip sinks into the head. The head's closed surface for the inside
    test is the sphere itself (the ear covers only its polar cap).

    Returns V (bent), F, ear mask, head sphere V0.
    """
    V0, F = uv_sphere(48, 40, 1.0)
    theta = np.arccos(np.clip(V0[:, 2], -1, 1))
    th0 = np.radians(25)
    ear = theta < th0
    t = 1 - theta / th0  # 1 at the pole, 0 on the ear's base ring
    V = V0.copy()
    V[ear] *= (1 + 1.4 * t[ear] ** 1.5)[:, None]
    V[ear, :2] *= (1 - 0.6 * t[ear])[:, None]
    hinge = np.array([0, 0, np.cos(th0)])
    angle = np.radians(bend_degrees) * np.clip((V[:, 2] - hinge[2]) / 1.5, 0, 1)
    P = V - hinge
    bent = V.copy()
    bent[ear, 1] = (P[:, 1] * np.cos(angle) - P[:, 2] * np.sin(angle))[ear] + hinge[1]
    bent[ear, 2] = (P[:, 1] * np.sin(angle) + P[:, 2] * np.cos(angle))[ear] + hinge[2]
    return bent, F, ear, V0


def test_attached_ear_is_pushed_out_and_stays_attached():
    V, F, ear, V0 = horned_head_bent_in()
    before = collide.inside_closed_mesh(V[ear], V0, F)
    depth = (1 - np.linalg.norm(V[ear], axis=1)).max()
    assert before.sum() > 20 and depth > 0.2
    result = collide.refine_interpenetration(V, F, ear, ~ear, epsilon=0.01, w_s=1.0, w_d=0.1)
    after = collide.inside_closed_mesh(result.V[ear], V0, F)
    moved = np.linalg.norm(result.V - V, axis=1)
    theta = np.arccos(np.clip(V0[:, 2], -1, 1))
    base = ear & (theta > np.radians(25) * 0.85)  # the ear's root ring and the next
    ear_faces = ear[F].any(axis=1)
    n0, n1 = mesh.face_normals(V, F[ear_faces]), mesh.face_normals(result.V, F[ear_faces])
    flips = int((np.sum(n0 * n1, axis=1) <= 0).sum())
    print(f"\nattached ear: {before.sum()} of {ear.sum()} vertices inside, deepest {depth:.3f}; "
          f"after {result.iterations} solves {after.sum()} inside; largest displacement "
          f"{result.max_displacement:.3f}, at the root {moved[base].max():.4f}; "
          f"{flips} of {ear_faces.sum()} ear triangles flipped (the tip pressed flat)")
    assert result.converged and after.sum() == 0
    assert result.max_displacement < 1.2 * (depth + 0.01)
    assert moved[base].max() < 0.1 * result.max_displacement  # the root stays attached
    assert np.abs(result.V[~ear] - V[~ear]).max() == 0
    assert flips <= 0.01 * ear_faces.sum()
