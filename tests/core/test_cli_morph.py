# SPDX-License-Identifier: GPL-3.0-or-later
"""The morph verb, run as a user runs it: a separate process, files in and out."""

import json

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.morph import morph
from dmtest import bumpy, dmorph, uv_sphere, write_obj_unchecked


@pytest.fixture
def pair(tmp_path):
    V, F = uv_sphere()
    W = bumpy(V)
    meshfile.write_mesh(tmp_path / "t.obj", V, F)
    meshfile.write_mesh(tmp_path / "m.off", W, F)
    return tmp_path, V, W, F


def test_full_weight_reproduces_the_model(pair):
    d, V, W, F = pair
    r = dmorph("morph", d / "t.obj", d / "m.off", "--weights", "1", "--out", d / "o.ply")
    assert r.returncode == 0, r.stderr
    out = meshfile.read_mesh(d / "o.ply")
    assert np.abs(out.V - W).max() < 1e-12         # the file holds every digit
    assert np.array_equal(out.triangles()[0], F)


def test_full_weight_reproduces_a_model_far_from_the_origin(tmp_path):
    """At 1e6 the nine digits written before issue 12 put the morph 0.14 % of
    the diagonal away from its model."""
    V, F = uv_sphere()
    V, W = V + 1e6, bumpy(V) + 1e6
    meshfile.write_mesh(tmp_path / "t.obj", V, F)
    meshfile.write_mesh(tmp_path / "m.ply", W, F, binary=True)
    r = dmorph("morph", tmp_path / "t.obj", tmp_path / "m.ply", "--weights", "1",
               "--out", tmp_path / "o.off")
    assert r.returncode == 0, r.stderr
    out = meshfile.read_mesh(tmp_path / "o.off")
    diagonal = np.linalg.norm(np.ptp(W, axis=0))
    assert np.abs(out.V - W).max() < 1e-9 * diagonal


def test_a_model_triangulated_otherwise_is_still_a_unified_model(tmp_path):
    """Models must join the template's vertices (a model in another vertex
    order is refused, tests/test_bad_input_matrix.py); quads split along the
    other diagonals, or a model with holes, still do."""
    from deformation_morph.core.meshfile import Polygons
    from deformation_morph.core.primitives import CAT, DOG, creature_quads

    V, Q = creature_quads(CAT, resolution=1)
    W, _ = creature_quads(DOG, resolution=1)
    meshfile.write_mesh(tmp_path / "t.obj", V, Polygons.from_lists(V, Q.tolist()))
    other = np.concatenate([Q[:, [0, 1, 3]], Q[:, [1, 2, 3]]])
    for name, F in (("other.obj", other), ("holes.ply", other[::3])):
        meshfile.write_mesh(tmp_path / name, W, F)
        r = dmorph("morph", tmp_path / "t.obj", tmp_path / name, "--weights", "1",
                   "--out", tmp_path / "o.obj")
        assert r.returncode == 0, r.stderr
        assert np.abs(meshfile.read_mesh(tmp_path / "o.obj").V - W).max() < 1e-12


def test_half_weight_matches_core_and_reports_json(pair):
    d, V, W, F = pair
    r = dmorph("morph", d / "t.obj", d / "m.off", "--weights", "0.5", "--out", d / "o.obj",
               "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["vertices"] == len(V) and report["weights"] == [0.5]
    out = meshfile.read_mesh(d / "o.obj")
    assert np.abs(out.V - morph(V, F, W[None], [0.5])).max() < 1e-6


@pytest.mark.parametrize("case, message", [
    ("missing", "no such file"),
    ("count", "has 41 vertices"),
    ("nan", "NaN"),
    ("weights", "2 values for 1 models"),
    ("stl", "vertex order"),
    ("huge", "too large for floating point"),              # was an all-NaN mesh, exit 0
    ("smoothness", "--smoothness nan: must be a finite number"),   # the same
    ("zero", "--smoothness 0.0: must be > 0"),
])
def test_bad_input_exits_2_naming_the_problem(pair, case, message):
    d, V, W, F = pair
    model, weights, out = d / "m.off", "1", d / "o.obj"
    if case == "missing":
        model = d / "nope.obj"
    elif case == "count":
        meshfile.write_mesh(d / "small.obj", V[:41], F[np.all(F < 41, axis=1)])
        model = d / "small.obj"
    elif case == "nan":
        bad = W.copy(); bad[7] = np.nan
        write_obj_unchecked(d / "nan.obj", bad, F)
        model = d / "nan.obj"
    elif case == "weights":
        weights = "0.5,0.5"
    elif case == "stl":
        out = d / "o.stl"
    extra = []
    if case == "huge":
        model, weights = f"{d / 'm.off'} {d / 't.obj'}", "1e308,1e308"
    elif case in ("smoothness", "zero"):
        extra = ["--method", "smooth", "--smoothness", "nan" if case == "smoothness" else "0"]
    r = dmorph("morph", d / "t.obj", *str(model).split(" "), "--weights", weights, "--out", out,
               *extra)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert message in r.stderr
    assert not out.exists()
