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
    ("OFF\n3 1 0\n0 0 0\n1 0\n", "line 4: a vertex needs 3 coordinates"),
    ("OFF\n3 1 0\n0 0 0\n1 0 0\n", "ends after line 4 with 2 vertices"),
    ("OFF\n3 1 0\n0 0 0\n1 0 x\n0 1 0\n3 0 1 2\n", "line 4: vertex: 'x' is not a number"),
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


# Issue 12, item 5: coordinates round-trip bit for bit, far from the origin too.

TEXT_AND_BINARY = [(".obj", False), (".off", False), (".ply", False), (".ply", True)]


@pytest.mark.parametrize("suffix, binary", TEXT_AND_BINARY)
def test_round_trip_is_bit_exact_far_from_the_origin(tmp_path, suffix, binary):
    V, F = uv_sphere(12, 8)
    rng = np.random.default_rng(5)
    V = V * rng.uniform(0.5, 2.0) + 1e6 + rng.normal(size=V.shape) * 1e-3
    path = tmp_path / f"far{suffix}"
    meshfile.write_mesh(path, V, F, binary=binary)
    back = meshfile.read_mesh(path)
    assert np.array_equal(back.V, V)            # %.9g was 0.14 % of the diagonal off here
    assert np.array_equal(back.triangles()[0], F)


@pytest.mark.parametrize("suffix, binary", TEXT_AND_BINARY)
def test_tiny_mesh_at_an_offset_keeps_its_triangles(tmp_path, suffix, binary):
    """A 1e-4-wide wrap at 1e3: nine digits leave four for its shape, and
    most triangles came back degenerate."""
    from deformation_morph.core.mesh import face_areas

    V, F = uv_sphere(10, 6, radius=1e-4)
    V = V + np.array([1234.5678, -987.654, 3e3])
    path = tmp_path / f"tiny{suffix}"
    meshfile.write_mesh(path, V, F, binary=binary)
    back = meshfile.read_mesh(path)
    assert np.array_equal(back.V, V)
    assert np.array_equal(face_areas(back.V, F), face_areas(V, F))


def test_random_doubles_round_trip_in_every_text_format(tmp_path):
    rng = np.random.default_rng(0)
    V = rng.normal(size=(200, 3)) * 10.0 ** rng.integers(-300, 300, size=(200, 1))
    V[:3] = [[0.1, 1 / 3, -0.0], [5e-324, 1.7976931348623157e308, 2.0 ** -1074], [1, 2, 3]]
    F = np.arange(198).reshape(-1, 3)
    for suffix, binary in TEXT_AND_BINARY:
        path = tmp_path / f"r{suffix}"
        meshfile.write_mesh(path, V, F, binary=binary)
        assert np.array_equal(meshfile.read_mesh(path).V, V), (suffix, binary)


def test_binary_ply_is_binary_and_keeps_mixed_polygons(tmp_path):
    mesh = _quad_and_triangle()
    path = tmp_path / "b.ply"
    meshfile.write_mesh(path, mesh.V, mesh, binary=True)
    assert b"format binary_little_endian 1.0" in path.read_bytes()[:200]
    back = meshfile.read_mesh(path)
    assert np.array_equal(back.V, mesh.V)
    assert [p.tolist() for p in back.polygon_list()] == [[0, 1, 2, 3], [1, 4, 2]]
    # A polygon of more than 255 corners takes a 32-bit length.
    ring = np.c_[np.cos(np.arange(300)), np.sin(np.arange(300)), np.zeros(300)]
    big = meshfile.Polygons.from_lists(ring, [list(range(300))])
    meshfile.write_mesh(path, ring, big, binary=True)
    assert meshfile.read_mesh(path).loop_totals.tolist() == [300]


def test_polygons_stored_out_of_order_are_written_in_polygon_order(tmp_path):
    """Blender may store a polygon's loops anywhere: the writer follows loop_starts."""
    V = _quad_and_triangle().V
    mesh = meshfile.Polygons(V, np.array([1, 4, 2, 0, 1, 2, 3]), np.array([3, 0]),
                             np.array([4, 3]))
    for suffix, binary in TEXT_AND_BINARY:
        path = tmp_path / f"o{suffix}"
        meshfile.write_mesh(path, V, mesh, binary=binary)
        back = meshfile.read_mesh(path)
        assert [p.tolist() for p in back.polygon_list()] == [[0, 1, 2, 3], [1, 4, 2]]


def test_binary_is_refused_for_text_formats(tmp_path):
    mesh = _quad_and_triangle()
    for suffix in (".obj", ".off"):
        with pytest.raises(meshfile.MeshFileError, match="text format"):
            meshfile.write_mesh(tmp_path / f"t{suffix}", mesh.V, mesh, binary=True)
        assert not (tmp_path / f"t{suffix}").exists()


# Issue 12, item 6: no writer writes a NaN.

@pytest.mark.parametrize("suffix", [".obj", ".off", ".ply", ".stl"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_writers_refuse_non_finite_coordinates(tmp_path, suffix, bad):
    V, F = uv_sphere(8, 6)
    V[[3, 9]] = bad
    path = tmp_path / f"nan{suffix}"
    with pytest.raises(meshfile.MeshFileError, match="2 vertices have NaN or infinite") as info:
        meshfile.write_mesh(path, V, F)
    assert str(path) in str(info.value) and "[3, 9]" in str(info.value)
    assert not path.exists()


def test_writers_refuse_bad_faces_and_stl_overflow(tmp_path):
    V, F = uv_sphere(8, 6)
    with pytest.raises(meshfile.MeshFileError, match="face 2 uses vertex index 999"):
        meshfile.write_mesh(tmp_path / "i.obj", V, np.vstack([F[:2], [[0, 1, 999]]]))
    two = meshfile.Polygons.from_lists(V, [[0, 1, 2], [3, 4]])
    with pytest.raises(meshfile.MeshFileError, match="face 1 has 2 corners"):
        meshfile.write_mesh(tmp_path / "c.ply", V, two)
    with pytest.raises(meshfile.MeshFileError, match="32-bit range"):
        meshfile.write_mesh(tmp_path / "big.stl", V * 1e300, F)
    assert not list(tmp_path.iterdir())


# Issue 12, item 10: every malformed file is a MeshFileError naming the file and the place.

PLY_HEAD = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n" \
           "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"


@pytest.mark.parametrize("name, content, message", [
    ("two.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "line 4: a face needs at least 3 corners"),
    ("one.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 3\n", "line 5: a face needs at least 3"),
    ("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "line 4: a face uses index 0"),
    ("far.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n", "line 5: a face uses vertex 4, but"),
    ("back.obj", "v 0 0 0\nf -1 -2 -3\nv 1 0 0\nv 0 1 0\n", "line 2: a face uses vertex -2"),
    ("word.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "line 4: 'f 1 2 x' is not a face"),
    ("coord.obj", "v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n", "line 2: a vertex needs 3 coordinates"),
    ("nan.obj", "v 0 0 0\nv 1 zero 0\nv 0 1 0\nf 1 2 3\n", "line 2: vertex: 'zero' is not"),
    ("two.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n", "line 6: a face needs at least 3"),
    ("short.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n", "line 6: the face announces 3"),
    ("counts.off", "OFF\nthree 1 0\n", "line 2: expected the vertex and face counts"),
    ("head.off", "# made\n\nMESH\n3 1 0\n", "line 3: does not start with an OFF header"),
    ("four.off", "4OFF\n3 1 0\n", "line 1: does not start with an OFF header"),
    ("two.ply", PLY_HEAD + "0 0 0\n1 0 0\n0 1 0\n2 0 1\n", "face 0 has 2 corners"),
    ("none.ply", PLY_HEAD + "0 0 0\n1 0 0\n0 1 0\n0\n", "face 0 has 0 corners"),
    ("f128.ply", PLY_HEAD.replace("property float z", "property float128 z"),
     "line 6: unknown property type 'float128'"),
    ("cut.ply", PLY_HEAD + "0 0 0\n1 0 0\n0 1\n", "ends inside element 'vertex' at record 2"),
    ("cutf.ply", PLY_HEAD + "0 0 0\n1 0 0\n0 1 0\n3 0 1\n", "ends inside element 'face' at rec"),
    ("word.ply", PLY_HEAD + "0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n",
     "element 'vertex' record 1: 'zero' is not a number"),
    ("half.ply", PLY_HEAD + "0 0 0\n1 0 0\n0 1 0\n3 0 1.5 2\n", "record 0: vertex index 1.5"),
    ("noxyz.ply", PLY_HEAD.replace("property float y\n", "") + "0 0\n1 0\n0 1\n3 0 1 2\n",
     "line 3: element 'vertex' has no scalar property 'y'"),
    ("nolist.ply", PLY_HEAD.replace("property list uchar int vertex_indices", "property int a")
     + "0 0 0\n1 0 0\n0 1 0\n5\n", "line 7: element 'face' has no list of vertex indices"),
    ("fmt.ply", PLY_HEAD.replace("ascii", "binary_middle_endian"), "line 2: unknown PLY format"),
    ("count.ply", PLY_HEAD.replace("vertex 3", "vertex three"), "line 3: 'element vertex three'"),
    ("orphan.ply", "ply\nformat ascii 1.0\nproperty float x\nend_header\n",
     "line 3: a property before any element"),
    ("floatlen.ply", PLY_HEAD.replace("list uchar", "list float"), "a list length of type"),
    ("noend.ply", "ply\nformat ascii 1.0\nelement vertex 3\n", "has no end_header"),
    ("noply.ply", "PLY\n", "does not start with 'ply'"),
    ("huge.ply", PLY_HEAD.replace("vertex 3", "vertex 99999999999999") + "0 0 0\n1 0 0\n0 1 0\n",
     "ends inside element 'vertex' at record 3"),
    ("facet.stl", "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
     "endloop\nendfacet\nendsolid t\n", "facet 0 has 2 vertices"),
    ("word.stl", "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 x 0\n"
     "vertex 0 1 0\nendloop\nendfacet\nendsolid t\n", "facet 0: vertex '1 x 0' is not 3"),
    ("junk.stl", "x" * 90, "header announces"),
    ("short.stl", "abc", "too short for a binary STL"),
])
def test_malformed_files_name_the_file_the_place_and_the_problem(tmp_path, name, content,
                                                                  message):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(meshfile.MeshFileError) as info:
        meshfile.read_mesh(path)
    assert str(info.value).startswith(f"{path}: "), info.value
    assert message in str(info.value), info.value
    assert "unexpected" not in str(info.value)


def _binary_ply(vertex_count, face_records, props="property float x\nproperty float y\n"
                "property float z\n", face="property list uchar int vertex_indices\n",
                fmt="binary_little_endian"):
    header = (f"ply\nformat {fmt} 1.0\nelement vertex {vertex_count}\n{props}"
              f"element face {len(face_records)}\n{face}end_header\n").encode()
    end = "<" if fmt == "binary_little_endian" else ">"
    body = np.arange(3 * vertex_count, dtype=end + "f4").tobytes()
    for corners in face_records:
        body += bytes([len(corners)]) + np.array(corners, end + "i4").tobytes()
    return header + body


def test_binary_ply_faces_errors_and_byte_orders(tmp_path):
    path = tmp_path / "b.ply"
    path.write_bytes(_binary_ply(4, [[0, 1, 2], [1, 2]]))
    with pytest.raises(meshfile.MeshFileError, match="face 1 has 2 corners"):
        meshfile.read_mesh(path)
    path.write_bytes(_binary_ply(4, [[0, 1, 2], [1, 2, 3]])[:-3])
    with pytest.raises(meshfile.MeshFileError, match="ends inside element 'face' at record 1"):
        meshfile.read_mesh(path)
    path.write_bytes(_binary_ply(4, [[0, 1, 2, 3], [1, 2, 3]], fmt="binary_big_endian"))
    m = meshfile.read_mesh(path)
    assert m.loop_totals.tolist() == [4, 3] and m.V[1].tolist() == [3, 4, 5]
    path.write_bytes(_binary_ply(4, [[0, 1, 7]]))
    with pytest.raises(meshfile.MeshFileError, match="face 0 uses vertex index 7, outside 0..3"):
        meshfile.read_mesh(path)
    path.write_bytes(_binary_ply(4, [[0, 1, 2]], face="property list char int vertex_indices\n")
                     .replace(b"\x03\x00\x00\x00\x00", b"\xfd\x00\x00\x00\x00"))
    with pytest.raises(meshfile.MeshFileError, match="list length -3 is not a count"):
        meshfile.read_mesh(path)
    path.write_bytes(_binary_ply(4, [[0, 1, 2]],
                                 face="property list uchar float vertex_indices\n"))
    with pytest.raises(meshfile.MeshFileError, match="not a whole number|is not a whole"):
        meshfile.read_mesh(path)


def test_binary_ply_with_other_properties_and_elements(tmp_path):
    """Colours beside the coordinates, a face flag after the list, an edge
    element: what is not read is stepped over."""
    header = ("ply\nformat binary_little_endian 1.0\ncomment made\nelement vertex 3\n"
              "property uchar red\nproperty double x\nproperty double y\nproperty double z\n"
              "element face 2\nproperty list uchar uint vertex_indices\nproperty short flag\n"
              "element edge 1\nproperty int a\nproperty int b\nend_header\n").encode()
    vertex = np.zeros(3, np.dtype([("r", "u1"), ("p", "<f8", 3)]))
    vertex["p"] = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    face = bytes([3]) + np.array([0, 1, 2], "<u4").tobytes() + np.int16(7).tobytes()
    face4 = bytes([4]) + np.array([0, 1, 2, 0], "<u4").tobytes() + np.int16(8).tobytes()
    edge = np.array([0, 1], "<i4").tobytes()
    (tmp_path / "c.ply").write_bytes(header + vertex.tobytes() + face + face4 + edge)
    m = meshfile.read_mesh(tmp_path / "c.ply")
    assert m.V.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    assert m.loop_vertices.tolist() == [0, 1, 2, 0, 1, 2, 0] and m.loop_totals.tolist() == [3, 4]


def test_obj_line_continuations_comments_and_vertex_colours(tmp_path):
    (tmp_path / "c.obj").write_text(
        "# made\nv 0 0 0 1 0 0\nv 1 \\\n  0 0\nv 0 1 0 # third\nvt 0 0\n"
        "f 1/1 2/1 \\\n 3/1\nf 3 2 1 # back\n")
    m = meshfile.read_mesh(tmp_path / "c.obj")
    assert m.V.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    assert m.loop_vertices.tolist() == [0, 1, 2, 2, 1, 0]
    (tmp_path / "e.obj").write_text("v 0 0 0\nv 1 \\\n 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(meshfile.MeshFileError, match="line 2: a vertex needs 3"):
        meshfile.read_mesh(tmp_path / "e.obj")


def test_old_mac_line_ends_are_lines(tmp_path):
    (tmp_path / "r.obj").write_bytes(b"v 0 0 0\rv 1 0 0\rv 0 1 0\rf 1 2 3\r")
    assert len(meshfile.read_mesh(tmp_path / "r.obj").V) == 3
    (tmp_path / "r.off").write_bytes(b"OFF\r3 1 0\r0 0 0\r1 0 0\r0 1 0\r3 0 1 2\r")
    assert meshfile.read_mesh(tmp_path / "r.off").loop_vertices.tolist() == [0, 1, 2]


def test_byte_order_mark_huge_indices_and_c_only_numbers(tmp_path):
    (tmp_path / "bom.obj").write_bytes(b"\xef\xbb\xbfv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert len(meshfile.read_mesh(tmp_path / "bom.obj").V) == 3     # the first vertex kept
    (tmp_path / "huge.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n")
    with pytest.raises(meshfile.MeshFileError, match="line 4: .* is not a face"):
        meshfile.read_mesh(tmp_path / "huge.obj")
    # C's strtod reads 'nan(1)', Python's float() does not: both readers refuse it.
    (tmp_path / "c.obj").write_text("v 0 0 nan(1)\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(meshfile.MeshFileError, match="line 1: vertex: 'nan\\(1\\)' is not"):
        meshfile.read_mesh(tmp_path / "c.obj")
