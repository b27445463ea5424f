# SPDX-License-Identifier: GPL-3.0-or-later
"""Damaged mesh files: truncated at every offset, bytes flipped, lines cut.

Whatever the damage, reading gives a mesh or a MeshFileError naming the
file, never another exception and never the readers' last-resort message
(a problem they did not foresee). A format that announces its counts (OFF,
PLY, STL) is never read as a smaller mesh. And the fast whole-file paths
give exactly what the line-by-line readers give, or hand over to them.
"""

import zlib

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.meshformats import obj, off, ply
from dmtest import uv_sphere


def _mesh():
    V, F = uv_sphere(6, 4)
    V = V * 3.0 + [1e3, -2.0, 0.5]
    polygons = [list(f) for f in F[2:]] + [[*F[0], F[1][2]]]   # one quad among triangles
    return meshfile.Polygons.from_lists(V, polygons)


ASCII_STL = (b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
             b"vertex 0 1 0\nendloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 1 0 0\n"
             b"vertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """name -> (bytes, counts announced: True for OFF/PLY/STL)."""
    d = tmp_path_factory.mktemp("fuzz")
    mesh = _mesh()
    out = {}
    for name, binary in [("m.obj", False), ("m.off", False), ("m.ply", False),
                         ("b.ply", True), ("m.stl", False)]:
        meshfile.write_mesh(d / name, mesh.V, mesh, binary=binary)
        out[name] = (d / name).read_bytes()
    out["a.stl"] = ASCII_STL
    return out


def _read(tmp_path, name, data):
    path = tmp_path / name
    path.write_bytes(data)
    try:
        return meshfile.read_mesh(path)
    except meshfile.MeshFileError as error:
        message = str(error)
        assert message.startswith(f"{path}: "), message
        assert "unexpected" not in message, message
        return error


def _same(a, b):
    return (np.array_equal(a.V, b.V, equal_nan=True)
            and np.array_equal(a.loop_vertices, b.loop_vertices)
            and np.array_equal(a.loop_totals, b.loop_totals))


@pytest.mark.parametrize("name", ["m.obj", "m.off", "m.ply", "b.ply", "m.stl", "a.stl"])
def test_truncated_at_every_offset(files, tmp_path, name):
    data, whole = files[name], None
    whole = _read(tmp_path, name, data)
    assert isinstance(whole, meshfile.Polygons)
    for cut in range(len(data)):
        got = _read(tmp_path, name, data[:cut])
        if isinstance(got, meshfile.MeshFileError) or name.endswith(".obj"):
            continue                      # OBJ announces no counts: a shorter mesh is a mesh
        # Only a cut inside the last number of a text file can go unnoticed,
        # and it still has every vertex and face.
        assert not data[cut:].strip(b"\r\n\t ") or data[cut:].count(b"\n") <= 1, cut
        assert len(got.V) == len(whole.V) and len(got.loop_totals) == len(whole.loop_totals)


@pytest.mark.parametrize("name", ["m.obj", "m.off", "m.ply", "b.ply", "m.stl", "a.stl"])
def test_flipped_bytes(files, tmp_path, name):
    data = files[name]
    # crc32, not hash(): the same damage every run (str hashes are salted).
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    for _ in range(400):
        damaged = bytearray(data)
        for at in rng.integers(0, len(data), size=rng.integers(1, 4)):
            damaged[at] = int(rng.integers(0, 256))
        _read(tmp_path, name, bytes(damaged))


TEXT_DAMAGE = [b"-", b"0", b"9", b" ", b"\n", b"x", b".", b"/", b"#", b"\\", b"e", b"\r",
               b"\t", b"\x00", b"\xe9", b"nan", b"-0", b"1e400"]


def _text_variants(data, seed, count=300):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        at = int(rng.integers(0, len(data)))
        piece = TEXT_DAMAGE[int(rng.integers(len(TEXT_DAMAGE)))]
        how = int(rng.integers(3))
        if how == 0:
            yield data[:at] + piece + data[at:]                 # inserted
        elif how == 1:
            yield data[:at] + piece + data[at + len(piece):]    # overwritten
        else:
            yield data[:at] + data[at + int(rng.integers(1, 6)):]  # deleted


@pytest.mark.parametrize("name, module", [("m.obj", obj), ("m.off", off)])
def test_fast_path_reads_what_the_line_reader_reads(files, tmp_path, name, module):
    """On the clean file and on damaged ones: the whole-file reader gives the
    line reader's mesh, or None (and the line reader then decides)."""
    data = files[name]
    assert module.read_fast(data) is not None           # the clean file takes the fast path
    fast_taken = 0
    for variant in _text_variants(data, seed=len(name)):
        fast = module.read_fast(variant)
        slow = _read(tmp_path, name, variant) if fast is None else None
        if fast is None:
            continue
        fast_taken += 1
        path = tmp_path / name
        path.write_bytes(variant)
        try:
            lines = module.read_lines(str(path), variant)
        except meshfile.MeshFileError as error:
            pytest.fail(f"fast path read a file the line reader refuses: {error}")
        assert _same(fast, lines), variant
        assert slow is None
    assert fast_taken > 50


def test_ascii_ply_by_line_reads_what_record_by_record_reads(files, tmp_path, monkeypatch):
    data = files["m.ply"]
    variants = [data] + list(_text_variants(data, seed=7))
    by_line = [_read(tmp_path, "m.ply", v) for v in variants]
    monkeypatch.setattr(ply._AsciiBody, "_records_by_line", lambda self, element: None)
    by_record = [_read(tmp_path, "m.ply", v) for v in variants]
    for a, b, v in zip(by_line, by_record, variants):
        if isinstance(a, meshfile.Polygons) or isinstance(b, meshfile.Polygons):
            assert isinstance(a, meshfile.Polygons) and isinstance(b, meshfile.Polygons), v
            assert _same(a, b), v
