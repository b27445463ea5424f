# SPDX-License-Identifier: GPL-3.0-or-later
"""How the command line starts: a verb on mesh files never imports Blender
(``--help`` not even numpy), and ``./dmorph`` runs nothing from the folder it
is started in."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.primitives import CAT, DOG, creature
from dmtest import REPO, dmorph

# Runs one verb as the CLI does and says which heavy modules it brought in.
CHILD = """
import json, sys
from deformation_morph import cli
try:
    code = cli.main(json.loads(sys.argv[1]))
except SystemExit as exc:
    code = exc.code
loaded = sorted({m.split(".")[0] for m in sys.modules} & {"bpy", "bmesh", "mathutils", "numpy",
                                                         "scipy"})
print(json.dumps({"code": code, "loaded": loaded}), file=sys.stderr)
"""


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    d = tmp_path_factory.mktemp("start")
    Vc, Fc = creature(CAT, resolution=1)
    Vd, Fd = creature(DOG, resolution=1)
    meshfile.write_mesh(d / "cat.obj", Vc, Fc)
    meshfile.write_mesh(d / "dog.off", Vd, Fd)
    meshfile.write_mesh(d / "dog.obj", Vd, Fc)   # a unified model of the cat (same vertices)
    picked = np.linspace(0, len(Vc) - 1, 12).astype(int)
    (d / "pairs.txt").write_text("".join(f"{i} {i}\n" for i in picked))
    return d


def loaded_by(argv):
    r = subprocess.run([sys.executable, "-I", "-c", CHILD, json.dumps([str(a) for a in argv])],
                       capture_output=True, text=True, timeout=300)
    return json.loads(r.stderr.strip().splitlines()[-1])


@pytest.mark.parametrize("verb, words", [
    ("correspond", ("--markers", "--frame", "--jobs", "--out-dir", "{stem}")),
    ("morph", ("--weights", "--normalize")),
    ("check", ("--json", "non-manifold")),
    ("analyze", ("--descriptor", "--components")),
    ("rig", ("--models", "--spec")),
    ("render", ("--engine", "--frames")),
    ("drive", ("--intrinsics", "--camera")),
])
def test_every_verb_has_its_help(verb, words):
    r = dmorph(verb, "--help")
    assert r.returncode == 0, r.stderr
    assert all(word in r.stdout for word in words), (verb, r.stdout)


def test_the_help_lists_every_verb():
    r = dmorph("--help")
    assert r.returncode == 0
    assert all(verb in r.stdout for verb in ("correspond", "morph", "check", "analyze", "rig",
                                             "render", "drive"))


def test_help_imports_neither_blender_nor_numpy():
    for argv in (["--help"], ["correspond", "--help"], ["rig", "--help"]):
        result = loaded_by(argv)
        assert result == {"code": 0, "loaded": []}, (argv, result)


@pytest.mark.parametrize("verb", ["check", "correspond", "morph", "analyze"])
def test_mesh_file_verbs_run_without_blender(meshes, tmp_path, verb):
    d = meshes
    argv = {"check": ["check", d / "cat.obj", d / "dog.off"],
            "correspond": ["correspond", d / "cat.obj", d / "dog.off", "--markers",
                           d / "pairs.txt", "--out", tmp_path / "u.obj", "--iterations", "1"],
            "morph": ["morph", d / "cat.obj", d / "dog.obj", "--weights", "0.5",
                      "--out", tmp_path / "m.obj"],
            "analyze": ["analyze", "--template", d / "cat.obj", "--out", tmp_path / "a",
                        d / "cat.obj", d / "dog.obj", "--components", "1"]}[verb]
    result = loaded_by(argv)
    assert result["code"] == 0, result
    assert "numpy" in result["loaded"] and not {"bpy", "bmesh", "mathutils"} & set(
        result["loaded"]), result


def test_dmorph_ignores_modules_in_the_current_folder(meshes, tmp_path):
    """``python -m`` puts the current folder first on sys.path; ./dmorph runs
    isolated, so a json.py or numpy.py there is never imported."""
    venv = pathlib.Path(sys.executable).parent.parent
    if venv.parent != REPO / ".venv":
        pytest.skip("./dmorph runs the checkout's own venv; these tests run in another Python")
    for name in ("json", "numpy"):
        (tmp_path / f"{name}.py").write_text(
            "import sys\nsys.stderr.write('hostile module ran\\n')\nraise SystemExit(97)\n")
    env = dict(os.environ, BLENDER=venv.name)
    r = subprocess.run([str(REPO / "dmorph"), "check", "--json", str(meshes / "cat.obj")],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr
    assert "hostile" not in r.stderr and json.loads(r.stdout)[0]["ok"]
