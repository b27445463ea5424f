# SPDX-License-Identifier: GPL-3.0-or-later
"""core.depth: depth PNGs in millimetres, back-projection, masks, normals and the z-buffer."""

import numpy as np
import pytest

from deformation_morph.core import depth, png
from deformation_morph.core.depth import DepthError, Intrinsics
from deformation_morph.core.png import PngError

K = Intrinsics(120.0, 110.0, 39.5, 29.5)


def test_depth_png_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png at all")
    with pytest.raises(PngError, match="bad.png: not a PNG"):
        depth.read_depth_png(bad)
    with pytest.raises(DepthError, match="16-bit millimetres"):
        depth.write_depth_png(tmp_path / "far.png", np.full((2, 2), 70.0))


def test_depth_png_in_millimetres(tmp_path):
    d = np.array([[0.0, 1.2344], [2.5, np.nan]])
    path = tmp_path / "mm.png"
    depth.write_depth_png(path, d)
    np.testing.assert_array_equal(png.read_png(path), [[0, 1234], [2500, 0]])
    np.testing.assert_allclose(depth.read_depth_png(path), [[0, 1.234], [2.5, 0]])


def test_frame_paths_in_natural_order(tmp_path):
    for name in ("frame10.png", "frame2.png", "frame1.exr", "notes.txt"):
        (tmp_path / name).write_bytes(b"")
    names = [p.rsplit("/", 1)[-1] for p in depth.depth_frame_paths(str(tmp_path))]
    assert names == ["frame1.exr", "frame2.png", "frame10.png"]
    with pytest.raises(DepthError, match="not a folder"):
        depth.depth_frame_paths(str(tmp_path / "missing"))


def test_intrinsics_parse_and_lens():
    assert Intrinsics.parse("500,510,319.5,239.5") == Intrinsics(500, 510, 319.5, 239.5)
    with pytest.raises(DepthError, match="four numbers"):
        Intrinsics.parse("1,2,3")
    with pytest.raises(DepthError, match="> 0"):
        Intrinsics(0, 1, 0, 0)
    # 50 mm on a 36 mm sensor, 640 px wide: fx = 50/36*640.
    k = Intrinsics.from_lens(50, 36, 640, 480)
    assert k.fx == pytest.approx(50 / 36 * 640) and k.fy == pytest.approx(k.fx)
    assert (k.cx, k.cy) == (319.5, 239.5)
    kv = Intrinsics.from_lens(50, 24, 640, 480, sensor_fit="VERTICAL")
    assert kv.fy == pytest.approx(50 / 24 * 480)


def test_backproject_inverts_projection_and_masks():
    rng = np.random.default_rng(2)
    d = rng.uniform(1.0, 3.0, size=(60, 80))
    d[5, 7] = 0.0
    mask = depth.foreground_mask(d, near=1.2, far=2.8, threshold=2.5)
    assert not mask[5, 7]
    assert np.all(d[mask] >= 1.2) and np.all(d[mask] < 2.5)
    P, pix = depth.backproject(d, K, mask)
    assert len(P) == mask.sum()
    uv = depth.project(P, K)
    np.testing.assert_allclose(uv, pix[:, ::-1].astype(float), atol=1e-9)
    np.testing.assert_allclose(P[:, 2], d[mask])


def test_render_depth_of_a_plane_and_a_sphere_is_exact():
    # A tilted plane z = 2 + 0.3 x as two big triangles: every pixel's depth is analytic.
    V = np.array([[-5, -5, 2 - 1.5], [5, -5, 2 + 1.5], [5, 5, 2 + 1.5], [-5, 5, 2 - 1.5]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    d, face = depth.render_depth(V, F, K, 80, 60)
    v, u = np.mgrid[0:60, 0:80]
    a = (u - K.cx) / K.fx
    expected = 2.0 / (1.0 - 0.3 * a)  # z = 2 + 0.3 x with x = a z
    np.testing.assert_allclose(d, expected, rtol=1e-12)
    assert np.all(face >= 0)
    # A fine sphere of radius 0.5 at z = 3: hits lie on the sphere, misses outside its outline.
    from deformation_morph.core.primitives import icosphere
    Vs, Fs = icosphere(4)
    Vs = Vs / np.linalg.norm(Vs, axis=1, keepdims=True) * 0.5 + [0, 0, 3]
    ds, _ = depth.render_depth(Vs, Fs, K, 80, 60)
    P, _ = depth.backproject(ds, K)
    r = np.linalg.norm(P - [0, 0, 3], axis=1)
    assert len(P) > 300
    assert np.all(r < 0.5 + 1e-9) and np.all(r > 0.49)  # inscribed facets: at most 1% inside
    assert np.all(P[:, 2] < 3.0)  # only the near half is seen


def test_depth_normals_of_a_plane_face_the_camera():
    V = np.array([[-5, -5, 2 - 1.5], [5, -5, 2 + 1.5], [5, 5, 2 + 1.5], [-5, 5, 2 - 1.5]], float)
    d, _ = depth.render_depth(V, np.array([[0, 1, 2], [0, 2, 3]]), K, 80, 60)
    n = depth.depth_normals(d, K)
    inner = n[1:-1, 1:-1].reshape(-1, 3)
    expected = np.array([0.3, 0.0, -1.0]) / np.sqrt(1.09)
    np.testing.assert_allclose(inner, np.broadcast_to(expected, inner.shape), atol=1e-9)
    assert np.all(np.isnan(n[0]))  # the border has no central difference


def test_vertex_visibility_hides_the_far_side_and_occluded_vertices():
    from deformation_morph.core.primitives import icosphere
    Vs, Fs = icosphere(3)
    front = Vs * 0.3 + [0, 0, 2.0]
    back = Vs * 0.3 + [0, 0, 3.0]  # right behind the front sphere: hidden
    V = np.concatenate([front, back])
    F = np.concatenate([Fs, Fs + len(Vs)])
    seen = depth.vertex_visibility(V, F, K, 80, 60, tolerance=0.01)
    near_side = front[:, 2] < 2.0 - 0.05
    far_side = front[:, 2] > 2.0 + 0.15  # the rim itself is a pixel wide: either way
    assert seen[:len(Vs)][near_side].all()
    assert not seen[:len(Vs)][far_side].any()
    assert not seen[len(Vs):].any()


def test_view_round_trip_and_frame():
    camera_to_model = np.eye(4)
    camera_to_model[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    camera_to_model[:3, 3] = [0.2, -3.0, 1.0]
    view = depth.View(K, 80, 60, camera_to_model)
    P = np.array([[0.1, 0.5, 1.0], [-0.3, 0.0, 1.2]])
    np.testing.assert_allclose(view.to_model(view.to_camera(P)), P, atol=1e-12)
    with pytest.raises(DepthError, match="expects 80x60"):
        view.frame(np.zeros((10, 10)))
