# SPDX-License-Identifier: GPL-3.0-or-later
"""Meshes the project makes itself: closed, clean, and creatures in correspondence."""

import dataclasses

import numpy as np
import pytest

from deformation_morph.core import primitives as P
from deformation_morph.core.mesh import check_mesh, edge_face_counts, face_normals


def _signed_volume(V, F):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _clean(V, F, allow=()):
    problems = [p for p in check_mesh(V, F) if p.kind not in allow]
    assert problems == [], [p.message for p in problems]


def _euler(V, F):
    E, _ = edge_face_counts(F)
    return len(V) - len(E) + len(F)


def test_uv_sphere_closed_outward_and_round():
    V, F = P.uv_sphere(24, 12, radius=2.0)
    assert V.shape == (24 * 11 + 2, 3) and F.shape == (2 * 24 * 11, 3)
    assert F.dtype == np.int64 and V.dtype == np.float64
    _clean(V, F)
    assert _euler(V, F) == 2
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), 2.0)
    # Outward: positive volume, a bit under the sphere's 4/3 pi r^3.
    vol = _signed_volume(V, F)
    assert 0.9 * (4 / 3) * np.pi * 8 < vol < (4 / 3) * np.pi * 8


def test_uv_sphere_rejects_too_few_segments():
    with pytest.raises(ValueError, match="n_u >= 3"):
        P.uv_sphere(2, 5)


def test_icosphere_counts_and_radius():
    for level in range(3):
        V, F = P.icosphere(level, radius=0.5)
        assert V.shape == (10 * 4 ** level + 2, 3)
        assert F.shape == (20 * 4 ** level, 3)
        _clean(V, F)
        assert _euler(V, F) == 2
        np.testing.assert_allclose(np.linalg.norm(V, axis=1), 0.5)
        assert _signed_volume(V, F) > 0


def test_grid_is_flat_with_boundary_and_up_normals():
    V, F = P.subdivided_grid(4, 3, size=(2.0, 1.5))
    assert V.shape == (20, 3) and F.shape == (24, 3)
    _clean(V, F, allow=("boundary",))
    np.testing.assert_allclose(face_normals(V, F), np.tile([0.0, 0.0, 1.0], (24, 1)))
    np.testing.assert_allclose(V.min(axis=0), [-1.0, -0.75, 0.0])
    np.testing.assert_allclose(V.max(axis=0), [1.0, 0.75, 0.0])


def test_midpoint_subdivision_keeps_surface_and_old_vertices():
    V, F = P.subdivided_grid(2, 2)
    V2, F2 = P.subdivide(V, F, 2, method="midpoint")
    assert len(F2) == 16 * len(F)
    np.testing.assert_array_equal(V2[:len(V)], V)
    assert np.allclose(V2[:, 2], 0.0)
    # Area is unchanged by midpoint splits.
    area = lambda V, F: 0.5 * np.linalg.norm(  # noqa: E731
        np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    assert area(V2, F2) == pytest.approx(area(V, F))
    _clean(V2, F2, allow=("boundary",))


def test_loop_subdivision_smooths_towards_the_sphere():
    V, F = P.icosphere(0)
    V2, F2 = P.subdivide(V, F, 3, method="loop")
    _clean(V2, F2)
    assert _euler(V2, F2) == 2
    r = np.linalg.norm(V2, axis=1)
    # Loop shrinks a polyhedron but evens out its radius a lot.
    before = np.linalg.norm(P.subdivide(V, F, 3, method="midpoint")[0], axis=1)
    assert r.std() / r.mean() < 0.25 * (before.std() / before.mean())
    # A flat grid stays flat: Loop's masks are affine.
    G, FG = P.subdivided_grid(3, 3)
    G2, _ = P.subdivide(G, FG, 2)
    assert np.allclose(G2[:, 2], 0.0)


def test_subdivision_of_two_shapes_shares_triangles():
    V, F = P.icosphere(1)
    W = V * [1.0, 2.0, 0.5]
    (_, Fa), (_, Fb) = P.subdivide(V, F, 2), P.subdivide(W, F, 2)
    np.testing.assert_array_equal(Fa, Fb)


def test_subdivide_rejects_unknown_method():
    V, F = P.icosphere(0)
    with pytest.raises(ValueError, match="unknown subdivision method"):
        P.subdivide(V, F, 1, method="sqrt3")


def test_catmull_clark_of_a_cube_converges_inside_it():
    V = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=float)
    Q = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4],
                  [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
    V2, Q2 = P.catmull_clark(V, Q, 3)
    assert Q2.shape == (6 * 64, 4)
    F = P.quads_to_triangles(Q2)
    _clean(V2, F)
    assert _euler(V2, F) == 2
    assert _signed_volume(V2, F) > 0
    assert V2.min() > 0.0 and V2.max() < 1.0
    # Symmetric about the centre.
    np.testing.assert_allclose(V2.mean(axis=0), [0.5, 0.5, 0.5], atol=1e-12)


def test_catmull_clark_rejects_open_meshes():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    with pytest.raises(ValueError, match="closed manifold quad mesh"):
        P.catmull_clark(V, np.array([[0, 1, 2, 3]]))


@pytest.mark.parametrize("name", sorted(P.PRESETS))
def test_creature_is_a_closed_clean_outward_surface(name):
    V, F = P.creature(P.PRESETS[name])
    assert V.dtype == np.float64 and F.dtype == np.int64
    assert 2500 <= len(V) <= 6000
    _clean(V, F)  # no degenerate, non-manifold, boundary edges, pieces or loose vertices
    assert _euler(V, F) == 2  # one closed sphere-like surface
    assert _signed_volume(V, F) > 0
    # Standing on the ground, facing +x, symmetric about y = 0.
    assert -0.05 < V[:, 2].min() < 0.05
    mirrored = V * [1.0, -1.0, 1.0]
    d = np.linalg.norm(mirrored[:, None, :3] - V[None, ::7, :3], axis=2).min(axis=0)
    assert d.max() < 1e-9


def test_presets_share_topology_and_differ_in_shape():
    shapes = {name: P.creature(p) for name, p in P.PRESETS.items()}
    F0 = shapes["cat"][1]
    for name, (V, F) in shapes.items():
        np.testing.assert_array_equal(F, F0, err_msg=name)
    cat, horse = shapes["cat"][0], shapes["horse"][0]
    assert cat.shape == horse.shape
    # The horse is much taller than the cat (legs and neck).
    assert np.ptp(horse[:, 2]) > 1.4 * np.ptp(cat[:, 2])


def test_every_parameter_moves_vertices_but_not_triangles():
    V0, F0 = P.creature(P.CAT)
    for f in dataclasses.fields(P.CreatureParams):
        if f.name == "resolution":
            continue
        V, F = P.creature(P.CAT, **{f.name: getattr(P.CAT, f.name) * 1.3 + 5.0 * (
            f.name.endswith("angle") or f.name.endswith("pitch") or f.name.endswith("curl"))})
        np.testing.assert_array_equal(F, F0, err_msg=f.name)
        assert np.abs(V - V0).max() > 1e-3, f"{f.name} changes nothing"
        _clean(V, F)


def test_ear_angle_turns_the_ears_by_90_degrees_and_more():
    # The ears are the vertices that move when only the ear angle changes.
    V0, F = P.creature(P.CAT, ear_angle=0.0)
    V1, F1 = P.creature(P.CAT, ear_angle=120.0)
    np.testing.assert_array_equal(F, F1)
    moved = np.linalg.norm(V1 - V0, axis=1)
    assert 0 < (moved > 1e-6).sum() < 0.2 * len(V0)
    tip = np.argmax(moved)
    # The ear's root: vertices on the tip's side that hardly moved.
    root = (moved > 1e-6) & (moved < 0.1 * moved.max()) & (np.sign(V0[:, 1]) == np.sign(V0[tip, 1]))
    axis0, axis1 = V0[tip] - V0[root].mean(axis=0), V1[tip] - V1[root].mean(axis=0)
    cos = axis0 @ axis1 / np.linalg.norm(axis0) / np.linalg.norm(axis1)
    assert np.degrees(np.arccos(cos)) > 90.0
    assert V1[tip, 2] < V0[tip, 2]              # from pricked up to hanging
    assert abs(V1[tip, 1]) > abs(V0[tip, 1])    # and outward
    _clean(V1, F1)


def test_resolution_sets_the_vertex_count_four_times_per_level():
    counts = [len(P.creature(P.CAT, resolution=r)[0]) for r in range(4)]
    for lo, hi in zip(counts, counts[1:]):
        assert 3.9 < hi / lo < 4.1
    V, F = P.creature(P.HORSE, resolution=3)
    _clean(V, F)


def test_creature_rejects_negative_resolution():
    with pytest.raises(ValueError, match="resolution must be >= 0"):
        P.creature(P.CAT, resolution=-1)
