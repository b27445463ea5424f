# SPDX-License-Identifier: GPL-3.0-or-later
"""The bad-input matrix: every verb, run as a user runs it, on input it must
refuse. Each case asserts exit code 2 (bad input, never 1: that is for our
bugs), a message naming the file or option and the problem, no numpy
warning on stderr, and that nothing was written (the folder is as it was,
no temporary left).

Grow it with every verb and option: a case is the arguments after the verb
(``{d}`` is the case's folder, holding the made meshes and files below) and
the words the message must hold (a word starting with ``!`` must not be in it).
"""

import json
import os
import pathlib
import stat

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.primitives import CAT, DOG, creature
from dmtest import dmorph

CORRESPOND = ("correspond", "{d}/cat.obj", "{d}/dog.obj", "--markers", "{d}/pairs.txt",
              "--iterations", "1")
MORPH = ("morph", "{d}/cat.obj", "{d}/dog.obj", "--weights", "0.5")
TRANSFER = ("transfer", "{d}/cat.obj", "{d}/dog.obj", "--markers", "{d}/pairs.txt",
            "--out-dir", "{d}/poses", "--quality", "fast")
ANALYZE = ("analyze", "--template", "{d}/cat.obj", "{d}/cat.obj", "{d}/dog.obj", "{d}/dog2.obj")
DRIVE = ("drive", "{d}/fake.blend", "{d}/depth", "--intrinsics", "500,500,32,24")
RENDER = ("render", "{d}/fake.blend")

MESH_CASES = {
    # numbers given as options: finite and in range, named as the user typed them
    "correspond-reverse-inf": (CORRESPOND + ("--out", "{d}/o.obj", "--reverse", "inf"),
                               ["--reverse inf", "must be a finite number"]),
    "correspond-reverse-nan": (CORRESPOND + ("--out", "{d}/o.obj", "--reverse", "nan"),
                               ["--reverse nan", "must be a finite number"]),
    "correspond-rigidity-neg": (CORRESPOND + ("--out", "{d}/o.obj", "--rigidity", "-1"),
                                ["--rigidity -1.0", "must be >= 0"]),
    "correspond-max-angle-0": (CORRESPOND + ("--out", "{d}/o.obj", "--max-angle", "0"),
                               ["--max-angle 0.0", "must be > 0 and <= 180"]),
    "correspond-max-distance-nan": (CORRESPOND + ("--out", "{d}/o.obj", "--max-distance", "nan"),
                                    ["--max-distance nan", "must be a finite number"]),
    "correspond-iterations-0": (CORRESPOND + ("--out", "{d}/o.obj", "--iterations", "0"),
                                ["--iterations 0", "must be >= 1"]),
    "correspond-min-matched-nan": (CORRESPOND + ("--out", "{d}/o.obj", "--min-matched", "nan"),
                                   ["--min-matched nan", "must be a finite number"]),
    # outputs that cannot be written: refused before the work, naming the path
    "correspond-out-is-folder": (CORRESPOND + ("--out", "{d}/folder.obj"),
                                 ["folder.obj", "is a folder"]),
    "correspond-out-no-folder": (CORRESPOND + ("--out", "{d}/none/o.obj"),
                                 ["none/o.obj", "does not exist"]),
    "correspond-report-no-folder": (CORRESPOND + ("--out", "{d}/o.obj", "--report",
                                                  "{d}/none/r.json"),
                                    ["--report", "none/r.json", "does not exist"]),
    "correspond-out-unwritable": (CORRESPOND + ("--out", "{d}/locked/o.obj"),
                                  ["locked/o.obj", "not writable"]),
    "correspond-out-proc": (CORRESPOND + ("--out", "/proc/dmorph-o.obj"),
                            ["/proc/dmorph-o.obj", "cannot write"]),
    "morph-smoothness-inf": (MORPH + ("--out", "{d}/o.obj", "--method", "smooth",
                                      "--smoothness", "inf"),
                             ["--smoothness inf", "must be a finite number"]),
    "morph-out-stl": (MORPH + ("--out", "{d}/o.stl"), ["o.stl", "STL"]),
    "morph-out-is-folder": (MORPH + ("--out", "{d}/folder.obj"), ["folder.obj", "is a folder"]),
    "morph-out-unwritable": (MORPH + ("--out", "{d}/locked/o.obj"),
                             ["locked/o.obj", "not writable"]),
    # meshes and markers no verb can work from, refused naming them (each
    # was a wrong answer at exit 0, a traceback or a message blaming another file)
    "check-collapsed": (("check", "{d}/point.obj"),
                        ["point.obj: every one of its", "triangles has zero area"]),
    "morph-model-collapsed-normalize": (("morph", "{d}/cat.obj", "{d}/point.obj", "--weights",
                                         "0.5", "--normalize", "--out", "{d}/o.obj"),
                                        ["point.obj", "zero area"]),
    "morph-model-in-another-order": (("morph", "{d}/cat.obj", "{d}/shuffled.obj", "--weights",
                                      "1", "--out", "{d}/o.obj"),
                                     ["shuffled.obj: its faces join other vertices",
                                      "not in the template's order"]),
    "correspond-markers-at-one-point": (("correspond", "{d}/cat.obj", "{d}/dog.obj",
                                         "--markers", "{d}/one-point.txt", "--out", "{d}/o.obj"),
                                        ["one-point.txt", "vertices of {d}/dog.obj are all at "
                                         "one point"]),
    "correspond-markers-on-a-line": (("correspond", "{d}/cat.obj", "{d}/dog.obj", "--markers",
                                      "{d}/line.txt", "--out", "{d}/o.obj"),
                                     ["line.txt", "vertices of {d}/cat.obj all lie on one line"]),
    "transfer-markers-on-a-line": (TRANSFER[:4] + ("{d}/line.txt",) + TRANSFER[5:]
                                   + ("--poses", "{d}/dog.obj"),
                                   ["line.txt", "all lie on one line"]),
    "transfer-collapsed-pose": (TRANSFER + ("--poses", "{d}/dog2.obj", "{d}/point.obj"),
                                ["pose '{d}/point.obj' has all its", "at one point"]),
    "transfer-target-inward": (("transfer", "{d}/cat.obj", "{d}/dog-inward.obj")
                               + TRANSFER[3:] + ("--poses", "{d}/dog.obj"),
                               ["dog-inward.obj faces inward", "Recalculate Outside",
                                "!--flip-target", "!Correspondence panel"]),
    "transfer-wrap-failed": (TRANSFER[:4] + ("{d}/shifted.txt",) + TRANSFER[5:]
                             + ("--poses", "{d}/dog.obj"),
                             ["cat.obj -> ", "of the source's vertices matched", "--min-matched"]),
    "transfer-min-matched-big": (TRANSFER + ("--poses", "{d}/dog.obj", "--min-matched", "1.5"),
                                 ["--min-matched must be in [0, 1]", "1.5"]),
    "analyze-smoothness-nan": (ANALYZE + ("--out", "{d}/an", "--method", "smooth",
                                          "--smoothness", "nan"),
                               ["--smoothness nan", "must be a finite number"]),
    "analyze-components-0": (ANALYZE + ("--out", "{d}/an", "--components", "0"),
                             ["--components 0", "must be >= 1"]),
    "analyze-group-distance-neg": (ANALYZE + ("--out", "{d}/an", "--group-distance", "-1"),
                                   ["--group-distance -1.0", "must be > 0"]),
}

# Verbs that need Blender: each case starts bpy in its own process, so only
# the cases that check something the mesh verbs do not.
BLENDER_CASES = {
    "drive-iterations-0": (DRIVE + ("--out", "{d}/x.blend", "--iterations", "0"),
                           ["--iterations 0", "must be >= 1"]),
    "drive-near-nan": (DRIVE + ("--out", "{d}/x.blend", "--near", "nan"),
                       ["--near nan", "must be a finite number"]),
    "drive-far-before-near": (DRIVE + ("--out", "{d}/x.blend", "--near", "2", "--far", "1"),
                              ["--far 1", "--near 2"]),
    "drive-out-txt": (DRIVE + ("--out", "{d}/x.txt"), ["--out", "x.txt", "must be a .blend"]),
    "drive-not-a-blend": (DRIVE + ("--out", "{d}/x.blend"), ["fake.blend", "not a .blend file"]),
    "drive-rig-txt": (("drive", "{d}/pairs.txt", "{d}/depth", "--intrinsics", "1,1,1,1",
                       "--out", "{d}/x.blend"), ["pairs.txt", "must be a .blend"]),
    "render-fps-0": (RENDER + ("--out", "{d}/frames", "--fps", "0", "--video"),
                     ["--fps 0", "must be >= 1"]),
    "render-samples-0": (RENDER + ("--out", "{d}/frames", "--samples", "0"),
                         ["--samples 0", "must be >= 1"]),
    "render-no-out": (RENDER, ["--out DIR is required"]),
    "render-farm-job-is-file": (RENDER + ("--farm-job", "{d}/pairs.txt"),
                                ["--farm-job", "pairs.txt", "is a file"]),
    "render-farm-job-not-a-blend": (RENDER + ("--farm-job", "{d}/job"),
                                    ["fake.blend", "not a .blend file"]),
    "render-farm-job-samples-0": (RENDER + ("--farm-job", "{d}/job", "--samples", "0"),
                                  ["--samples 0", "must be >= 1"]),
    "rig-out-txt": (("rig", "{d}/cat.obj", "--out", "{d}/x.txt"),
                    ["--out", "x.txt", "must be a .blend"]),
    # rig descriptions: a value of the wrong type or range is refused naming the file
    # and the key, not clamped (samples -3 became 1), truncated (names over 63
    # bytes) or taken for true (camera = "no" added a camera)
    "rig-keyframes-int": (("rig", "--spec", "{d}/keyframes-int.json", "--out", "{d}/x.blend"),
                          ["keyframes-int.json: slider 'Dog'", "keyframes must be a list"]),
    "rig-frames-huge": (("rig", "--spec", "{d}/frames-huge.json", "--out", "{d}/x.blend"),
                        ["frames-huge.json: frames 100000000000.0", "<= 1048574"]),
    "rig-samples-neg": (("rig", "--spec", "{d}/samples-neg.json", "--out", "{d}/x.blend"),
                        ["samples-neg.json: slider 1: samples -3", "must be >= 2"]),
    "rig-size-nan": (("rig", "--spec", "{d}/size-nan.toml", "--out", "{d}/x.blend"),
                     ["size-nan.toml: slider 1: size nan", "must be a finite number"]),
    "rig-camera-no": (("rig", "--spec", "{d}/camera-no.json", "--out", "{d}/x.blend"),
                      ["camera-no.json: camera must be true or false", "'no'"]),
    "rig-name-long": (("rig", "--spec", "{d}/name-long.json", "--out", "{d}/x.blend"),
                      ["name-long.json: slider 1: name", "70 bytes long"]),
    "rig-model-name-long": (("rig", "{d}/cat.obj", "--models", "M" * 64 + "={d}/dog.obj",
                             "--out", "{d}/x.blend"), ["--models: name", "64 bytes long"]),
    "rig-merge-int": (("rig", "--spec", "{d}/merge-int.json", "--out", "{d}/x.blend"),
                      ["merge-int.json: slider 1: merge must be a table", "3"]),
    "rig-models-list": (("rig", "--spec", "{d}/models-list.json", "--out", "{d}/x.blend"),
                        ["models-list.json: models must be a table", "['dog.obj']"]),
}

RIG_SPECS = {
    "keyframes-int.json": {"sliders": [{"model": "Dog", "keyframes": 5}]},
    "frames-huge.json": {"frames": [1, 1e11]},
    "samples-neg.json": {"sliders": [{"model": "Dog", "mode": "triangle", "samples": -3}]},
    "camera-no.json": {"camera": "no"},
    "name-long.json": {"sliders": [{"model": "Dog", "name": "N" * 70}]},
    "merge-int.json": {"sliders": [{"model": "Dog", "kind": "merge", "merge": 3}]},
    "models-list.json": {"models": ["dog.obj"]},
}


def _files(d):
    """Every file and folder under ``d`` with its size and modification time."""
    seen = {}
    for root, dirs, files in os.walk(d):
        for name in dirs + files:
            path = pathlib.Path(root, name)
            info = path.stat()
            seen[str(path.relative_to(d))] = (stat.S_ISDIR(info.st_mode), info.st_size,
                                              info.st_mtime_ns)
    return seen


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A cat template, a dog (its unified model: same vertices), marker
    pairs, a file that only claims to be a .blend, an empty frames folder, a
    folder named like a mesh and a read-only folder."""
    d = tmp_path_factory.mktemp("bad-input")
    Vc, Fc = creature(CAT, resolution=1)
    Vd, _ = creature(DOG, resolution=1)
    meshfile.write_mesh(d / "cat.obj", Vc, Fc)
    meshfile.write_mesh(d / "dog.obj", Vd, Fc)
    meshfile.write_mesh(d / "dog2.obj", 0.5 * (Vc + Vd), Fc)
    picked = np.linspace(0, len(Vc) - 1, 40).astype(int)
    (d / "pairs.txt").write_text("".join(f"{i} {i}\n" for i in picked))
    # Meshes and markers that cannot be worked from: the cat shrunk to a
    # point, the dog in another vertex order and wound inside out, marker
    # partners all one vertex or shifted by one pair, marker vertices on a line.
    meshfile.write_mesh(d / "point.obj", np.zeros_like(Vc), Fc)
    order = np.random.default_rng(0).permutation(len(Vd))
    meshfile.write_mesh(d / "shuffled.obj", Vd[order], np.argsort(order)[Fc])
    meshfile.write_mesh(d / "dog-inward.obj", Vd, Fc[:, ::-1])
    (d / "one-point.txt").write_text("".join(f"{i} 5\n" for i in picked))
    (d / "shifted.txt").write_text("".join(f"{i} {j}\n" for i, j in zip(picked,
                                                                        np.roll(picked, 1))))
    # On the line: the most vertices of the middle plane (y = 0) at one height.
    middle = np.flatnonzero(np.abs(Vc[:, 1]) < 1e-9)
    heights, counts = np.unique(np.round(Vc[middle, 2], 9), return_counts=True)
    spine = middle[np.round(Vc[middle, 2], 9) == heights[counts.argmax()]]
    assert len(spine) >= 3
    (d / "line.txt").write_text("".join(f"{i} {i}\n" for i in spine))
    (d / "fake.blend").write_text("not a blend file\n")
    for name, spec in RIG_SPECS.items():
        spec = {"template": "cat.obj", "models": {"Dog": "dog.obj"}, **spec}
        (d / name).write_text(json.dumps(spec))
    (d / "size-nan.toml").write_text('template = "cat.obj"\n[models]\nDog = "dog.obj"\n'
                                     '[[sliders]]\nmodel = "Dog"\nkind = "size"\n'
                                     'part = "part.head"\nsize = nan\n')
    (d / "depth").mkdir()
    (d / "folder.obj").mkdir()
    (d / "locked").mkdir()
    (d / "locked").chmod(0o555)
    yield d
    (d / "locked").chmod(0o755)


def _run_case(folder, argv, words):
    if any("locked" in a for a in argv) and os.access(folder / "locked", os.W_OK):
        pytest.skip("running as root: a read-only folder is writable (the /proc case covers "
                    "a folder that takes no file)")
    before = _files(folder)
    r = dmorph(*(a.replace("{d}", str(folder)) for a in argv))
    assert r.returncode == 2, (r.returncode, r.stderr)
    message = r.stderr.strip().splitlines()[-1]
    for word in words:
        word = word.replace("{d}", str(folder))
        if word.startswith("!"):
            assert word[1:] not in message, (word, r.stderr)
        else:
            assert word in message, (word, r.stderr)
    assert "Warning" not in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert _files(folder) == before                          # nothing written, nothing left
    assert not os.path.exists("/proc/dmorph-o.obj")


@pytest.mark.parametrize("case", sorted(MESH_CASES))
def test_mesh_verbs_refuse_bad_input(folder, case):
    _run_case(folder, *MESH_CASES[case])


@pytest.mark.parametrize("case", sorted(BLENDER_CASES))
def test_blender_verbs_refuse_bad_input(folder, case):
    _run_case(folder, *BLENDER_CASES[case])
