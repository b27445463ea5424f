# SPDX-License-Identifier: GPL-3.0-or-later
"""Deformation transfer on meshes the project makes itself.

Two kinds of truth, with no shared data:

* one creature in two tessellations (resolutions 1 and 2: 778 and 3,106
  vertices, other triangles) bent by one known space deformation: the
  transferred target must land where the same deformation puts it;
* the cat's head turned rigidly, carried onto the dog (another shape and
  topology): the dog's head must turn by the same angle and stay rigid.

The subdivision keeps the cage's vertices first, so cage vertex i is
vertex i at every resolution: those are the markers.
"""

import pickle

import numpy as np
import pytest

from deformation_morph.core.correspond import similarity_from_markers
from deformation_morph.core.errors import InputError
from deformation_morph.core.mesh import bounding_box_diagonal
from deformation_morph.core.mirror import side_weights, split_displacement
from deformation_morph.core.primitives import CAT, DOG, creature, icosphere
from deformation_morph.core.transfer import (TransferError, TransferSetup, displacement_copy,
                                             pair_triangles, transfer, triangle_correspondence)

CAGE_MARKERS = np.repeat(np.arange(0, 196, 4)[:, None], 2, axis=1)  # 49 cage vertices
NECK = np.array([0.55, 0.0, 0.75])


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def bend(V, pivot, axis, degrees, start, width):
    """Turn each point about ``axis`` through ``pivot`` by ``degrees`` times a
    smoothstep of its x between ``start`` and ``start + width``."""
    s = np.clip((V[:, 0] - start) / width, 0, 1)
    s = s * s * (3 - 2 * s)
    R = np.stack([rotation(axis, a) for a in np.radians(degrees) * s])
    return np.einsum("nij,nj->ni", R, V - pivot) + pivot


def nod_and_turn(V):
    """A known smooth deformation: the head nods up 35° and turns 20°."""
    V = bend(V, NECK, [0, 1, 0], -35, 0.5, 0.25)
    return bend(V, NECK, [0, 0, 1], 20, 0.6, 0.2)


def turn_head(V, degrees=40.0):
    """The head (beyond x = 0.9) turned rigidly about the vertical at the neck."""
    return bend(V, NECK, [0, 0, 1], degrees, 0.75, 0.15)


def made_pair(target_params, source_name, target_name):
    """The cat at resolution 1 onto a creature at resolution 2, set up."""
    Vs, Fs = creature(CAT, resolution=1)
    Vt, Ft = creature(target_params, resolution=2)
    return Vs, Fs, Vt, Ft, TransferSetup.build(Vs, Fs, Vt, Ft, CAGE_MARKERS,
                                               source_name=source_name, target_name=target_name)


@pytest.fixture(scope="module")
def cat_two_ways():
    return made_pair(CAT, "cat-1", "cat-2")


@pytest.fixture(scope="module")
def cat_to_dog():
    return made_pair(DOG, "cat", "dog")


def test_two_tessellations_of_one_creature_follow_a_known_deformation(cat_two_ways):
    Vs, Fs, Vt, Ft, setup = cat_two_ways
    truth = nod_and_turn(Vt)
    X = setup.transfer(nod_and_turn(Vs))
    D = setup.displacement_copy(nod_and_turn(Vs))
    diag = bounding_box_diagonal(Vt)
    ours = np.linalg.norm(X - truth, axis=1) / diag
    copy = np.linalg.norm(D - truth, axis=1) / diag
    # Measured 0.00046 mean / 0.0056 largest against 0.0011 / 0.020 for the copy.
    assert ours.mean() < 0.001 and ours.max() < 0.01, (ours.mean(), ours.max())
    assert ours.mean() < 0.6 * copy.mean() and ours.max() < 0.5 * copy.max()
    assert setup.report["unpaired"] == 0 and setup.report["components"] == 1


def test_rest_pose_gives_the_target_back(cat_two_ways):
    Vs, _, Vt, _, setup = cat_two_ways
    X = setup.transfer(Vs)
    assert np.abs(X - Vt).max() < 1e-9 * bounding_box_diagonal(Vt)


def test_a_rigid_head_turn_turns_another_creatures_head(cat_to_dog):
    Vs, _, Vt, _, setup = cat_to_dog
    X, D = setup.transfer(turn_head(Vs)), setup.displacement_copy(turn_head(Vs))
    head = Vt[:, 0] > 1.0
    diag = bounding_box_diagonal(Vt)

    def turn(Y):
        s, R, t = similarity_from_markers(Vt[head], Y[head])
        residual = np.linalg.norm(s * Vt[head] @ R.T + t - Y[head], axis=1).mean() / diag
        return np.degrees(np.arccos((np.trace(R) - 1) / 2)), s, residual

    angle, scale, residual = turn(X)
    copy_angle, _, copy_residual = turn(D)
    # Measured 40.8° (the cat's head turns 40.3° beyond x = 0.9), scale 1.005,
    # residual 0.0034; the copy turns it 32° and bends it (0.0087).
    assert abs(angle - 40.0) < 3.0 and abs(scale - 1) < 0.02, (angle, scale)
    assert residual < 0.006 and residual < 0.6 * copy_residual, (residual, copy_residual)
    assert abs(copy_angle - 40) > abs(angle - 40)


def test_many_poses_in_one_batch_equal_one_at_a_time(cat_to_dog):
    Vs, _, _, _, setup = cat_to_dog
    poses = np.stack([turn_head(Vs, a) for a in (-30, 10, 25)] + [nod_and_turn(Vs)])
    batch = transfer(setup, poses)
    singles = np.stack([setup.transfer(p) for p in poses])
    assert batch.shape == (4, setup.n_target, 3)
    assert np.allclose(batch, singles, atol=1e-10)
    assert np.allclose(setup.transfer(poses, chunk=3), batch, atol=1e-10)
    blocks = list(setup.iter_transfer(poses, chunk=3))
    assert [b.shape[0] for _, b in blocks] == [3, 1]
    assert np.array_equal(np.concatenate([b for _, b in blocks]), setup.transfer(poses, chunk=3))
    # A bad pose anywhere stops the run before the first block.
    bad = poses.copy()
    bad[3, 0] = np.inf
    with pytest.raises(TransferError):
        next(setup.iter_transfer(bad, chunk=1))


def test_translation_is_the_poses_own_movement(cat_to_dog):
    Vs, _, Vt, _, setup = cat_to_dog
    shift = np.array([0.3, -0.2, 0.5])
    X = setup.transfer(Vs + shift)
    s, R, _ = setup.similarity
    assert np.allclose(X, Vt + s * R @ shift, atol=1e-9)
    # A turned head moves the dog's centroid as the copy does, not elsewhere.
    X, D = setup.transfer(turn_head(Vs)), displacement_copy(setup, turn_head(Vs))
    assert np.allclose(X.mean(axis=0), D.mean(axis=0), atol=1e-9)


def test_the_setup_pickles_without_its_factor_and_gives_the_same_poses(cat_to_dog):
    Vs, _, _, _, setup = cat_to_dog
    blob = pickle.dumps(setup)
    clone = pickle.loads(blob)
    assert clone._factor is None
    assert np.array_equal(clone.transfer(turn_head(Vs)), setup.transfer(turn_head(Vs)))
    # The matrix travels, the correspondence is not redone: the blob is small.
    assert len(blob) < 20e6


def test_bad_poses_raise_an_input_error_naming_the_object(cat_to_dog):
    Vs, _, _, _, setup = cat_to_dog
    with pytest.raises(TransferError, match="cat: pose 'Smile' has 777 vertices.*778"):
        setup.transfer(Vs[None, :-1], names=["Smile"])
    bad = Vs.copy()
    bad[5] = np.nan
    with pytest.raises(InputError, match="'Brow'.*NaN.*first: \\[5\\]"):
        setup.transfer(np.stack([Vs, bad]), names=["Rest", "Brow"])
    with pytest.raises(InputError, match=r"cat: poses must be \(k, 778, 3\)"):
        setup.transfer(np.zeros((2, 778, 2)))
    # A pose of zeros (a lost export) was carried as the target shrunk to a point.
    with pytest.raises(TransferError, match="'Lost' has all its 778 vertices at one point"):
        setup.transfer(np.stack([Vs, np.zeros_like(Vs)]), names=["Rest", "Lost"])


def test_bad_markers_and_meshes_raise_an_input_error(cat_to_dog):
    Vs, Fs, Vt, Ft, _ = cat_to_dog
    with pytest.raises(TransferError, match="outside"):
        TransferSetup.build(Vs, Fs, Vt, Ft, [[0, 0], [1, 1], [2, 10 ** 6]])
    bad = Vt.copy()
    bad[7] = np.nan
    with pytest.raises(TransferError, match="dog: 1 vertices have NaN"):
        TransferSetup.build(Vs, Fs, bad, Ft, CAGE_MARKERS, target_name="dog")


def test_a_degenerate_source_triangle_and_a_collapsing_one_give_no_nan(cat_to_dog):
    Vs, Fs, Vt, Ft, _ = cat_to_dog
    F = np.vstack([Fs, [[Fs[0, 0], Fs[0, 0], Fs[0, 1]]]])
    setup = TransferSetup.build(Vs, F, Vt, Ft, CAGE_MARKERS)
    pose = turn_head(Vs)
    pose[Fs[5, 1]] = pose[Fs[5, 0]]  # triangle 5 collapses in the pose
    X = setup.transfer(pose)
    assert np.isfinite(X).all()
    assert np.linalg.norm(X - setup.transfer(turn_head(Vs)), axis=1).mean() \
        < 0.002 * bounding_box_diagonal(Vt)


def test_a_correspondence_for_other_meshes_is_refused(cat_to_dog):
    Vs, Fs, Vt, Ft, setup = cat_to_dog
    c = triangle_correspondence(Vs, Fs, Vt, Ft, CAGE_MARKERS, wrap_options={})
    with pytest.raises(TransferError, match="correspondence was made for"):
        TransferSetup(Vt, Ft, Vs, Fs, c)


def test_pieces_duplicates_fins_and_degenerate_triangles(cat_to_dog):
    """A dog with an eye (a piece of its own just under the head's skin), a
    duplicated patch, a fin on an edge (non-manifold) and a zero-area
    triangle whose middle vertex is in no other: no NaN, the rest as for the
    clean dog, the eye moving with the head."""
    Vs, Fs, Vt, Ft, clean = cat_to_dog
    head = np.flatnonzero(Vt[:, 0] > 1.0)
    front = head[Vt[head, 0] > 1.15]
    top = front[np.argmax(Vt[front, 1] + Vt[front, 2])]
    Ve, Fe = icosphere(2, radius=0.02)
    eye_centre = Vt[top] + 0.06 * (Vt[head].mean(axis=0) - Vt[top])
    n = len(Vt)
    a, b = Ft[0, 0], Ft[0, 1]
    V = np.vstack([Vt, Ve + eye_centre, 0.5 * (Vt[a] + Vt[b]), Vt[a] + [0, 0, 0.05]])
    mid, fin = n + len(Ve), n + len(Ve) + 1
    F = np.vstack([Ft, Fe + n, Ft[100:110], [[a, b, mid], [a, b, fin]]])
    setup = TransferSetup.build(Vs, Fs, V, F, CAGE_MARKERS, target_name="dog with eye")
    assert setup.report["components"] == 2 and setup.report["loose"] == 1
    X = setup.transfer(turn_head(Vs))
    assert np.isfinite(X).all()
    diag = bounding_box_diagonal(Vt)
    # Same body as the clean dog's transfer (the wrap sees the extra triangles).
    body = np.linalg.norm(X[:n] - clean.transfer(turn_head(Vs)), axis=1) / diag
    assert body.mean() < 0.003, body.mean()
    # The eye keeps its shape and goes where the head around it goes.
    eye = slice(n, n + len(Ve))
    s, R, t = similarity_from_markers(V[eye], X[eye])
    assert abs(s - 1) < 0.05
    near = head[np.linalg.norm(Vt[head] - eye_centre, axis=1) < 0.08]
    head_move = (X[near] - Vt[near]).mean(axis=0)
    eye_move = (X[eye] - V[eye]).mean(axis=0)
    assert np.linalg.norm(eye_move - head_move) < 0.25 * np.linalg.norm(head_move)
    # The vertex in a zero-area triangle only follows the copy.
    assert np.allclose(X[mid], setup.displacement_copy(turn_head(Vs))[mid])


def test_target_triangles_no_source_faces_are_reported_not_fatal():
    """A ball floating far above the back: none of the cat's triangles is
    near it, so all its triangles are unpaired, reported as one cluster, and
    the transfer still runs."""
    Vs, Fs = creature(CAT, resolution=1)
    Vt, Ft = creature(CAT, resolution=2)
    Vb, Fb = icosphere(1, radius=0.05)
    centre = np.array([0.0, 0.0, 1.6])
    V, F = np.vstack([Vt, Vb + centre]), np.vstack([Ft, Fb + len(Vt)])
    c = triangle_correspondence(Vs, Fs, V, F, CAGE_MARKERS, wrap_options={"reverse": 0.0})
    assert c.report["unpaired"] == len(Fb)
    cluster = c.report["unpaired_clusters"][0]
    assert cluster["triangles"] == len(Fb)
    assert np.allclose(cluster["centroid"], centre, atol=0.01)
    setup = TransferSetup(Vs, Fs, V, F, c)
    assert any("no source triangle" in w for w in setup.report["warnings"])
    assert np.array_equal(setup.unpaired, c.unpaired)
    X = setup.transfer(nod_and_turn(Vs))
    assert np.isfinite(X).all()


def test_pairs_cover_every_target_and_every_source_triangle(cat_to_dog):
    Vs, Fs, Vt, Ft, setup = cat_to_dog
    c = triangle_correspondence(Vs, Fs, Vt, Ft, CAGE_MARKERS, wrap_options={})
    pairs, unpaired = pair_triangles(c.wrapped, Fs, Vt, Ft)
    assert np.array_equal(np.unique(pairs[:, 1]), np.arange(len(Ft)))
    assert np.array_equal(np.unique(pairs[:, 0]), np.arange(len(Fs)))
    # Compatible partners only, except the reported ones.
    from deformation_morph.core.mesh import face_normals
    dots = np.einsum("ij,ij->i", face_normals(c.wrapped, Fs)[pairs[:, 0]],
                     face_normals(Vt, Ft)[pairs[:, 1]])
    bad = np.unique(pairs[dots <= 0, 1])
    assert set(bad.tolist()) <= set(unpaired.tolist())


def test_frame_markers_turns_gradients_with_the_target():
    """The target turned 90° about z: with ``frame="markers"`` the result is the
    unturned one turned (to round-off: every step is equivariant); in the
    world frame the nod and turn happen about the wrong axes, and the set-up
    says so."""
    Vs, Fs = creature(CAT, resolution=1)
    Vt, Ft = creature(DOG, resolution=1)
    R = rotation([0, 0, 1], np.pi / 2)
    pose = nod_and_turn(Vs)
    plain = TransferSetup.build(Vs, Fs, Vt, Ft, CAGE_MARKERS, frame="markers").transfer(pose)
    turned = TransferSetup.build(Vs, Fs, Vt @ R.T, Ft, CAGE_MARKERS, frame="markers")
    assert turned.report["frame_rotation_degrees"] == pytest.approx(90, abs=5)
    diag = bounding_box_diagonal(Vt)
    error = np.linalg.norm(turned.transfer(pose) - plain @ R.T, axis=1) / diag
    assert error.max() < 1e-9, error.max()
    world = TransferSetup.build(Vs, Fs, Vt @ R.T, Ft, CAGE_MARKERS)
    assert any("--frame markers" in w for w in world.report["warnings"])
    wrong = np.linalg.norm(world.transfer(pose) - plain @ R.T, axis=1) / diag
    assert wrong.mean() > 0.01, wrong.mean()                                    # 0.038


def test_side_weights_and_split_halves_add_up():
    V = np.array([[-1.0, 0, 0], [-0.05, 0, 0], [0, 0, 0], [0.05, 0, 0], [1.0, 0, 0]])
    w = side_weights(V, seam=0.2)
    assert w[0] == 0 and w[-1] == 1 and w[2] == pytest.approx(0.5)
    assert 0 < w[1] < 0.5 < w[3] < 1 and w[1] + w[3] == pytest.approx(1)
    assert np.array_equal(side_weights(V), [0, 0, 0.5, 1, 1])
    rng = np.random.default_rng(3)
    pose = V + rng.normal(size=V.shape)
    first, second = split_displacement(V, pose, w)
    assert np.allclose(first + second - V, pose)
    assert np.allclose(first[0], V[0]) and np.allclose(second[-1], V[-1])
    with pytest.raises(InputError, match="split weights"):
        split_displacement(V, pose, w[:3])
    with pytest.raises(InputError, match="zero length"):
        side_weights(V, normal=(0, 0, 0))
