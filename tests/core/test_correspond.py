# SPDX-License-Identifier: GPL-3.0-or-later
"""Marker-guided non-rigid ICP (eq. 9) on meshes the project makes itself.

The made creatures of one resolution are in correspondence by construction,
so wrapping the cat onto a re-tessellated, moved and scaled dog has a known
answer for every vertex: the dog's own vertex of the same index. That is the
accuracy these tests hold the fit to, not only its distance to the surface.
"""

import numpy as np
import pytest

from deformation_morph.core import correspond as cc
from deformation_morph.core.closest import SurfaceQuery
from deformation_morph.core.mesh import MeshError, bounding_box_diagonal, vertex_normals
from deformation_morph.core.primitives import (CAT, DOG, creature, icosphere, subdivide,
                                               subdivided_grid)
from deformation_morph.core.solve import available_backends
from dmtest import farthest_points


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


SIMILARITY = (1.7, rotation([0.2, 0.3, 1.0], 0.8), np.array([3.0, -1.0, 2.0]))


@pytest.fixture(scope="module")
def cat_dog():
    """Cat template; dog target split 1:4 (another topology), moved and scaled.

    Returns the template, the target, the true position of every template
    vertex on the target and 30 marker pairs.
    """
    Vc, Fc = creature(CAT, resolution=1)
    Vd, Fd = creature(DOG, resolution=1)
    Vt, Ft = subdivide(Vd, Fd, 1, method="midpoint")  # old vertices keep their indices
    Vt = cc.apply_similarity(Vt, SIMILARITY)
    truth = Vt[:len(Vd)]
    picked = farthest_points(Vc, 30)
    return Vc, Fc, Vt, Ft, truth, np.c_[picked, picked]


@pytest.fixture(scope="module")
def wrapped(cat_dog):
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    return cc.correspond(Vc, Fc, Vt, Ft, markers)


def truth_error(result, truth, Vt):
    return np.linalg.norm(result.vertices - truth, axis=1) / bounding_box_diagonal(Vt)


def test_wrap_finds_the_true_correspondence(cat_dog, wrapped):
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    err = truth_error(wrapped, truth, Vt)
    # Measured 0.0027 mean, 0.008 at the 90th percentile (of the diagonal).
    assert err.mean() < 0.005, err.mean()
    assert np.percentile(err, 90) < 0.015
    rep = wrapped.report
    assert rep["mean_distance_rel"] < 1e-3 and rep["max_distance_rel"] < 0.02, rep
    assert rep["coverage_max_rel"] < 0.05, rep     # the dog's ears, snout and tail are reached
    assert rep["marker_max"] / rep["target_diagonal"] < 2e-3, rep
    assert rep["matched"] > 0.97 and rep["flipped"] < 0.02, rep


def test_icp_beats_markers_alone(cat_dog, wrapped):
    """The closest-point levels must improve on the marker-only first solve."""
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    first = cc.correspond(Vc, Fc, Vt, Ft, markers, schedule=cc.default_schedule()[:1])
    assert truth_error(wrapped, truth, Vt).mean() < 0.7 * truth_error(first, truth, Vt).mean()
    assert wrapped.report["mean_distance_rel"] < 0.2 * first.report["mean_distance_rel"]


def test_result_is_in_the_target_frame_and_maps_back(cat_dog, wrapped):
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    s, R, t = wrapped.similarity
    assert np.isclose(np.linalg.det(R), 1.0)
    # The recovered similarity is the one applied to the dog (up to the
    # cat-dog shape difference): close in scale and rotation.
    assert abs(s / SIMILARITY[0] - 1) < 0.25
    assert np.degrees(np.arccos(np.clip((np.trace(R.T @ SIMILARITY[1]) - 1) / 2, -1, 1))) < 15
    back = wrapped.in_template_frame()
    assert np.allclose(cc.apply_similarity(back, wrapped.similarity), wrapped.vertices)


def test_a_similar_copy_is_matched_exactly():
    """A target that is the template moved, turned and scaled: the wrap must
    be that similarity, vertex for vertex."""
    V, F = creature(CAT, resolution=1)
    target = cc.apply_similarity(V, SIMILARITY)
    picked = farthest_points(V, 6)
    result = cc.correspond(V, F, target, F, np.c_[picked, picked])
    err = np.linalg.norm(result.vertices - target, axis=1) / bounding_box_diagonal(target)
    assert err.max() < 1e-4, err.max()
    assert np.allclose(result.in_template_frame(), V, atol=1e-4 * bounding_box_diagonal(V))


def test_weights_mean_the_same_at_any_size(cat_dog, wrapped):
    """Lengths are in the template's edge length: scaling both meshes by 1000
    scales the answer and changes nothing else."""
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    big = cc.correspond(1000 * Vc, Fc, 1000 * Vt, Ft, markers)
    assert np.allclose(big.vertices, 1000 * wrapped.vertices, atol=1e-6 * 1000)
    assert np.isclose(big.report["mean_distance_rel"], wrapped.report["mean_distance_rel"])


def test_progress_and_cancel(cat_dog):
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    seen = []
    cc.correspond(Vc, Fc, Vt, Ft, markers, progress=lambda f, msg: seen.append((f, msg)))
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)
    assert all("phase" in msg for _, msg in seen)
    asked = []

    def cancel():
        asked.append(1)
        return len(asked) > 3

    with pytest.raises(cc.CorrespondenceCancelled, match="cancelled"):
        cc.correspond(Vc, Fc, Vt, Ft, markers, cancel=cancel)
    assert len(asked) == 4


def test_later_solves_reuse_the_factorisation(cat_dog, wrapped):
    """By default a factorisation per weight level where the back-end keeps its
    symbolic analysis (cvxopt: only the numbers are redone), and every later
    iteration's numbers redone too; else two a run (the markers-only solve,
    the first closest level) and the other solves conjugate gradients on the
    last factor. Either way the fit is about the same."""
    from deformation_morph.core.solve import default_backend

    levels = len(cc.default_schedule())
    per_level = default_backend(refactoring=True) == "cvxopt"
    solvers = [entry["solver"] for entry in wrapped.log]
    assert solvers.count("factor") == (levels if per_level else 2)
    later = "refactor" if per_level else "pcg"
    assert solvers.count(later) > 0
    assert solvers.count(later) + solvers.count("reuse") == len(solvers) - solvers.count("factor")
    assert all(entry["cg_sweeps"] <= 5 for entry in wrapped.log)
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    other = cc.correspond(Vc, Fc, Vt, Ft, markers, refactor_ratio=1000.0 if per_level else 1.0)
    assert [e["solver"] for e in other.log].count("factor") == (2 if per_level else levels)
    diag = bounding_box_diagonal(Vt)
    assert abs(truth_error(other, truth, Vt).mean() - truth_error(wrapped, truth, Vt).mean()) < 3e-4
    # The solves' fits, before untangling: its region-by-region choices can
    # tip either way on a hair's difference and move a region by an edge.
    solved = [cc.correspond(Vc, Fc, Vt, Ft, markers, untangle=0, refactor_ratio=ratio)
              for ratio in (None, 1000.0 if per_level else 1.0)]
    assert np.abs(solved[0].vertices - solved[1].vertices).max() / diag < 0.01
    # Sweeps on the level's factor instead of its iterations' own: the same fit.
    swept = cc.correspond(Vc, Fc, Vt, Ft, markers, untangle=0, refactor_iterations=False)
    assert "refactor" not in [e["solver"] for e in swept.log]
    assert np.abs(swept.vertices - solved[0].vertices).max() / diag < 0.01


@pytest.mark.parametrize("backend", [b for b in ("cholespy", "scipy")
                                     if b in available_backends()])
def test_every_back_end_wraps_alike(cat_dog, wrapped, backend):
    """Where cvxopt has no wheel (macOS) the fit factors with cholespy, or SuperLU:
    two factorisations a run instead of one per level, about the same fit."""
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    other = cc.correspond(Vc, Fc, Vt, Ft, markers, backend=backend)
    assert [e["solver"] for e in other.log].count("factor") == 2
    diag = bounding_box_diagonal(Vt)
    assert abs(truth_error(other, truth, Vt).mean() - truth_error(wrapped, truth, Vt).mean()) < 3e-4
    # The solves' fits before untangling (its choices tip on a hair's difference).
    solved = [cc.correspond(Vc, Fc, Vt, Ft, markers, untangle=0, backend=b)
              for b in (None, backend)]
    assert np.abs(solved[0].vertices - solved[1].vertices).max() / diag < 0.01


def test_pcg_solves_an_spd_system():
    import scipy.sparse as sp

    from deformation_morph.core.solve import factorize

    rng = np.random.default_rng(4)
    n = 300
    L = sp.diags([-np.ones(n - 1), 2.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1])
    A0 = (L + sp.identity(n)).tocsc()
    A = (A0 + sp.diags(rng.uniform(0, 0.5, n))).tocsc()  # a changed diagonal
    B = rng.normal(size=(n, 3))
    X, sweeps, converged = cc._pcg(A, B, np.zeros_like(B), factorize(A0).solve, 1e-10, 100)
    assert converged and sweeps < 30
    assert np.allclose(A @ X, B, atol=1e-8)


def test_paper_schedule_follows_the_paper():
    phases = cc.paper_schedule()
    assert phases[0].w_smooth == 1 and phases[0].w_closest == 0 and phases[0].w_marker == 10
    later = phases[1:]
    assert len(later) == 4 and [p.w_marker for p in later] == [1, 1, 1, 1]
    assert later[0].w_closest == 1 and later[-1].w_closest == pytest.approx(50)
    assert all(a.w_closest < b.w_closest for a, b in zip(later, later[1:]))


def test_similarity_from_markers_recovers_a_known_transform():
    rng = np.random.default_rng(5)
    P = rng.normal(size=(20, 3))
    s, R, t = cc.similarity_from_markers(P, cc.apply_similarity(P, SIMILARITY))
    assert np.isclose(s, SIMILARITY[0]) and np.allclose(R, SIMILARITY[1])
    assert np.allclose(t, SIMILARITY[2])
    # A mirrored target still gets a rotation, not a reflection.
    _, R, _ = cc.similarity_from_markers(P, P * [-1, 1, 1])
    assert np.isclose(np.linalg.det(R), 1.0)
    with pytest.raises(MeshError, match="at least 3"):
        cc.similarity_from_markers(P[:2], P[:2])


@pytest.mark.parametrize("side", [0, 1])
def test_similarity_from_markers_refuses_points_at_one_point_or_on_a_line(side):
    """Partners all one vertex gave scale 0 (the wrap then blamed the
    template's edges); points on a line leave the turn about it to rounding
    (the wrap failed, matching 72%)."""
    rng = np.random.default_rng(5)
    P = rng.normal(size=(20, 3)) + 1e4                    # far from the origin too
    sides = ("cat.obj", "dog.obj")
    for bad, words in ((np.full_like(P, 1e4 + 0.3), "are all at one point"),
                       (np.outer(rng.normal(size=20), [1, 2, 3]) + 1e4, "all lie on one line")):
        pair = (bad, P) if side == 0 else (P, bad)
        with pytest.raises(MeshError, match=f"pairs.txt: the markers' 20 vertices of "
                                            f"{sides[side]} {words}"):
            cc.similarity_from_markers(*pair, name="pairs.txt", sides=sides)
    # Nearly on a line, but not to rounding: still a similarity.
    thin = np.outer(rng.normal(size=20), [1, 2, 3]) + 1e-3 * rng.normal(size=(20, 3))
    s, R, t = cc.similarity_from_markers(thin, cc.apply_similarity(thin, SIMILARITY))
    assert np.isclose(s, SIMILARITY[0]) and np.allclose(R, SIMILARITY[1], atol=1e-6)


def test_two_pieces_each_with_markers():
    """A template of two separate spheres wraps onto two moved ellipsoids."""
    V, F = icosphere(level=2)
    V2 = np.vstack([V, V + [3, 0, 0]])
    F2 = np.vstack([F, F + len(V)])
    target = V2 * [1.2, 0.9, 1.0] + [0.5, 0, 0]
    picked = np.r_[farthest_points(V, 6), len(V) + farthest_points(V, 6)]
    result = cc.correspond(V2, F2, target, F2, np.c_[picked, picked])
    assert np.isfinite(result.vertices).all()
    assert result.report["mean_distance_rel"] < 1e-3
    assert result.report["coverage_max_rel"] < 0.01
    assert result.report["pieces_left"] == 0


def test_a_stray_vertex_changes_neither_the_wrap_nor_its_figures(cat_dog, wrapped):
    """A vertex in no triangle far off (an OBJ's leftover) used to widen the
    diagonal every tolerance and figure is a share of: the wrap stopped a
    solve early, 1.9 % of the diagonal off at worst, and its report read
    ten times closer than it was."""
    Vc, Fc, Vt, Ft, _, markers = cat_dog
    stray = Vt.mean(axis=0) + 10 * np.ptp(Vt, axis=0)
    result = cc.correspond(Vc, Fc, np.vstack([Vt, stray]), Ft, markers)
    diag = bounding_box_diagonal(Vt)
    assert np.abs(result.vertices - wrapped.vertices).max() < 1e-9 * diag
    for figure in ("mean_distance_rel", "matched", "coverage_max_rel", "target_diagonal"):
        assert result.report[figure] == pytest.approx(wrapped.report[figure], rel=1e-9)


def test_an_unmarked_piece_the_fit_reaches_takes_part():
    """Markers on one of two pieces: the other, placed near its own target
    piece (stretched twice along x) by the markers, is reached and pulled
    out to the stretched ends, not left out (measured: coverage 1.0 % of
    the diagonal, 2.4 % when only marked pieces pull)."""
    V, F = icosphere(level=2)
    V2 = np.vstack([V, V + [3, 0, 0]])
    F2 = np.vstack([F, F + len(V)])
    target = np.vstack([V, V * [2.0, 1.0, 1.0] + [3, 0, 0]])
    picked = farthest_points(V, 6)
    result = cc.correspond(V2, F2, target, F2, np.c_[picked, picked])
    assert result.report["pieces_left"] == 0 and result.report["warnings"] == []
    assert result.report["coverage_max_rel"] < 0.015


@pytest.mark.parametrize("extra", ["copy", "sphere", "floor"])
def test_an_unmarked_piece_away_from_the_template_leaves_the_wrap_alone(cat_dog, wrapped, extra):
    """A target piece with no marker that the fit reaches nowhere (a second
    character, a prop, a floor) does not pull the template: it used to drag it off,
    at exit 0 (a dog copy beside the dog: 3.4 % of the diagonal off on
    average, 95 % at worst). The report counts it and warns."""
    Vc, Fc, Vt, Ft, _, markers = cat_dog
    size = np.ptp(Vt, axis=0)
    if extra == "copy":
        V_extra, F_extra = Vt + [0, 1.5 * size[1], 0], Ft
    elif extra == "sphere":
        V_extra, F_extra = icosphere(3, 0.15 * size.max())
        V_extra = V_extra + Vt.mean(axis=0) + [0, 0.8 * size[1], 0]
    else:  # a floor four times the target's size a little below it
        V_extra, F_extra = subdivided_grid(20, 20, size=(4 * size[0], 4 * size[1]))
        V_extra = V_extra + [Vt[:, 0].mean() - 2 * size[0], Vt[:, 1].mean() - 2 * size[1],
                             Vt[:, 2].min() - 0.1 * size[2]]
    V2, F2 = np.vstack([Vt, V_extra]), np.vstack([Ft, F_extra + len(Vt)])
    result = cc.correspond(Vc, Fc, V2, F2, markers)
    off = np.linalg.norm(result.vertices - wrapped.vertices, axis=1) / bounding_box_diagonal(Vt)
    assert off.max() < 1e-4
    assert result.report["pieces_left"] == 1
    assert result.report["pieces_left_vertices"] == len(V_extra)
    # Its figures are those of the dog alone: the extra piece neither widens
    # the diagonal they are shares of, nor counts as uncovered.
    for figure in ("target_diagonal", "matched", "mean_distance_rel", "coverage_max_rel"):
        assert result.report[figure] == pytest.approx(wrapped.report[figure], rel=1e-6)
    assert "1 of its 2 pieces" in result.report["warnings"][0]
    assert wrapped.report["pieces_left"] == 0 and wrapped.report["warnings"] == []


@pytest.mark.parametrize("markers, message", [
    (np.array([[0, 1], [2, 99999]]), "target vertex 99999"),
    (np.array([[-1, 1], [2, 3]]), "template vertex -1"),
    (np.array([[0, 1], [0, 2], [3, 4]]), "template vertex 0 is paired with several"),
    (np.zeros((2, 3), dtype=int), "shape"),
    (np.array([[0.5, 1], [2, 3]]), "whole numbers"),
])
def test_bad_markers_are_named(markers, message):
    V, F = icosphere(level=1)
    with pytest.raises(MeshError, match=message):
        cc.correspond(V, F, V, F, markers, name="t.obj", target_name="u.obj")


def test_bad_meshes_are_named():
    V, F = icosphere(level=1)
    markers = np.c_[np.arange(4), np.arange(4)]
    bad = V.copy()
    bad[3] = np.nan
    with pytest.raises(MeshError, match="u.obj: has NaN"):
        cc.correspond(V, F, bad, F, markers, name="t.obj", target_name="u.obj")
    with pytest.raises(MeshError, match="t.obj: has no triangles"):
        cc.correspond(V, F[:0], V, F, markers, name="t.obj", target_name="u.obj")
    with pytest.raises(MeshError, match="2 markers; aligning the template with the target "
                                        "needs at least 3"):
        cc.correspond(V, F, V, F, markers[:2])


def test_read_markers_formats(tmp_path):
    files = {
        "plain.txt": "# template target\n12 345\n7 8  # a comment\n\n",
        "counted.cons": "2\n12, 345\n7, 8\n",
        "list.yml": "source:\n  reference: a.obj\nmarkers:\n  - \"12:345\"  # nose\n  - '7:8'\n",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
        assert cc.read_markers(tmp_path / name).tolist() == [[12, 345], [7, 8]], name
    (tmp_path / "wrong.cons").write_text("3\n1, 2\n3, 4\n")
    with pytest.raises(MeshError, match="says 3 pairs, the file has 2"):
        cc.read_markers(tmp_path / "wrong.cons")
    (tmp_path / "empty.txt").write_text("# nothing\n")
    with pytest.raises(MeshError, match="empty.txt: no marker pairs"):
        cc.read_markers(tmp_path / "empty.txt")
    with pytest.raises(MeshError, match="cannot read marker file"):
        cc.read_markers(tmp_path / "missing.txt")


def test_closest_points_reported_lie_on_the_target(cat_dog, wrapped):
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    ok = wrapped.closest_faces >= 0
    on_surface = SurfaceQuery(Vt, Ft).distances(wrapped.closest_points[ok])
    assert on_surface.max() < 1e-9 * bounding_box_diagonal(Vt)
    assert np.allclose(wrapped.distances, SurfaceQuery(Vt, Ft).distances(wrapped.vertices))


def test_degenerate_and_loose_vertices_stay_finite():
    """A zero-area sliver and a vertex in no triangle: no NaN, and the loose
    vertex does not spoil the report."""
    V, F = icosphere(level=2)
    n = len(V)
    V2 = np.vstack([V, V[F[0, 0]], [5.0, 5.0, 5.0]])
    F2 = np.vstack([F, [F[0, 0], F[0, 1], n]])  # vertex n sits on F[0, 0]: zero area
    target = V * [1.3, 1.0, 0.8]
    picked = np.arange(0, n, 7)
    result = cc.correspond(V2, F2, target, F, np.c_[picked, picked])
    assert np.isfinite(result.vertices).all()
    assert result.report["mean_distance_rel"] < 1e-3, result.report
    # The loose vertex follows the markers' similarity and nothing else.
    assert np.allclose(result.vertices[-1], cc.apply_similarity(V2[-1:], result.similarity)[0],
                       atol=1e-6)


def test_untangle_mends_a_pleat_and_keeps_the_rest():
    """A vertex pushed across its neighbours along the surface (a pleat, the
    fold the solve leaves most) is smoothed back; vertices far from it and
    fixed ones do not move."""
    V, F = icosphere(3)
    surface = SurfaceQuery(V, F)
    X = V.copy()
    i = 0
    ring = np.unique(F[np.any(F == i, axis=1)])
    ring = ring[ring != i]
    # Past the far side of its ring, then back onto the sphere: on the surface, folded.
    pushed = V[i] + 2.5 * (V[ring[0]] - V[i])
    X[i] = pushed / np.linalg.norm(pushed)
    before = cc._facing_away(X, F, surface)
    assert before.sum() >= 2
    fixed = np.zeros(len(V), dtype=bool)
    fixed[ring[1]] = True
    out, folded = cc._untangle(X, F, surface, fixed, rounds=5, rings=1, smooth=3)
    assert not cc._facing_away(out, F, surface).any() and not folded.any()
    moved = np.any(out != X, axis=1)
    assert moved.any() and surface.distances(out[moved]).max() < 1e-9  # back on the surface
    far = np.linalg.norm(V - V[i], axis=1) > 0.6
    np.testing.assert_array_equal(out[far], X[far])
    np.testing.assert_array_equal(out[ring[1]], X[ring[1]])
    # Off: the fold stays; the report counts it.
    kept, folded = cc._untangle(X, F, surface, fixed, rounds=0, rings=1, smooth=3)
    assert kept[i].tolist() == X[i].tolist()
    np.testing.assert_array_equal(folded, before)


def test_smoothest_takes_a_dent_out_of_the_template():
    """Re-solved for the wrap's smoothness alone with the rest held, dented
    vertices of the undeformed template go back where they were (every map
    the identity is the one shape with no smoothness or identity cost), and
    nothing else moves."""
    V, F = creature(CAT, resolution=1)
    picked = farthest_points(V, 10)
    problem = cc.correspond(V, F, V, F, np.c_[picked, picked], untangle=0).state.problem
    X0 = problem.X0
    free = np.zeros(len(V), dtype=bool)
    free[F[:12].ravel()] = True
    dented = X0.copy()
    dented[free] += np.random.default_rng(3).normal(scale=0.3, size=(free.sum(), 3))
    out = problem.smoothest(dented, free)
    np.testing.assert_allclose(out[free], X0[free], atol=1e-6)
    np.testing.assert_array_equal(out[~free], dented[~free])


def test_mend_pleats_takes_the_pleats_the_untangle_leaves(cat_dog):
    """The made cat onto the dog: the untangle leaves a pleat (on the head),
    the mending takes it out without moving a marker or anything far from
    it, folding nothing, and the moved vertices stay near the target
    (measured: three vertices moved, back on it)."""
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    raw = cc.correspond(Vc, Fc, Vt, Ft, markers, untangle=0)
    problem = raw.state.problem
    X = raw.state.unknowns[:problem.n]
    fixed = np.zeros(problem.n, dtype=bool)
    fixed[markers[:, 0]] = True
    pairs, own = problem.face_pairs, problem.template_pleats

    def new_pleats(Y):
        return cc.pleated_triangles(Y, Fc, pairs) & ~own

    untangled, folded = cc._untangle(X, Fc, problem.surface, fixed, 20, 1, 3, problem.thin,
                                     own, pairs)
    assert new_pleats(untangled).sum() >= 1  # what there is to mend
    mended, folded_after = cc._mend_pleats(untangled, Fc, problem.surface, fixed, own, pairs,
                                           problem.smoothest, problem.thin, folded)
    assert new_pleats(mended).sum() == 0
    assert folded_after.sum() <= folded.sum()
    np.testing.assert_array_equal(folded_after, cc._facing_away(mended, Fc, problem.surface)
                                  & ~problem.thin)
    moved = np.any(mended != untangled, axis=1)
    assert moved.any() and not moved[fixed].any()
    W, _ = cc._vertex_graph(Fc, problem.n)
    near = cc._grow(W, cc._corners(Fc, new_pleats(untangled), problem.n), 3)
    assert not moved[~near].any()
    # Lifted a little at most: a tenth of an edge (the unit) off the target.
    assert problem.surface.distances(mended[moved]).max() < 0.1


def test_rotation_term_holds_a_bent_pose():
    """A pose of the same body (the cat's front half turned 80° about a
    near-vertical axis, blended over a band), with only 6 markers: the
    nearest-rotation term fits the true places better than the default
    (measured 0.034 against 0.048) and still reaches the surface; given per
    level it is read as such."""
    V, F = creature(CAT, resolution=1)
    x = V[:, 0]
    mid, band = np.median(x), 0.15 * np.ptp(x)
    t = np.clip((x - mid) / band + 0.5, 0.0, 1.0)[:, None]
    R = rotation([0.0, 0.3, 1.0], np.radians(80))
    centre = V.mean(axis=0)
    turned = (V - centre) @ R.T + centre
    target = (1 - t) * V + t * turned
    picked = farthest_points(V, 6)
    Vt, Ft = subdivide(target, F, 1, method="midpoint")  # another topology
    errors = {}
    for w in (0.0, 0.3, (0.3, 0.3, 0.3)):
        result = cc.correspond(V, F, Vt, Ft, np.c_[picked, picked], w_rotation=w)
        errors[str(w)] = float(np.mean(np.linalg.norm(result.vertices - target, axis=1)))
        assert result.report["mean_distance_rel"] < 2e-3, (w, result.report)
    assert errors["0.3"] < 0.85 * errors["0.0"], errors
    assert errors["(0.3, 0.3, 0.3)"] == pytest.approx(errors["0.3"], rel=1e-9), errors


@pytest.mark.parametrize("kind", ["t-junction", "sliver", "needle", "zero-edge"])
def test_a_thin_template_triangle_does_not_wreck_the_wrap(cat_dog, wrapped, kind):
    """Issue 12, 1: one zero-area triangle with distinct corners in the
    template (a T-junction's fill) used to wreck the fit with no warning
    (measured here: 62% matched, markers off by 1.5% of the diagonal, true
    error 0.022 against 0.003; the needle 58% matched). Thin triangles carry
    no map of their own now: the fit is the clean one's."""
    from dmtest import thin_defect

    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    V2, F2 = thin_defect(Vc, Fc, kind, face=100)
    result = cc.correspond(V2, F2, Vt, Ft, markers)
    rep, clean = result.report, wrapped.report
    assert rep["thin_triangles"] in (1, 2) and clean["thin_triangles"] == 0
    err = np.linalg.norm(result.vertices[:len(Vc)] - truth, axis=1) / bounding_box_diagonal(Vt)
    assert err.mean() < 1.1 * truth_error(wrapped, truth, Vt).mean(), err.mean()
    assert rep["matched"] >= clean["matched"] - 0.005, rep["matched"]
    assert rep["marker_max"] < 2 * clean["marker_max"] + 1e-9
    assert rep["mean_distance_rel"] < 2 * clean["mean_distance_rel"]
    # A vertex on a (a zero-length edge, a needle's tip) stays by it.
    if kind in ("needle", "zero-edge"):
        a, b = Fc[100, 0], Fc[100, 1]
        edge = np.linalg.norm(result.vertices[b] - result.vertices[a])
        assert np.linalg.norm(result.vertices[-1] - result.vertices[a]) < 0.05 * edge


# Warm starts (the live wrap): the previous result as a start.

def test_a_warm_start_with_the_same_markers_keeps_the_fit(cat_dog, wrapped):
    """Started from its own result, a wrap stays where it was, as accurate,
    and says what it reused. It starts from its own last solve, so the one
    iteration finds it at rest: measured 9e-5 of the diagonal on average,
    0.06 % at the 99th percentile, true error 0.00288 against the cold
    run's 0.00292 (from the repaired fit instead, where the solve pulls a
    repaired region back: 5e-4 and 0.9 % with two iterations)."""
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    again = cc.correspond(Vc, Fc, Vt, Ft, markers, start=wrapped)
    gap = np.linalg.norm(again.vertices - wrapped.vertices, axis=1) / bounding_box_diagonal(Vt)
    assert gap.mean() < 3e-4 and np.percentile(gap, 99) < 3e-3, (gap.mean(), gap.max())
    assert truth_error(again, truth, Vt).mean() <= truth_error(wrapped, truth, Vt).mean() * 1.05
    assert again.report["mean_distance_rel"] < 1e-3
    warm = again.report["warm_start"]
    assert warm["levels"] == 1 and warm["solves"] < wrapped.report["solves"]
    assert "factorisation" in warm["reused"] and warm["cold_seconds"] > 0
    assert "warm_start" not in wrapped.report


@pytest.mark.parametrize("change", ["moved", "added", "removed"])
def test_a_warm_start_after_a_marker_change_equals_a_cold_wrap(cat_dog, wrapped, change):
    """A marker moved to its neighbour's place, a marker added, one removed:
    the warm wrap from the old result lands where a cold wrap with the new
    markers does, to a small share of the diagonal, in fewer solves, and at
    least as close to the truth (measured: gaps 0.0007 / 0.0002 / 0.0011 of
    the diagonal on average; true error 0.0029 / 0.0029 / 0.0029 warm against
    0.0034 / 0.0029 / 0.0034 cold, in one solve against 13)."""
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    new = markers.copy()
    if change == "moved":
        ring = np.unique(Fc[np.any(Fc == new[3, 0], axis=1)])
        new[3, 1] = ring[ring != new[3, 0]][0]   # the target end slides one vertex
    elif change == "added":
        extra = farthest_points(Vc, 31)[-1]
        new = np.vstack([new, [extra, extra]])
    else:
        new = new[1:]
    cold = cc.correspond(Vc, Fc, Vt, Ft, new)
    warm = cc.correspond(Vc, Fc, Vt, Ft, new, start=wrapped)
    diag = bounding_box_diagonal(Vt)
    gap = np.linalg.norm(warm.vertices - cold.vertices, axis=1) / diag
    assert gap.mean() < 2e-3 and np.percentile(gap, 99) < 2e-2, (gap.mean(), gap.max())
    assert truth_error(warm, truth, Vt).mean() <= truth_error(cold, truth, Vt).mean() * 1.1
    assert abs(warm.report["marker_max"] - cold.report["marker_max"]) / diag < 2e-3
    assert warm.report["solves"] < cold.report["solves"]


def test_a_warm_starts_report_is_exact(cat_dog, wrapped):
    """A warm start's report tracks its closest points from one update to the
    next (``core.closest_tracking``) instead of searching afresh: after four
    warm starts (markers sliding one vertex each) its distances to the
    target, closest points and coverage equal exact queries of the result
    from scratch."""
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    result, new = wrapped, markers.copy()
    for k in range(4):
        ring = np.unique(Ft[np.any(Ft == new[k, 1], axis=1)])
        new[k, 1] = ring[ring != new[k, 1]][0]
        result = cc.correspond(Vc, Fc, Vt, Ft, new, start=result)
    assert result.state.trackers["vertices"].fresh < 0.2 * len(Vc)
    diag = bounding_box_diagonal(Vt)
    target = SurfaceQuery(Vt, Ft)
    assert np.allclose(result.distances, target.distances(result.vertices), rtol=1e-9,
                       atol=1e-12 * diag)
    normals = vertex_normals(result.vertices, Fc)
    points, faces, _ = target.query(result.vertices, normals, 60.0,
                                    max_distance=0.01 * diag)
    assert np.array_equal(faces >= 0, result.closest_faces >= 0)
    assert np.allclose(points, result.closest_points, rtol=0, atol=1e-9 * diag)
    coverage = SurfaceQuery(result.vertices, Fc).distances(Vt) / diag
    rep = result.report
    assert np.isclose(rep["coverage_mean_rel"], coverage.mean(), rtol=1e-9)
    assert np.isclose(rep["coverage_max_rel"], coverage.max(), rtol=1e-9)


def test_a_cold_wrap_that_prepares_tracking_gives_the_same_answers(cat_dog, wrapped):
    """``track=True`` (the live wrap's first wrap) takes the neighbourhoods
    in the cold run: the same result and report, and the first warm start
    from it answers most of its closest points from them."""
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    tracked = cc.correspond(Vc, Fc, Vt, Ft, markers, track=True)
    assert np.array_equal(tracked.vertices, wrapped.vertices)
    for field in ("mean_distance", "max_distance", "matched", "coverage_mean_rel",
                  "coverage_max_rel", "flipped"):
        assert tracked.report[field] == wrapped.report[field], field
    new = markers.copy()
    ring = np.unique(Ft[np.any(Ft == new[0, 1], axis=1)])
    new[0, 1] = ring[ring != new[0, 1]][0]
    warm = cc.correspond(Vc, Fc, Vt, Ft, new, start=tracked)
    trackers = warm.state.trackers
    assert trackers["vertices"].fresh < 0.2 * len(Vc)
    assert trackers["centroids"].fresh < 0.2 * len(Fc)
    assert trackers["coverage"].fresh < 0.2 * len(Vt)


def test_a_warm_start_of_other_meshes_is_refused(cat_dog, wrapped):
    Vc, Fc, Vt, Ft, truth, markers = cat_dog
    with pytest.raises(ValueError, match="same template and target"):
        cc.correspond(Vc, Fc, Vt * 1.01, Ft, markers, start=wrapped)
    with pytest.raises(ValueError, match="earlier run"):
        cc.correspond(Vc, Fc, Vt, Ft, markers, start="previous")
