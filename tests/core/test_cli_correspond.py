# SPDX-License-Identifier: GPL-3.0-or-later
"""The correspond verb, run as a user runs it: a separate process, files in and out."""

import json

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.correspond import apply_similarity
from deformation_morph.core.mesh import bounding_box_diagonal
from deformation_morph.core.primitives import CAT, DOG, creature, subdivide
from dmtest import dmorph

TURN = (2.0, np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), np.array([1.0, 2.0, 3.0]))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Cat template (OBJ), a re-tessellated, turned and doubled dog (OFF), markers."""
    d = tmp_path_factory.mktemp("correspond")
    Vc, Fc = creature(CAT, resolution=1)
    Vd, Fd = creature(DOG, resolution=1)
    Vt, Ft = subdivide(Vd, Fd, 1, method="midpoint")
    Vt = apply_similarity(Vt, TURN)
    meshfile.write_mesh(d / "cat.obj", Vc, Fc)
    meshfile.write_mesh(d / "dog.off", Vt, Ft)
    picked = np.linspace(0, len(Vc) - 1, 40).astype(int)
    with open(d / "pairs.cons", "w") as fh:  # Sumner's format: count, then "a, b"
        fh.write(f"{len(picked)}\n" + "".join(f"{i}, {i}\n" for i in picked))
    return d, Vc, Fc, Vt[:len(Vd)]


def test_wraps_and_reports(files):
    d, Vc, Fc, truth = files
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", d / "pairs.cons",
               "--out", d / "unified.ply", "--json", "--report", d / "report.json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report == json.loads((d / "report.json").read_text())
    assert report["vertices"] == len(Vc) and report["markers"] == 40
    out = meshfile.read_mesh(d / "unified.ply")
    assert np.array_equal(out.triangles()[0], Fc)          # the template's topology
    err = np.linalg.norm(out.V - truth, axis=1) / bounding_box_diagonal(truth)
    assert err.mean() < 0.006, err.mean()                  # where each vertex truly goes
    assert report["mean_distance_rel"] < 1e-3 and report["matched"] > 0.95
    assert not list(d.glob("*.partial.*"))


def test_template_frame_and_plain_summary(files):
    d, Vc, Fc, truth = files
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", d / "pairs.cons",
               "--out", d / "on_target.obj", "--json", "--iterations", "2")
    assert r.returncode == 0, r.stderr
    sim = json.loads(r.stdout)["similarity"]
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", d / "pairs.cons",
               "--out", d / "back.obj", "--frame", "template", "--verbose", "--iterations", "2")
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout and "matched" in r.stdout
    # Every distance in one unit (the dog is doubled: absolute residuals
    # would be twice the shares), and the flipped share.
    report = json.loads(dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers",
                               d / "pairs.cons", "--out", d / "again.obj", "--json",
                               "--frame", "template", "--iterations", "2").stdout)
    line = r.stdout.strip()
    assert "in % of the target's diagonal" in line and "of triangles flipped" in line
    assert f"markers off by {100 * report['marker_mean_rel']:.3f} mean" in line
    assert f"{100 * report['flipped']:.2f}% of triangles flipped" in line
    assert np.isclose(report["marker_mean_rel"] * report["target_diagonal"],
                      report["marker_mean"])
    assert "[100.0%]" in r.stderr                          # progress lines went to stderr
    assert r.stderr.count("iteration") == 1 + 3 * 2        # markers, then 3 levels of 2
    back = meshfile.read_mesh(d / "back.obj").V
    on_target = meshfile.read_mesh(d / "on_target.obj").V
    # The same fit, mapped back by the inverse of the markers' similarity:
    # the turn and the move are undone, so it sits where the cat does.
    similarity = (sim["scale"], np.array(sim["rotation"]), np.array(sim["translation"]))
    assert np.allclose(apply_similarity(back, similarity), on_target, atol=1e-6)
    assert np.linalg.norm(back.mean(axis=0) - Vc.mean(axis=0)) < 0.1 * bounding_box_diagonal(Vc)
    # The turn of 90 degrees about z was found.
    assert np.allclose(similarity[1], TURN[1], atol=0.1)


def test_rigidity_reaches_the_core(files, tmp_path):
    """--rigidity is the core's w_rotation: the same fit as calling it, and refused below 0."""
    from deformation_morph.core import correspond as core

    d, Vc, Fc, _ = files
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", d / "pairs.cons",
               "--out", tmp_path / "rigid.obj", "--iterations", "1", "--rigidity", "0.5")
    assert r.returncode == 0, r.stderr
    target = meshfile.read_mesh(d / "dog.off")
    markers = core.read_markers(d / "pairs.cons")
    want = core.correspond(Vc, Fc, target.V, target.triangles()[0], markers,
                           schedule=core.default_schedule(1), w_rotation=0.5)
    plain = core.correspond(Vc, Fc, target.V, target.triangles()[0], markers,
                            schedule=core.default_schedule(1))
    got = meshfile.read_mesh(tmp_path / "rigid.obj").V
    diag = bounding_box_diagonal(target.V)
    assert np.abs(got - want.vertices).max() < 1e-5 * diag  # OBJ keeps enough digits
    assert np.abs(got - plain.vertices).max() > 1e-3 * diag  # and it does change the fit
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", d / "pairs.cons",
               "--out", tmp_path / "no.obj", "--rigidity", "-1")
    assert r.returncode == 2 and "--rigidity" in r.stderr
    assert not (tmp_path / "no.obj").exists()


@pytest.mark.parametrize("case, message", [
    ("no-marker-file", "no such marker file"),
    ("out-of-range", "outside 0.."),
    ("stl", "keep the template's vertex order"),
    ("missing-mesh", "no such file"),
    ("two-markers", "at least 3"),
])
def test_bad_input_exits_2_naming_the_problem(files, tmp_path, case, message):
    d = files[0]
    markers, out, target = d / "pairs.cons", tmp_path / "o.obj", d / "dog.off"
    if case == "no-marker-file":
        markers = tmp_path / "nope.txt"
    elif case == "out-of-range":
        markers = tmp_path / "far.txt"
        markers.write_text("0 0\n1 1\n2 999999\n")
    elif case == "stl":
        out = tmp_path / "o.stl"
    elif case == "missing-mesh":
        target = tmp_path / "gone.off"
    elif case == "two-markers":
        markers = tmp_path / "two.txt"
        markers.write_text("0 0\n1 1\n")
    r = dmorph("correspond", d / "cat.obj", target, "--markers", markers, "--out", out)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert message in r.stderr, r.stderr
    assert not out.exists()


def test_a_piece_nothing_holds_is_refused_as_the_operator_refuses_it(files, tmp_path):
    """The verb and the Wrap operator share one check (services.correspond):
    a piece of the template with no marker that, placed by the markers, does
    not overlap the target would float free."""
    d, Vc, Fc, _ = files
    far = Vc[Fc[:4].ravel()] + [40.0, 0, 0]           # four loose triangles far away
    meshfile.write_mesh(tmp_path / "cat_plus.obj", np.vstack([Vc, far]),
                        np.vstack([Fc, len(Vc) + np.arange(12).reshape(4, 3)]))
    out = tmp_path / "o.obj"
    r = dmorph("correspond", tmp_path / "cat_plus.obj", d / "dog.off", "--markers",
               d / "pairs.cons", "--out", out)
    assert r.returncode == 2, r.stderr
    assert "a piece of 3 vertices" in r.stderr and "add a marker pair on it" in r.stderr
    assert not out.exists()


def test_a_target_piece_without_markers_far_away_is_left_out_and_said(files, tmp_path):
    """A second dog beside the target, no marker on it: the wrap is the one
    onto the dog alone (it used to be dragged towards the second, at exit
    0), and the verb says which piece it left out."""
    d, Vc, Fc, _ = files
    dog = meshfile.read_mesh(d / "dog.off")
    Vt, Ft = dog.V, dog.triangles()[0]
    shift = [0, 0, 1.5 * np.ptp(Vt[:, 2])]
    meshfile.write_mesh(tmp_path / "two.obj", np.vstack([Vt, Vt + shift]),
                        np.vstack([Ft, Ft + len(Vt)]))
    outs = []
    for target in (d / "dog.off", tmp_path / "two.obj"):
        out = tmp_path / f"{target.stem}.ply"
        r = dmorph("correspond", d / "cat.obj", target, "--markers", d / "pairs.cons",
                   "--out", out, "--json")
        assert r.returncode == 0, r.stderr
        outs.append((meshfile.read_mesh(out).V, json.loads(r.stdout), r.stderr))
    (alone, _, _), (beside, report, stderr) = outs
    assert np.abs(beside - alone).max() < 1e-4 * bounding_box_diagonal(Vt)
    assert report["pieces_left"] == 1 and report["pieces_left_vertices"] == len(Vt)
    assert "1 of its 2 pieces" in stderr and "hold no marker" in stderr


def test_a_target_wound_inside_out_is_refused_before_the_solve(files, tmp_path):
    """The wrap pairs points whose normals agree: onto a dog whose faces are
    reversed it matched 6% and exited 0. Refused now, naming both meshes, the
    problem and the fixes; --flip-target wraps it as the dog itself."""
    d, Vc, Fc, truth = files
    dog = meshfile.read_mesh(d / "dog.off")
    F = dog.triangles()[0]
    meshfile.write_mesh(tmp_path / "dog_flipped.obj", dog.V, F[:, ::-1])
    out = tmp_path / "o.obj"
    r = dmorph("correspond", d / "cat.obj", tmp_path / "dog_flipped.obj", "--markers",
               d / "pairs.cons", "--out", out)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "cat.obj faces outward and " in r.stderr
    assert "dog_flipped.obj faces inward" in r.stderr and "Recalculate Outside" in r.stderr
    assert "--flip-target" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
    r = dmorph("correspond", d / "cat.obj", tmp_path / "dog_flipped.obj", "--markers",
               d / "pairs.cons", "--out", out, "--flip-target", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["matched"] > 0.95 and report["flipped"] < 0.03
    plain = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", d / "pairs.cons",
                   "--out", tmp_path / "plain.obj")
    assert plain.returncode == 0, plain.stderr
    assert np.allclose(meshfile.read_mesh(out).V, meshfile.read_mesh(tmp_path / "plain.obj").V)
    # Both inward is no disagreement; the flip then makes one.
    meshfile.write_mesh(tmp_path / "cat_flipped.obj", Vc, Fc[:, ::-1])
    r = dmorph("correspond", tmp_path / "cat_flipped.obj", tmp_path / "dog_flipped.obj",
               "--markers", d / "pairs.cons", "--out", tmp_path / "both.obj", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["matched"] > 0.95, r.stderr
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", d / "pairs.cons",
               "--out", tmp_path / "no.obj", "--flip-target")
    assert r.returncode == 2 and "turn the flip off" in r.stderr, r.stderr
    assert not (tmp_path / "no.obj").exists()


def test_a_wrap_that_matched_too_little_is_refused(files, tmp_path):
    """Marker partners shifted by one pair each join different parts: the
    wrap ends, with small marker residuals, in a shape that matched little
    of the dog. Exit 2, nothing written, the share and the likely causes."""
    d, Vc, Fc, _ = files
    pairs = np.loadtxt(d / "pairs.cons", skiprows=1, delimiter=",", dtype=int)
    wrong = tmp_path / "wrong.txt"
    np.savetxt(wrong, np.c_[pairs[:, 0], np.roll(pairs[:, 1], 1)], fmt="%d")
    out = tmp_path / "o.obj"
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", wrong, "--out", out)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "cat.obj -> " in r.stderr and "dog.off: only " in r.stderr
    assert "of the template's vertices matched the target" in r.stderr
    assert "markers on the wrong places" in r.stderr and "--min-matched" in r.stderr
    assert not out.exists() and "Traceback" not in r.stderr
    share = float(r.stderr.split("only ")[1].split("%")[0]) / 100
    # Asked for less, the same wrap is written, and its report says that share.
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", wrong, "--out", out,
               "--min-matched", "0", "--json")
    assert r.returncode == 0 and out.exists(), r.stderr
    assert round(100 * json.loads(r.stdout)["matched"], 1) == round(100 * share, 1)
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", wrong, "--out", out,
               "--min-matched", "1.5")
    assert r.returncode == 2 and "--min-matched 1.5: must be >= 0 and <= 1" in r.stderr
