# SPDX-License-Identifier: GPL-3.0-or-later
"""The morph verb, run as a user runs it: a separate process, files in and out."""

import json
import subprocess
import sys

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.morph import morph
from dmtest import REPO, bumpy, uv_sphere


def dmorph(*args):
    return subprocess.run([sys.executable, "-m", "deformation_morph.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=REPO)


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
    assert np.abs(out.V - W).max() < 1e-6          # 9 significant digits in the file
    assert np.array_equal(out.triangles()[0], F)


def test_half_weight_matches_core_and_reports_json(pair):
    d, V, W, F = pair
    r = dmorph("morph", d / "t.obj", d / "m.off", "--weights", "0.5", "--out", d / "o.obj",
               "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["vertices"] == len(V) and report["weights"] == [0.5]
    out = meshfile.read_mesh(d / "o.obj")
    assert np.abs(out.V - morph(V, F, W[None], [0.5])).max() < 1e-6


def test_help_lists_the_verb():
    r = dmorph("--help")
    assert r.returncode == 0 and "morph" in r.stdout
    r = dmorph("morph", "--help")
    assert r.returncode == 0 and "--weights" in r.stdout and "--normalize" in r.stdout


@pytest.mark.parametrize("case, message", [
    ("missing", "no such file"),
    ("count", "has 41 vertices"),
    ("nan", "NaN"),
    ("weights", "2 values for 1 models"),
    ("stl", "vertex order"),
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
        meshfile.write_mesh(d / "nan.obj", bad, F)
        model = d / "nan.obj"
    elif case == "weights":
        weights = "0.5,0.5"
    else:
        out = d / "o.stl"
    r = dmorph("morph", d / "t.obj", model, "--weights", weights, "--out", out)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert message in r.stderr
    assert not out.exists()
