# SPDX-License-Identifier: GPL-3.0-or-later
"""The check verb, run as a user runs it: a separate process on files the project makes."""

import json

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.mesh import bounding_box_diagonal, edges
from deformation_morph.core.primitives import CAT, DOG, creature
from dmtest import dmorph, write_obj_unchecked


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    d = tmp_path_factory.mktemp("check")
    V, F = creature(CAT, resolution=1)
    meshfile.write_mesh(d / "cat.obj", V, F)
    Vd, Fd = creature(DOG, resolution=1)
    meshfile.write_mesh(d / "dog.ply", Vd, Fd)
    # Open (a hole), a degenerate triangle, a second piece and a loose vertex.
    F_hole = F[1:]
    V_more = np.vstack([V, V[:3] + 10.0, [[0.0, 0.0, 50.0]]])
    n = len(V)
    F_more = np.vstack([F_hole, [[n, n + 1, n + 2]], [[F[5, 0], F[5, 0], F[5, 1]]]])
    meshfile.write_mesh(d / "flawed.off", V_more, F_more)
    # Non-manifold: one edge shared by three triangles.
    Vn = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    meshfile.write_mesh(d / "fin.obj", Vn, np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]))
    V_nan = V.copy()
    V_nan[7] = np.nan
    write_obj_unchecked(d / "nan.obj", V_nan, F)
    (d / "empty.obj").write_text("")
    (d / "edge.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 2 3\n")
    (d / "points.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    (d / "garbage.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\n"
                                    b"property float x\nend_header\n\x00\x01")
    return d, V, F


def test_clean_meshes_report_scale_and_exit_0(meshes):
    d, V, F = meshes
    r = dmorph("check", d / "cat.obj", d / "dog.ply", "--json")
    assert r.returncode == 0, r.stderr
    cat, dog = json.loads(r.stdout)
    assert cat["ok"] and cat["errors"] == [] and cat["warnings"] == []
    assert (cat["vertices"], cat["triangles"]) == (len(V), len(F))
    # Problems none; pieces one (a mesh in one piece is one component, not 0).
    assert cat["counts"]["components"] == 1
    assert all(count == 0 for kind, count in cat["counts"].items() if kind != "components")
    E = edges(F)
    assert cat["scale"]["diagonal"] == pytest.approx(bounding_box_diagonal(V))
    assert cat["scale"]["mean_edge"] == pytest.approx(
        np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    assert dog["mesh"].endswith("dog.ply") and dog["ok"]
    r = dmorph("check", d / "cat.obj")
    assert r.returncode == 0 and "ok: " in r.stdout and "mean edge" in r.stdout


def test_warnings_are_counted_and_allowed(meshes):
    d, V, F = meshes
    r = dmorph("check", d / "flawed.off", d / "fin.obj", "--json")
    assert r.returncode == 0, r.stderr
    flawed, fin = json.loads(r.stdout)
    assert flawed["ok"] and flawed["counts"]["degenerate"] == 1
    assert flawed["counts"]["components"] == 2 and flawed["counts"]["loose"] == 1
    assert flawed["counts"]["boundary"] > 0
    assert fin["counts"]["non-manifold"] == 1
    assert any("non-manifold" in w for w in fin["warnings"])
    r = dmorph("check", d / "flawed.off")
    assert "warning: " in r.stdout and "disconnected pieces" in r.stdout


@pytest.mark.parametrize("name, message", [
    ("missing.obj", "no such file"),
    ("empty.obj", "has no vertices"),
    ("points.obj", "has no triangles"),
    ("nan.obj", "NaN or infinite"),
    ("garbage.ply", "garbage.ply"),
    ("edge.obj", "line 5: a face needs at least 3 corners"),
    ("cat.xyz", "unknown mesh format"),
])
def test_errors_exit_2_naming_the_file(meshes, name, message):
    d = meshes[0]
    r = dmorph("check", d / "cat.obj", d / name)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert message in r.stderr and name in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    r = dmorph("check", d / name, "--json")
    (report,) = json.loads(r.stdout)
    assert not report["ok"] and report["errors"]


def test_one_bad_mesh_does_not_stop_the_batch(meshes):
    """A face of two corners aborted 'check' for every mesh after it (issue 12, item 10)."""
    d = meshes[0]
    r = dmorph("check", d / "edge.obj", d / "cat.obj", d / "fin.obj", "--json")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    edge, cat, fin = json.loads(r.stdout)
    assert not edge["ok"] and "edge.obj: line 5: a face needs at least 3" in edge["errors"][0]
    assert cat["ok"] and fin["ok"] and fin["counts"]["non-manifold"] == 1


def test_shared_data_counts_match_their_provenance():
    """Real meshes: the counts PROVENANCE.md gives (measured by a separate
    numpy check when the data was collected) come out of the verb."""
    from dmtest import shared_data

    expected = {  # file: (vertices, triangles, boundary edges, non-manifold edges)
        ("sumner_deftransfer", "horse", "horse-reference.obj"): (8431, 16843, 19, 0),
        ("sumner_deftransfer", "camel", "camel-reference.obj"): (21887, 43814, 5, 26),
        ("lowpoly_cat_dog", "cat", "cat_reference.obj"): (398, 794, 2, 4),
        ("lowpoly_cat_dog", "dog", "dog_reference.obj"): (485, 960, 12, 0),
    }
    paths = [shared_data(*parts) for parts in expected]
    r = dmorph("check", *paths, "--json")
    assert r.returncode == 0, r.stderr            # warnings only
    for report, (n, m, boundary, nonmanifold) in zip(json.loads(r.stdout), expected.values()):
        assert (report["vertices"], report["triangles"]) == (n, m), report["mesh"]
        assert report["counts"]["boundary"] == boundary, report["mesh"]
        assert report["counts"]["non-manifold"] == nonmanifold, report["mesh"]
        assert report["scale"]["mean_edge"] < report["scale"]["diagonal"]


def test_inward_normals_and_inconsistent_winding_are_warned_of(meshes, tmp_path):
    """A dog wound inside out is no error (exit 0) but says so, and how to
    fix it; a few triangles wound against their neighbours are counted."""
    _, V, F = meshes
    Vd, Fd = creature(DOG, resolution=1)
    meshfile.write_mesh(tmp_path / "dog_flipped.obj", Vd, Fd[:, ::-1])
    patched = Fd.copy()
    patched[[10, 700]] = patched[[10, 700], ::-1]
    meshfile.write_mesh(tmp_path / "dog_patched.obj", Vd, patched)
    r = dmorph("check", tmp_path / "dog_flipped.obj", tmp_path / "dog_patched.obj",
               meshes[0] / "cat.obj", "--json")
    assert r.returncode == 0, r.stderr
    flipped, patched, cat = json.loads(r.stdout)
    assert flipped["facing"] == "inward" and flipped["counts"]["inward"] == 1
    assert flipped["counts"]["winding"] == 0
    (warning,) = flipped["warnings"]
    assert "dog_flipped.obj: normals point inward" in warning
    assert "Recalculate Outside" in warning and "--flip-target" in warning
    assert patched["counts"]["winding"] == 6 and patched["facing"] == "outward"
    assert any("6 edges with inconsistent winding" in w for w in patched["warnings"])
    assert cat["facing"] == "outward" and cat["warnings"] == []
    r = dmorph("check", tmp_path / "dog_flipped.obj")
    assert r.returncode == 0 and "1 warning(s)" in r.stdout and "normals face inward" in r.stdout
    assert "  warning: " in r.stdout and "normals point inward" in r.stdout
