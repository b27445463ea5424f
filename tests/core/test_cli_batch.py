# SPDX-License-Identifier: GPL-3.0-or-later
"""correspond with many targets: --out-dir / {stem}, --jobs over processes,
per-target markers, the worst exit code, a progress line."""

import json

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.mesh import bounding_box_diagonal
from deformation_morph.core.primitives import CAT, DOG, HORSE, creature, subdivide
from dmtest import dmorph


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Cat template; a dog and a horse re-tessellated (their first vertices are
    the coarse ones, so markers i -> i are true pairs), markers per target."""
    d = tmp_path_factory.mktemp("batch")
    Vc, Fc = creature(CAT, resolution=1)
    meshfile.write_mesh(d / "cat.obj", Vc, Fc)
    truth = {}
    for name, params in (("dog", DOG), ("horse", HORSE)):
        V, F = creature(params, resolution=1)
        Vt, Ft = subdivide(V, F, 1, method="midpoint")
        meshfile.write_mesh(d / f"{name}.off", Vt, Ft)
        truth[name] = V
        picked = np.linspace(0, len(Vc) - 1, 40).astype(int)
        (d / f"{name}.txt").write_text("".join(f"{i} {i}\n" for i in picked))
    return d, Vc, Fc, truth


def test_two_targets_two_jobs_match_one_by_one(files, tmp_path):
    d, Vc, Fc, truth = files
    out = tmp_path / "out"
    out.mkdir()
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", d / "horse.off",
               "--markers", d / "{stem}.txt", "--out-dir", out, "--suffix", ".ply",
               "--jobs", "2", "--iterations", "2", "--json", "--report", tmp_path / "{stem}.json")
    assert r.returncode == 0, r.stderr
    reports = json.loads(r.stdout)
    assert [rep["out"] for rep in reports] == [str(out / "dog.ply"), str(out / "horse.ply")]
    assert "[100%] 2/2" in r.stderr and "[ 50%] 1/2" in r.stderr     # the progress line
    for name, rep in zip(("dog", "horse"), reports):
        assert json.loads((tmp_path / f"{name}.json").read_text()) == rep
        X = meshfile.read_mesh(out / f"{name}.ply")
        assert np.array_equal(X.triangles()[0], Fc)
        err = np.linalg.norm(X.V - truth[name], axis=1) / bounding_box_diagonal(truth[name])
        assert err.mean() < 0.01, (name, err.mean())
    # The same fit as a single-target run: processes change nothing.
    r = dmorph("correspond", d / "cat.obj", d / "horse.off", "--markers", d / "horse.txt",
               "--out", tmp_path / "alone.ply", "--iterations", "2")
    assert r.returncode == 0, r.stderr
    assert np.allclose(meshfile.read_mesh(tmp_path / "alone.ply").V,
                       meshfile.read_mesh(out / "horse.ply").V, atol=1e-9)


def test_stem_pattern_and_one_report_file(files, tmp_path):
    d = files[0]
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", d / "horse.off",
               "--markers", d / "{stem}.txt", "--out", tmp_path / "{stem}_on_cat.obj",
               "--iterations", "1", "--report", tmp_path / "all.json")
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("wrote ") == 2
    assert (tmp_path / "dog_on_cat.obj").exists() and (tmp_path / "horse_on_cat.obj").exists()
    reports = json.loads((tmp_path / "all.json").read_text())
    assert [rep["out"] for rep in reports] == [str(tmp_path / "dog_on_cat.obj"),
                                               str(tmp_path / "horse_on_cat.obj")]


def test_a_bad_target_does_not_stop_the_others(files, tmp_path):
    d = files[0]
    (tmp_path / "empty.off").write_text("")
    r = dmorph("correspond", d / "cat.obj", tmp_path / "empty.off", d / "dog.off",
               "--markers", d / "dog.txt", "--out-dir", tmp_path, "--jobs", "2",
               "--iterations", "1")
    assert r.returncode == 2, r.stderr
    assert "empty.off" in r.stderr and "Traceback" not in r.stderr
    assert (tmp_path / "dog.obj").exists() and not (tmp_path / "empty.obj").exists()


@pytest.mark.parametrize("extra, message", [
    (("--out", "x.obj"), "need '{stem}'"),
    (("--out-dir", __file__), "is a file, not a folder"),
    (("--out-dir", ".", "--jobs", "0"), "--jobs must be at least 1"),
])
def test_batch_options_checked(files, extra, message):
    d = files[0]
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", d / "horse.off",
               "--markers", d / "{stem}.txt", *extra)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr, r.stderr


def test_same_stem_twice_is_refused(files, tmp_path):
    d = files[0]
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", d / "dog.off",
               "--markers", d / "dog.txt", "--out-dir", tmp_path)
    assert r.returncode == 2 and "collide" in r.stderr, r.stderr


def test_jobs_use_threads_where_processes_cannot_be_forked(files, tmp_path, monkeypatch, capsys):
    """macOS and Windows spawn workers, which could not import the extension inside
    Blender: there --jobs runs the targets on threads, with the same results."""
    import concurrent.futures

    from deformation_morph import cli
    from deformation_morph.services import batch

    assert isinstance(batch.executor(2, platform="darwin"), concurrent.futures.ThreadPoolExecutor)
    assert isinstance(batch.executor(2, platform="win32"), concurrent.futures.ThreadPoolExecutor)
    assert isinstance(batch.executor(2, platform="linux"), concurrent.futures.ProcessPoolExecutor)
    real = batch.executor
    monkeypatch.setattr(batch, "executor", lambda jobs: real(jobs, platform="darwin"))
    d, Vc, Fc, truth = files
    out = tmp_path / "threads"
    out.mkdir()
    code = cli.main(["correspond", str(d / "cat.obj"), str(d / "dog.off"), str(d / "horse.off"),
                     "--markers", str(d / "{stem}.txt"), "--out-dir", str(out), "--jobs", "2",
                     "--iterations", "1", "--json"])
    assert code == 0, capsys.readouterr().err
    for name in ("dog", "horse"):
        X = meshfile.read_mesh(out / f"{name}.obj")
        r = dmorph("correspond", d / "cat.obj", d / f"{name}.off", "--markers", d / f"{name}.txt",
                   "--out", tmp_path / f"{name}-alone.obj", "--iterations", "1")
        assert r.returncode == 0, r.stderr
        alone = meshfile.read_mesh(tmp_path / f"{name}-alone.obj")
        assert np.abs(X.V - alone.V).max() < 1e-6 * bounding_box_diagonal(alone.V)
