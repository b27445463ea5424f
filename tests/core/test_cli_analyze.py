# SPDX-License-Identifier: GPL-3.0-or-later
"""The analyze verb, run as a user runs it: a separate process, files in and out."""

import csv
import json
import struct

import numpy as np
import pytest

from deformation_morph.core import analysis, meshfile
from dmtest import dmorph, uv_sphere, write_obj_unchecked

PARAMS = [(1.0, 0.0), (1.2, 0.0), (1.5, 0.0), (1.0, 0.2), (1.2, 0.2), (1.5, 0.3)]


def shape(V, stretch, bulge):
    out = V.copy()
    out[:, 0] *= stretch
    out[:, :2] *= (1 + bulge * (1 - V[:, 2:3] ** 2))
    return out


@pytest.fixture
def family(tmp_path):
    V, F = uv_sphere(16, 10)
    meshfile.write_mesh(tmp_path / "base.obj", V, F)
    paths = []
    for i, (a, b) in enumerate(PARAMS):
        path = tmp_path / f"shape{i}.{('obj', 'ply', 'off')[i % 3]}"
        meshfile.write_mesh(path, shape(V, a, b), F)
        paths.append(path)
    return tmp_path, V, F, paths


def read_table(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def png_size(path):
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def test_writes_square_tables_and_pngs(family):
    d, V, F, paths = family
    out = d / "out"
    r = dmorph("analyze", "--template", d / "base.obj", "--out", out, *paths, "--json",
               "--groups", "2", "--components", "3")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    names = [f"shape{i}" for i in range(len(PARAMS))]
    assert report["models"] == names and report["components"] == 3

    table = read_table(out / "distances.csv")
    assert table[0] == ["model", *names]
    assert [row[0] for row in table[1:]] == names
    D = np.array([[float(v) for v in row[1:]] for row in table[1:]])
    assert D.shape == (6, 6) and np.allclose(D, D.T) and np.all(np.diag(D) == 0)

    # The same numbers as the core on the same meshes.
    models = np.stack([shape(V, a, b) for a, b in PARAMS])
    core = analysis.analyze(V, F, models, names, n_components=3, groups=2)
    assert np.allclose(D, core.distances, rtol=1e-6, atol=1e-9)

    beta = read_table(out / "beta.csv")
    assert beta[0] == ["model", "beta1", "beta2", "beta3"] and len(beta) == 7
    groups = read_table(out / "groups.csv")
    assert groups[0][:3] == ["model", "group", "nearest"]
    assert {g[1] for g in groups[1:]} == {"1", "2"}
    assert report["groups"] == core.group_lists()

    for name in ("distance_bars.png", "beta_scatter.png"):
        w, h = png_size(out / name)
        assert w >= 400 and h >= 200, (name, w, h)
    assert json.loads((out / "report.json").read_text())["models"] == names


def test_reference_and_components_clamped(family):
    d, V, F, paths = family
    out = d / "out"
    r = dmorph("analyze", "--template", d / "base.obj", "--out", out, *paths[:3],
               "--reference", "shape2", "--descriptor", "matrix", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["components"] == 2 and report["components_requested"] == 5
    assert "using 2" in r.stderr
    dist = report["distances_to_reference"]
    assert dist["shape2"] == 0 and dist["shape0"] > dist["shape1"] > 0


def test_plain_output_prints_the_grouping(family):
    d, V, F, paths = family
    r = dmorph("analyze", "--template", d / "base.obj", "--out", d / "o", *paths)
    assert r.returncode == 0, r.stderr
    assert "groups:" in r.stdout and "nearest" in r.stdout


@pytest.mark.parametrize("case, message", [
    ("missing", "nope.obj: no such file"),
    ("count", "small.obj: has 41 vertices"),
    ("one", "at least 2"),
    ("pairs", "nope.pairs: no such marker-pair file"),
    ("reference", "--reference 'horse'"),
    ("nan", "NaN"),
    ("smoothness", "--smoothness nan: must be a finite number"),   # was a LinAlgError, exit 1
    ("zero", "--smoothness 0.0: must be > 0"),
])
def test_bad_input_exits_2_naming_the_file(family, case, message):
    d, V, F, paths = family
    models, extra = [str(p) for p in paths[:3]], []
    if case == "missing":
        models[1] = str(d / "nope.obj")
    elif case == "count":
        meshfile.write_mesh(d / "small.obj", V[:41], F[np.all(F < 41, axis=1)])
        models[2] = str(d / "small.obj")
    elif case == "one":
        models = models[:1]
    elif case == "pairs":
        models[1] = f"{models[1]}:{d / 'nope.pairs'}"
    elif case == "reference":
        extra = ["--reference", "horse"]
    elif case in ("smoothness", "zero"):
        extra = ["--method", "smooth", "--smoothness", "nan" if case == "smoothness" else "0"]
    else:
        bad = shape(V, 1.1, 0.1)
        bad[3] = np.nan
        write_obj_unchecked(d / "nan.obj", bad, F)
        models[0] = str(d / "nan.obj")
    r = dmorph("analyze", "--template", d / "base.obj", "--out", d / "out", *models, *extra)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert message in r.stderr
    assert not (d / "out" / "distances.csv").exists()


def test_model_spec_parsing():
    from deformation_morph.services.analysis import split_model_spec, unique_names

    assert split_model_spec("cat.off") == ("cat.off", None)
    assert split_model_spec("cat.off:cat.pairs") == ("cat.off", "cat.pairs")
    assert split_model_spec("zoo.blend:Cat") == ("zoo.blend:Cat", None)
    assert split_model_spec("zoo.blend:Cat:cat.txt") == ("zoo.blend:Cat", "cat.txt")
    assert split_model_spec("C:\\m\\cat.obj") == ("C:\\m\\cat.obj", None)
    assert unique_names(["a", "b", "a", "a"]) == ["a", "b", "a-2", "a-3"]


def test_marker_pairs_wrap_the_template(family):
    """A model given as MESH:PAIRS goes through correspondence first: here a
    remeshed (different topology) copy of a family member."""
    pytest.importorskip("deformation_morph.core.correspond")
    d, V, F, paths = family
    V2, F2 = uv_sphere(22, 14)
    target = shape(V2, 1.5, 0.3)
    meshfile.write_mesh(d / "remeshed.off", target, F2)
    # A smooth ellipsoid lets a fit slide along it, so give markers spread
    # over it: every 7th template vertex, paired with the target vertex
    # nearest to where that vertex truly goes.
    picked = np.arange(0, len(V), 7)
    truth = shape(V, 1.5, 0.3)[picked]
    nearest = np.argmin(((truth[:, None] - target[None]) ** 2).sum(-1), axis=1)
    pairs = np.c_[picked, nearest]
    np.savetxt(d / "remeshed.pairs", pairs, fmt="%d")
    r = dmorph("analyze", "--template", d / "base.obj", "--out", d / "out", *paths,
               f"{d / 'remeshed.off'}:{d / 'remeshed.pairs'}", "--json", "--scale", "none")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert "remeshed" in report["correspondence"]
    assert (d / "out" / "unified" / "remeshed.ply").exists()
    # The wrapped copy of shape 5 lands next to shape5 (sizes kept: --scale none).
    assert report["nearest"]["remeshed"] == "shape5", report["nearest"]


def test_the_wraps_run_alike_in_processes_and_on_a_dask_cluster(family):
    """--jobs 2 and --scheduler local:2 wrap the MESH:PAIRS models as a batch's
    tasks: the same unified models (to 1e-9) and the same figures as one
    after another."""
    from deformation_morph.core.primitives import subdivide

    d, V, F, paths = family
    models = []
    for k, (stretch, bulge) in enumerate([(1.5, 0.3), (0.8, 0.1), (1.2, -0.2)]):
        Vt, Ft = subdivide(shape(V, stretch, bulge), F, 1, method="midpoint")
        meshfile.write_mesh(d / f"fine{k}.off", Vt, Ft)
        picked = np.arange(0, len(V), 7)   # the coarse vertices keep their numbers
        np.savetxt(d / f"fine{k}.pairs", np.c_[picked, picked], fmt="%d")
        models.append(f"{d / f'fine{k}.off'}:{d / f'fine{k}.pairs'}")
    runs = {}
    for name, extra in (("one", ()), ("jobs", ("--jobs", "2")),
                        ("dask", ("--scheduler", "local:2"))):
        if name == "dask":
            pytest.importorskip("distributed")
        out = d / f"out_{name}"
        r = dmorph("analyze", "--template", d / "base.obj", "--out", out, *paths[:2], *models,
                   "--json", *extra)
        assert r.returncode == 0, r.stderr
        runs[name] = (json.loads(r.stdout), {k: meshfile.read_mesh(out / "unified" / f"fine{k}.ply").V
                                             for k in range(3)})
    report, unified = runs["one"]
    for name in ("jobs", "dask"):
        other, other_unified = runs[name]
        for k in range(3):
            assert np.allclose(other_unified[k], unified[k], atol=1e-9, rtol=0), (name, k)
        assert other["distances_to_reference"] == pytest.approx(report["distances_to_reference"],
                                                                abs=1e-9)
        assert other["groups"] == report["groups"]


@pytest.mark.parametrize("extra, message", [
    (("--jobs", "0"), "--jobs must be at least 1"),
    (("--retries", "1"), "--retries needs --scheduler"),
    (("--jobs", "2", "--scheduler", "local:2"), "give one of them"),
    (("--scheduler", "nowhere"), "give a scheduler address"),
])
def test_batch_options_are_checked(family, extra, message):
    d, V, F, paths = family
    r = dmorph("analyze", "--template", d / "base.obj", "--out", d / "out", *paths[:2], *extra)
    assert r.returncode == 2 and message in r.stderr, r.stderr
