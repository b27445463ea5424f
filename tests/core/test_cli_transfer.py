# SPDX-License-Identifier: GPL-3.0-or-later
"""The transfer verb on mesh files, run as a user runs it: a separate process,
files in and out, no Blender."""

import json

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.primitives import CAT, DOG, creature
from deformation_morph.core.transfer import TransferSetup, transfer_wrap_options
from dmtest import dmorph, write_obj_unchecked

MARKERS = np.repeat(np.arange(0, 196, 4)[:, None], 2, axis=1)


def lean(V, amount):
    """The body leans forward: height shifts x, more at the top."""
    out = V.copy()
    out[:, 0] += amount * (V[:, 2] - V[:, 2].min()) ** 2
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Cat at rest (OBJ) with two poses, a dog of another topology (OFF), markers."""
    d = tmp_path_factory.mktemp("transfer")
    Vs, Fs = creature(CAT, resolution=1)
    Vt, Ft = creature(DOG, resolution=2)
    meshfile.write_mesh(d / "cat.obj", Vs, Fs)
    meshfile.write_mesh(d / "dog.off", Vt, Ft)
    meshfile.write_mesh(d / "lean.obj", lean(Vs, 0.2), Fs)
    meshfile.write_mesh(d / "back.ply", lean(Vs, -0.15), Fs)
    (d / "pairs.txt").write_text("".join(f"{a} {b}\n" for a, b in MARKERS))
    (d / "out").mkdir()
    return d, (Vs, Fs, Vt, Ft)


def test_writes_each_pose_in_the_targets_order(files):
    d, (Vs, Fs, Vt, Ft) = files
    r = dmorph("transfer", d / "cat.obj", d / "dog.off", "--markers", d / "pairs.txt",
               "--poses", d / "lean.obj", d / "back.ply", "--out-dir", d / "out",
               "--quality", "fast", "--json", "--report", d / "report.json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report == json.loads((d / "report.json").read_text())
    assert report["poses"] == 2 and report["options"]["quality"] == "fast"
    assert sorted(p.name for p in (d / "out").iterdir()) == ["back.obj", "lean.obj"]
    setup = TransferSetup.build(Vs, Fs, Vt, Ft, MARKERS,
                                wrap_options=transfer_wrap_options("fast"))
    for name, amount in (("lean", 0.2), ("back", -0.15)):
        out = meshfile.read_mesh(d / "out" / f"{name}.obj")
        assert np.array_equal(out.triangles()[0], Ft)               # the target's own faces
        assert np.abs(out.V - setup.transfer(lean(Vs, amount))).max() < 1e-9
        # The dog leans as the cat does (not a copy of the cat's shape).
        assert np.abs(out.V[:, 2] - Vt[:, 2]).max() < 0.05 * np.ptp(Vt[:, 2])
        assert np.sign(np.mean(out.V[:, 0] - Vt[:, 0])) == np.sign(amount)


def test_plain_summary_and_progress(files):
    d, _ = files
    r = dmorph("transfer", d / "cat.obj", d / "dog.off", "--markers", d / "pairs.txt",
               "--poses", d / "lean.obj", "--out-dir", d / "out", "--quality", "fast",
               "--suffix", ".ply", "--verbose")
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("wrote 1 poses") and "ms a pose" in r.stdout
    assert "[100.0%]" in r.stderr and (d / "out" / "lean.ply").is_file()


@pytest.mark.parametrize("case", ["vertex count", "nan", "no poses", "same stem", "mirror"])
def test_bad_input_exits_2_naming_it_and_writes_nothing(files, tmp_path, case):
    d, (Vs, Fs, Vt, Ft) = files
    out = tmp_path / "out"
    out.mkdir()
    poses = [d / "lean.obj"]
    if case == "vertex count":
        poses.append(d / "dog.off")
    elif case == "nan":
        bad = lean(Vs, 0.2)
        bad[3] = np.nan
        write_obj_unchecked(tmp_path / "nan.obj", bad, Fs)
        poses.append(tmp_path / "nan.obj")
    elif case == "same stem":
        poses.append(tmp_path / "lean.obj")
        meshfile.write_mesh(tmp_path / "lean.obj", Vs, Fs)
    extra = ["--mirror", "plane"] if case == "mirror" else []
    args = ["transfer", d / "cat.obj", d / "dog.off", "--markers", d / "pairs.txt",
            "--out-dir", out, "--quality", "fast", *extra]
    r = dmorph(*args, *(["--poses", *poses] if case != "no poses" else []))
    assert r.returncode == 2, (r.returncode, r.stderr)
    expected = {"vertex count": "dog.off: has 3106 vertices", "nan": "nan.obj",
                "no poses": "--poses", "same stem": "'lean'", "mirror": "--mirror"}[case]
    assert expected in r.stderr, r.stderr
    assert list(out.iterdir()) == []
