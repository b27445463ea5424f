# SPDX-License-Identifier: GPL-3.0-or-later
"""A user's own meshes, start to finish, without a line of Python: made
creatures written as a Y-up package writes them (forward -Z) go through
check -> correspond -> rig (a merge whose head is a geodesic ball around a
marker) -> render --view side --fill 0.8, all by the command line, and the
rendered pixels show the creature standing upright and filling the frame."""

import json

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.axes import file_axes
from deformation_morph.core.mesh import farthest_points
from deformation_morph.core.png import read_png
from deformation_morph.core.primitives import CAT, HORSE, creature, subdivide
from dmtest import dmorph

SIZE = (400, 200)   # wider than a quadruped's flank, so its height binds the fill
# The made creatures face +x; a model in Blender faces -y.
FACE_MINUS_Y = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _write_yup(path, V, F):
    """The mesh (in Blender's frame) as a Y-up, forward -Z package writes it."""
    meshfile.write_mesh(path, file_axes(up="Y").from_blender(V @ FACE_MINUS_Y.T), F)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("own")
    Vc, Fc = creature(CAT)
    Vh, Fh = creature(HORSE)
    # Another tessellation of the horse; its first vertices are the coarse ones,
    # so the marker pairs i -> i are true.
    Vt, Ft = subdivide(Vh, Fh, 1, method="midpoint")
    _write_yup(d / "cat.obj", Vc, Fc)
    _write_yup(d / "horse.off", Vt, Ft)
    picked = farthest_points(Vc, 40)
    (d / "cat_horse.txt").write_text("".join(f"{i} {i}\n" for i in picked))
    nose = int(np.argmax(Vc[:, 0]))
    (d / "rig.toml").write_text(f'''
template = "cat.obj"
up = "Y"
camera = true
light = true
frames = [1, 10]
markers = {{"marker.nose" = {nose}}}
[models]
Horse = "horse_unified.obj"
[groups]
"part.head" = {{around = ["marker.nose"], radius = 0.25}}
"blend.neck" = {{difference = [{{around = ["marker.nose"], radius = 0.33}}, "part.head"]}}
[[sliders]]
name = "Horse head"
kind = "merge"
merge = {{"part.head" = "Horse", rest = "template"}}
keyframes = [[1, 0.0], [10, 1.0]]
''')
    return d


def _silhouette(path):
    """(height, width) shares of the frame the opaque pixels span, and the mask."""
    image = read_png(path)
    mask = image[..., 3] > 0
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return ((rows[-1] - rows[0] + 1) / mask.shape[0], (cols[-1] - cols[0] + 1) / mask.shape[1],
            mask[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1])


def _runs(row):
    """Separate runs of True in a row of pixels."""
    return int(np.sum(np.diff(np.concatenate([[0], row.astype(np.int8), [0]])) == 1))


def test_a_y_up_creature_from_check_to_a_side_view_render(files, tmp_path):
    d = files
    # check: both files look Y up, and say how to stand them upright.
    r = dmorph("check", d / "cat.obj", d / "horse.off")
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("; looks Y up") == 2 and r.stdout.count("give --up Y") == 2
    r = dmorph("check", d / "cat.obj", d / "horse.off", "--up", "Y", "--json")
    assert [rep["up"] for rep in json.loads(r.stdout)] == ["Z", "Z"]

    # correspond in the files' own frame.
    r = dmorph("correspond", d / "cat.obj", d / "horse.off", "--markers", d / "cat_horse.txt",
               "--out", d / "horse_unified.obj", "--up", "Y")
    assert r.returncode == 0, r.stderr
    unified = meshfile.read_mesh(d / "horse_unified.obj").V
    truth = meshfile.read_mesh(d / "horse.off").V[:len(unified)]
    assert np.linalg.norm(unified - truth, axis=1).mean() < 0.01 * np.ptp(truth, axis=0).max()

    # rig: the description says up = "Y"; the head is a geodesic ball around the nose.
    r = dmorph("rig", "--spec", d / "rig.toml", "--out", tmp_path / "chimera.blend", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["camera"] and report["frames"] == [1, 10]

    # render the merged frame from the side, filling 0.8 of the frame.
    r = dmorph("render", tmp_path / "chimera.blend", "--out", tmp_path / "side", "--view",
               "side", "--fill", "0.8", "--frames", "10", "--size", f"{SIZE[0]}x{SIZE[1]}",
               "--transparent")
    assert r.returncode == 0, r.stderr
    height, width, mask = _silhouette(tmp_path / "side" / "frame_0010.png")
    # Upright: a flank, wider than tall, its height the binding side at 0.8 ...
    assert height == pytest.approx(0.8, abs=0.05)
    assert width * SIZE[0] > height * SIZE[1]
    # ... standing on legs: the bottom rows of the silhouette are in separate
    # pieces (feet), the middle rows (the trunk) are not.
    bottom = mask[-max(2, len(mask) // 20):]
    assert min(_runs(row) for row in bottom) >= 2
    assert _runs(mask[len(mask) // 2]) <= 2

    # The same rig built from the files as they are (no up): lying on its tail,
    # the side view is taller than wide. The orientation is what made it stand.
    spec = (d / "rig.toml").read_text().replace('up = "Y"\n', "")
    (d / "rig_as_is.toml").write_text(spec)
    r = dmorph("rig", "--spec", d / "rig_as_is.toml", "--out", tmp_path / "as_is.blend")
    assert r.returncode == 0, r.stderr
    r = dmorph("render", tmp_path / "as_is.blend", "--out", tmp_path / "as_is", "--view", "side",
               "--fill", "0.8", "--frames", "10", "--size", f"{SIZE[0]}x{SIZE[1]}",
               "--transparent")
    assert r.returncode == 0, r.stderr
    height, width, _ = _silhouette(tmp_path / "as_is" / "frame_0010.png")
    assert width * SIZE[0] < height * SIZE[1]


def test_the_parts_preview_of_the_description(files, tmp_path):
    """dmorph parts: the head ball, the neck ramp and the rest, coloured, from the side."""
    d = files
    r = dmorph("parts", d / "rig.toml", "--out", tmp_path / "parts.png", "--view", "side",
               "--size", "320x200", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert sorted(p["group"] or p["name"] for p in report["parts"]) == ["part.head", "rest"]
    assert [c["group"] for c in report["conjunctions"]] == ["blend.neck"]
    image = read_png(tmp_path / "parts.png")
    assert image.shape[:2] == (200, 320)


@pytest.mark.parametrize("line, message", [('up = "W"', "up/forward: axis 'W'"),
                                           ("up = 3", "up must be an axis name"),
                                           ('up = "Y"\nforward = "-Y"', "lie on one axis")])
def test_a_wrong_up_in_the_description_is_refused_naming_it(files, tmp_path, line, message):
    spec = (files / "rig.toml").read_text().replace('up = "Y"', line)
    (files / "bad_up.toml").write_text(spec)
    r = dmorph("rig", "--spec", files / "bad_up.toml", "--out", tmp_path / "x.blend")
    assert r.returncode == 2 and message in r.stderr and "bad_up.toml" in r.stderr, r.stderr
    assert not (tmp_path / "x.blend").exists()


def test_rig_and_parts_hide_blenders_console_lines_unless_verbose(files, tmp_path):
    """Blender's own lines ('Info: Saved as ...') stay off a verb's stderr."""
    spec = files / "rig.toml"
    if not (files / "horse_unified.obj").exists():   # made by the first test when it ran
        r = dmorph("correspond", files / "cat.obj", files / "horse.off", "--markers",
                   files / "cat_horse.txt", "--out", files / "horse_unified.obj", "--up", "Y")
        assert r.returncode == 0, r.stderr
    r = dmorph("rig", "--spec", spec, "--out", tmp_path / "a.blend")
    assert r.returncode == 0 and "Info: Saved" not in r.stderr, r.stderr
    r = dmorph("rig", "--spec", spec, "--out", tmp_path / "b.blend", "--verbose")
    assert r.returncode == 0 and "Info: Saved" in r.stderr, r.stderr
    r = dmorph("parts", spec, "--out", tmp_path / "p.png", "--size", "64x48")
    assert r.returncode == 0 and "Saved" not in r.stderr, r.stderr
