# SPDX-License-Identifier: GPL-3.0-or-later
"""core.axes: a file's up and forward turned into Blender's frame, and the
guess of which axis looks up; the verbs' --up/--forward and check's hint."""

import itertools
import json

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.axes import AXIS_NAMES, AxesError, file_axes, guess_up
from deformation_morph.core.primitives import CAT, DOG, HORSE, creature, subdivide
from dmtest import dmorph

PAIRS = [(f, u) for f, u in itertools.product(AXIS_NAMES, AXIS_NAMES) if f[-1] != u[-1]]


def test_every_frame_is_a_rotation_taking_forward_to_y_and_up_to_z():
    assert len(PAIRS) == 24
    for forward, up in PAIRS:
        axes = file_axes(forward, up)
        M = axes.matrix
        assert np.allclose(M @ M.T, np.eye(3)) and np.isclose(np.linalg.det(M), 1.0)
        f = np.zeros(3)
        f["XYZ".index(forward[-1])] = -1 if forward.startswith("-") else 1
        u = np.zeros(3)
        u["XYZ".index(up[-1])] = -1 if up.startswith("-") else 1
        assert np.array_equal(M @ f, [0, 1, 0]) and np.array_equal(M @ u, [0, 0, 1])
        V = np.random.default_rng(0).normal(size=(10, 3))
        assert np.allclose(axes.from_blender(axes.to_blender(V)), V, atol=1e-15)
    assert file_axes().is_identity and file_axes(up="Z", forward="Y").is_identity
    # Blender's OBJ importer's pair for a Y-up file.
    assert file_axes(up="Y").forward == "-Z"


@pytest.mark.parametrize("forward, up", [("Y", "Y"), ("Z", "-Z"), ("W", "Z"), ("Y", "up")])
def test_axes_that_make_no_frame_are_refused(forward, up):
    with pytest.raises(AxesError, match="--up/--forward"):
        file_axes(forward, up)


@pytest.mark.parametrize("params", [CAT, HORSE, DOG], ids=["cat", "horse", "dog"])
def test_the_up_guess_is_never_wrong_on_made_creatures_in_24_orientations(params):
    V, F = creature(params)
    named = 0
    for forward, up in PAIRS:
        guess = guess_up(file_axes(forward, up).from_blender(V), F)
        assert guess.axis in (None, up), (forward, up, guess)
        named += guess.axis == up
    # The cat and horse are named in every orientation; the made dog's raised
    # tail reaches as high as its head, so its back may look like a stance.
    assert named == 24 or params is DOG


def _write_yup(path, V, F):
    """A mesh file as a Y-up package writes it (forward -Z)."""
    meshfile.write_mesh(path, file_axes(up="Y").from_blender(V), F)


def test_check_names_the_up_axis_and_advises(tmp_path):
    V, F = creature(CAT)
    _write_yup(tmp_path / "cat_yup.obj", V, F)
    meshfile.write_mesh(tmp_path / "cat.obj", V, F)
    r = dmorph("check", tmp_path / "cat_yup.obj", tmp_path / "cat.obj")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert "looks Y up" in lines[0] and "in 1 piece" in lines[0]
    assert "give --up Y" in r.stdout
    assert "looks Z up" in r.stdout.split("cat.obj:")[-1]
    r = dmorph("check", tmp_path / "cat_yup.obj", "--up", "Y", "--json")
    report = json.loads(r.stdout)[0]
    assert report["up"] == "Z" and not any("looks" in w for w in report["warnings"])
    assert report["counts"]["components"] == 1


def test_check_counts_pieces(tmp_path):
    V, F = creature(CAT, resolution=1)
    meshfile.write_mesh(tmp_path / "two.obj", np.vstack([V, V + 5.0]),
                        np.vstack([F, F + len(V)]))
    report = json.loads(dmorph("check", tmp_path / "two.obj", "--json").stdout)[0]
    assert report["counts"]["components"] == 2
    assert any("2 disconnected pieces" in w for w in report["warnings"])


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """A cat template and a re-tessellated dog with true marker pairs, written
    Z up and written Y up (forward -Z)."""
    d = tmp_path_factory.mktemp("axes")
    Vc, Fc = creature(CAT, resolution=1)
    V, F = creature(DOG, resolution=1)
    Vt, Ft = subdivide(V, F, 1, method="midpoint")
    picked = np.linspace(0, len(Vc) - 1, 40).astype(int)
    (d / "markers.txt").write_text("".join(f"{i} {i}\n" for i in picked))
    meshfile.write_mesh(d / "cat.obj", Vc, Fc)
    meshfile.write_mesh(d / "dog.off", Vt, Ft)
    _write_yup(d / "cat_yup.obj", Vc, Fc)
    _write_yup(d / "dog_yup.off", Vt, Ft)
    return d


def test_correspond_and_morph_read_and_write_in_the_files_frame(pair, tmp_path):
    d = pair
    yup = file_axes(up="Y")
    for stem, extra in (("z", ()), ("y", ("--up", "Y"))):
        suffix = "" if stem == "z" else "_yup"
        r = dmorph("correspond", d / f"cat{suffix}.obj", d / f"dog{suffix}.off",
                   "--markers", d / "markers.txt", "--out", tmp_path / f"wrap_{stem}.obj",
                   "--iterations", "1", *extra)
        assert r.returncode == 0, r.stderr
        r = dmorph("morph", d / f"cat{suffix}.obj", tmp_path / f"wrap_{stem}.obj",
                   "--weights", "0.5", "--normalize", "--out", tmp_path / f"half_{stem}.obj",
                   *extra)
        assert r.returncode == 0, r.stderr
    for name in ("wrap", "half"):
        Z = meshfile.read_mesh(tmp_path / f"{name}_z.obj").V
        Y = meshfile.read_mesh(tmp_path / f"{name}_y.obj").V
        # The Y-up run's result is the Z-up run's, in the Y-up files' frame.
        assert np.allclose(yup.to_blender(Y), Z, atol=1e-7 * np.ptp(Z)), name


def test_a_missing_out_dir_is_made_and_a_failed_run_leaves_none(pair, tmp_path):
    d = pair
    out = tmp_path / "new" / "deeper"
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", d / "markers.txt",
               "--out-dir", out, "--iterations", "1")
    assert r.returncode == 0, r.stderr
    assert (out / "dog.obj").exists()
    (tmp_path / "bad.txt").write_text("0 999999\n1 2\n3 4\n")
    gone = tmp_path / "gone" / "deeper"
    r = dmorph("correspond", d / "cat.obj", d / "dog.off", "--markers", tmp_path / "bad.txt",
               "--out-dir", gone)
    assert r.returncode == 2, r.stderr
    assert not (tmp_path / "gone").exists()


def test_a_negative_axis_and_blenders_own_names_are_taken(pair, tmp_path):
    d = pair
    for up in ("--up=-Z", "--up=NEGATIVE_Z"):
        r = dmorph("check", d / "cat.obj", up, "--forward", "Y", "--json")
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)[0]["up"] == "-Z"
    r = dmorph("check", d / "cat.obj", "--up", "Y", "--forward", "Y")
    assert r.returncode == 2 and "lie on one axis" in r.stderr


REST_POSES = [(("sumner_deftransfer", "horse", "horse-reference.obj"), "Y"),
              (("sumner_deftransfer", "camel", "camel-reference.obj"), "Y"),
              (("sumner_deftransfer", "cat", "cat-reference.obj"), "Y"),
              (("sumner_deftransfer", "lion", "lion-reference.obj"), "Y"),
              (("lowpoly_cat_dog", "cat", "cat_reference.obj"), "Y"),
              (("lowpoly_cat_dog", "dog", "dog_reference.obj"), "Y"),
              (("tosca", "horse0.off"), "Z"), (("tosca", "dog0.off"), "Z"),
              (("tosca", "cat0.off"), "Z"), (("tosca", "centaur0.off"), "Z"),
              (("faust", "tr_reg_000.off"), "Y")]


@pytest.mark.parametrize("parts, up", REST_POSES, ids=[p[-1] for p, _ in REST_POSES])
def test_the_up_guess_on_research_meshes_at_rest(parts, up):
    from dmtest import shared_data

    path = shared_data(*parts)
    mesh = meshfile.read_mesh(path)
    assert guess_up(mesh.V, mesh.triangles()[0]).axis == up
