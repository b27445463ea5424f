# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import regions


def grid(nx=41, ny=41, jitter=0.0, seed=0):
    """Unit square in the z = 0 plane, interior vertices jittered by a share of
    the spacing so edge paths do not line up with the true geodesics."""
    x, y = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    inner = (V[:, 0] > 0) & (V[:, 0] < 1) & (V[:, 1] > 0) & (V[:, 1] < 1)
    rng = np.random.default_rng(seed)
    V[inner, :2] += jitter / (nx - 1) * rng.uniform(-1, 1, (inner.sum(), 2))
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return V, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def cylinder(n_around=32, n_along=61, radius=0.3, length=2.0, jitter=0.0, seed=0):
    """Open tube along z; vertices of interior rings jittered along z and around
    by a share of the spacing, so edge paths zigzag."""
    rng = np.random.default_rng(seed)
    t = np.tile(np.linspace(0, 2 * np.pi, n_around, endpoint=False), n_along)
    z = np.repeat(np.linspace(0, length, n_along), n_around)
    inner = (z > 0) & (z < length)
    z[inner] += jitter * length / (n_along - 1) * rng.uniform(-1, 1, inner.sum())
    t[inner] += jitter * 2 * np.pi / n_around * rng.uniform(-1, 1, inner.sum())
    V = np.stack([radius * np.cos(t), radius * np.sin(t), z], 1)
    i = np.arange(n_along - 1)[:, None] * n_around
    j = np.arange(n_around)[None]
    a, b = (i + j).ravel(), (i + (j + 1) % n_around).ravel()
    return V, np.concatenate([np.stack([a, b, b + n_around], 1),
                              np.stack([a, b + n_around, a + n_around], 1)])


def gradient_norms(V, F, d):
    """|∇d| on every face of a piecewise-linear function d."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    cross = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cross, axis=1)
    N = cross / area2[:, None]
    g = sum(d[F[:, k]][:, None] * np.cross(N, (c - b, a - c, b - a)[k]) for k in range(3))
    return np.linalg.norm(g / area2[:, None], axis=1)


def test_faces_go_to_the_majority_part():
    F = np.array([[0, 1, 2], [1, 2, 3], [3, 4, 5]])
    head = np.array([1, 1, 0, 0, 0, 0.0])
    body = np.array([0, 0, 1, 1, 0, 0.0])
    labels, names = regions.faces_to_parts(F, {"head": head, "body": body})
    assert names == ["head", "body"]
    assert labels.tolist() == [0, 1, 1]  # face 2 has corner weight only in body
    labels, _ = regions.faces_to_parts(F, np.stack([head, np.zeros(6)]))
    assert labels.tolist() == [0, 0, -1]  # nothing painted on face 2
    with pytest.raises(ValueError, match="vertices"):
        regions.part_weight_matrix({"a": np.ones(3)}, n_vertices=6)


def test_boundary_of_a_band_splits_by_the_part_beyond_it():
    V, F = cylinder(jitter=0.0)
    z = V[:, 2]
    region = (z >= 0.8 - 1e-9) & (z <= 1.2 + 1e-9)
    labels = np.where(z < 0.8 - 1e-9, 0, np.where(z > 1.2 + 1e-9, 1, -1))
    rim = regions.region_boundary(F, region, len(V), labels, 2)
    assert np.allclose(z[rim[0]], 0.8) and np.allclose(z[rim[1]], 1.2)
    assert rim[0].sum() == 32 and rim[1].sum() == 32
    whole = regions.region_boundary(F, region, len(V))
    assert (whole == (rim[0] | rim[1])).all()
    # The paper's seam: vertices where faces of two parts meet.
    face_labels = (V[F, 2].mean(axis=1) > 1.0).astype(int)
    seam = regions.part_seam_vertices(F, face_labels, len(V))
    assert np.allclose(z[seam], 1.0) and seam.sum() == 32


def test_geodesic_distance_along_a_cylinder_matches_the_height():
    V, F = cylinder(jitter=0.3)
    z = V[:, 2]
    src = np.flatnonzero(z == 0)
    far = z > 0.2
    d = regions.geodesic_distance(V, F, src)
    rel = (d - z)[far] / z[far]
    h = regions.geodesic_distance(V, F, src, method="heat")
    hrel = (h - z)[far] / z[far]
    print(f"\ncylinder (jittered), distance from the bottom ring against the height: "
          f"Dijkstra relative error max {np.abs(rel).max():.3f} mean {np.abs(rel).mean():.3f}; "
          f"heat max {np.abs(hrel).max():.3f} mean {np.abs(hrel).mean():.3f}")
    # Edge paths can only be longer than the true geodesic.
    assert (d >= z - 1e-12).all()
    assert np.abs(rel).max() < 0.25 and np.abs(rel).mean() < 0.1
    assert np.abs(hrel).max() < 0.05 and np.abs(hrel).mean() < np.abs(rel).mean()


def test_heat_method_is_closer_and_smoother_than_dijkstra_from_a_point():
    V, F = grid(61, 61, jitter=0.3)
    c = int(np.argmin(np.linalg.norm(V - [0.5, 0.5, 0], axis=1)))
    true = np.linalg.norm(V - V[c], axis=1)
    far = true > 0.1
    faces = (true[F].min(axis=1) > 0.1) & (true[F].max(axis=1) < 0.45)
    out = {}
    for method in ("dijkstra", "heat"):
        d = regions.geodesic_distance(V, F, [c], method=method)
        rel = np.abs(d - true)[far] / true[far]
        g = gradient_norms(V, F, d)[faces]
        out[method] = (rel.max(), rel.mean(), g.std())
        print(f"\n{method}: relative error max {rel.max():.3f} mean {rel.mean():.3f}, "
              f"std of |grad d| {g.std():.3f} (1 for an exact distance: std 0)")
    # Dijkstra on the edge graph is within the grid's metric error (about 41%
    # across the diagonals at worst); the heat method is both closer and smoother.
    assert out["dijkstra"][0] < 0.45
    assert out["heat"][0] < 0.1 and out["heat"][1] < 0.03
    assert out["heat"][1] < 0.5 * out["dijkstra"][1]
    assert out["heat"][2] < 0.25 * out["dijkstra"][2]


def test_distance_stays_inside_the_region():
    V, F = grid(21, 21)
    region = V[:, 0] <= 0.5 + 1e-9
    d = regions.geodesic_distance(V, F, np.flatnonzero(V[:, 0] == 0), region)
    assert np.isinf(d[~region]).all()
    assert np.allclose(d[region], V[region, 0], atol=1e-12)


def test_ramp_is_a_partition_of_unity_with_0_and_1_at_the_right_ends():
    V, F = cylinder(jitter=0.3, seed=4)
    z = V[:, 2]
    base = (z < 0.7).astype(float)
    end = (z > 1.3).astype(float)
    conj = (z >= 0.7) & (z <= 1.3)
    for method in ("dijkstra", "heat"):
        names, Wv, Wf = regions.conjunction_weights(V, F, {"base": base, "end": end}, [conj],
                                                    method=method)
        assert names == ["base", "end"]
        assert np.allclose(Wv.sum(axis=0), 1.0) and np.allclose(Wf.sum(axis=0), 1.0)
        assert (Wv >= 0).all() and (Wf >= 0).all()
        assert (Wv[0, base > 0] == 1).all() and (Wv[1, end > 0] == 1).all()
        rim = regions.region_boundary(F, conj, len(V), (end > 0).astype(int) - (conj * 1), 2)
        assert np.allclose(Wv[0, rim[0]], 1.0) and np.allclose(Wv[1, rim[1]], 1.0)
        # Linear across: the end's weight follows the height through the band.
        lo, hi = z[rim[0]].mean(), z[rim[1]].mean()
        expected = np.clip((z - lo) / (hi - lo), 0, 1)
        err = np.abs(Wv[1, conj] - expected[conj]).max()
        print(f"\n{method}: ramp departs from the linear height ramp by {err:.3f} at most")
        assert err < 0.08


def test_ramp_weights_for_three_parts():
    D = np.array([[0.0, 1.0, 2.0, np.inf],
                  [1.0, 0.0, 2.0, np.inf],
                  [np.inf, np.inf, 2.0, np.inf]])
    W = regions.ramp_weights(D, fallback=np.array([0, 0, 0, 2]))
    assert np.allclose(W.sum(axis=0), 1)
    assert np.allclose(W[:, 0], [1, 0, 0]) and np.allclose(W[:, 1], [0, 1, 0])
    assert np.allclose(W[:, 2], [1 / 3, 1 / 3, 1 / 3])
    assert np.allclose(W[:, 3], [0, 0, 1])
    w = regions.linear_ramp(np.array([0.0, 0.5, 2.0, np.inf]), 1.0)
    assert np.allclose(w, [0, 0.5, 1, 1])


def test_unpainted_vertices_are_an_error_naming_them():
    V, F = grid(5, 5)
    with pytest.raises(ValueError, match="no part"):
        regions.conjunction_weights(V, F, {"a": (V[:, 0] < 0.5).astype(float)})


def test_cotangent_laplacian_is_exact_on_linear_functions():
    V, F = grid(15, 15, jitter=0.3)
    K = regions.cotangent_laplacian(V, F)
    interior = (V[:, 0] > 0) & (V[:, 0] < 1) & (V[:, 1] > 0) & (V[:, 1] < 1)
    f = 2 * V[:, 0] - 3 * V[:, 1]
    assert np.abs((K @ f)[interior]).max() < 1e-12
    assert abs(regions.mass_matrix(V, F).diagonal().sum() - 1.0) < 1e-12
