# SPDX-License-Identifier: GPL-3.0-or-later
import numpy as np
import pytest

from deformation_morph.core import meshfile
from dmtest import shared_data, uv_sphere


def _quad_and_triangle():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0.5, 0.25]], dtype=float)
    return meshfile.Polygons.from_lists(V, [[0, 1, 2, 3], [1, 4, 2]])


@pytest.mark.parametrize("suffix", [".obj", ".off", ".ply"])
def test_round_trip_keeps_order_and_polygons(tmp_path, suffix):
    mesh = _quad_and_triangle()
    path = tmp_path / f"m{suffix}"
    meshfile.write_mesh(path, mesh.V, mesh)
    back = meshfile.read_mesh(path)
    assert np.allclose(back.V, mesh.V)
    assert [p.tolist() for p in back.polygon_list()] == [[0, 1, 2, 3], [1, 4, 2]]


def test_stl_round_trip_merges_corners(tmp_path):
    V, F = uv_sphere(8, 6)
    path = tmp_path / "s.stl"
    meshfile.write_mesh(path, V, F)
    back = meshfile.read_mesh(path)
    assert len(back.V) == len(V) and len(back.loop_totals) == len(F)
    Fb, _ = back.triangles()
    # same triangles as point triples, whatever the vertex numbering
    key = lambda P, T: sorted(map(tuple, np.round(np.sort(P[T].reshape(len(T), -1), 1), 5)))
    assert key(back.V, Fb) == key(V.astype(np.float32).astype(float), F)


def test_ascii_stl_and_binary_ply(tmp_path):
    (tmp_path / "a.stl").write_text(
        "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n"
        "endloop\nendfacet\nendsolid t\n")
    m = meshfile.read_mesh(tmp_path / "a.stl")
    assert len(m.V) == 3 and m.loop_totals.tolist() == [3]
    header = ("ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
              "property float y\nproperty float z\nelement face 1\n"
              "property list uchar int vertex_indices\nend_header\n").encode()
    body = np.array([0, 0, 0, 1, 0, 0, 0, 1, 0], "<f4").tobytes() + bytes([3]) \
        + np.array([0, 1, 2], "<i4").tobytes()
    (tmp_path / "b.ply").write_bytes(header + body)
    m = meshfile.read_mesh(tmp_path / "b.ply")
    assert np.allclose(m.V[1], [1, 0, 0]) and m.loop_vertices.tolist() == [0, 1, 2]


def test_obj_with_texture_indices_and_negative_indices(tmp_path):
    (tmp_path / "t.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1/1 2/1/1 3/1/1\nf -3 -2 -1\n")
    m = meshfile.read_mesh(tmp_path / "t.obj")
    assert m.loop_vertices.tolist() == [0, 1, 2, 0, 1, 2]


@pytest.mark.parametrize("content, message", [
    (None, "no such file"),
    ("", "no vertices"),
    ("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "outside"),
    ("garbage\n", "OFF header"),
    ("OFF\n3 1 0\n0 0 0\n1 0\n", "ends before"),
    ("OFF\n3 1 0\n0 0 0\n1 0 x\n0 1 0\n3 0 1 2\n", "cannot be read"),
])
def test_bad_files_name_the_file(tmp_path, content, message):
    path = tmp_path / ("bad.off" if content != "" else "bad.obj")
    if content is not None:
        path.write_text(content)
    with pytest.raises(meshfile.MeshFileError, match=message) as info:
        meshfile.read_mesh(path)
    assert str(path) in str(info.value)


def test_unknown_suffix():
    with pytest.raises(meshfile.MeshFileError, match="unknown mesh format"):
        meshfile.read_mesh("x.fbx")


def test_reads_real_scape_and_sumner_files():
    scape = meshfile.read_mesh(shared_data("scape", "mesh000.off"))
    assert len(scape.V) == 12500 and len(scape.loop_totals) == 25000
    horse = meshfile.read_mesh(shared_data("sumner_deftransfer", "horse", "horse-reference.obj"))
    assert len(horse.V) == 8431
