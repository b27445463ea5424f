# SPDX-License-Identifier: GPL-3.0-or-later
"""The parts verb: a rig description's template rendered coloured by part."""

import colorsys
import json

import bpy
import numpy as np
import pytest

from deformation_morph.bridge.images import image_pixels
from deformation_morph.core import meshfile
from deformation_morph.core.primitives import CAT, creature
from dmtest import dmorph


@pytest.fixture(scope="module")
def described(tmp_path_factory):
    d = tmp_path_factory.mktemp("parts")
    V, F = creature(CAT, resolution=1)
    meshfile.write_mesh(d / "cat.obj", V, F)
    nose, tail = int(np.argmax(V[:, 0])), int(np.argmin(V[:, 0]))
    foot = int(np.flatnonzero((V[:, 2] < 0.05) & (V[:, 0] > 0) & (V[:, 1] > 0))[0])
    (d / "rig.toml").write_text(
        f'template = "cat.obj"\nmarkers = {{"marker.nose" = {nose}, "marker.tail" = {tail}, '
        f'"marker.foot" = {foot}}}\n'
        '[groups]\n'
        '"part.head" = {around = ["marker.nose"], radius = 0.12}\n'
        '"blend.neck" = {difference = [{around = ["marker.nose"], radius = 0.22}, '
        '"part.head"]}\n'
        '"part.tail" = {around = ["marker.tail"], radius = 0.15}\n'
        '"part.leg" = {axis = "Z", to = 0.25, holding = "marker.foot"}\n')
    return d


def hue_shares(path, colours):
    """Share of the picture's pixels near each colour's hue (saturated ones only)."""
    image = bpy.data.images.load(str(path))
    try:
        size = tuple(image.size)
        pixels = image_pixels(image)[..., :3].reshape(-1, 3)
    finally:
        bpy.data.images.remove(image)
    hsv = np.array([colorsys.rgb_to_hsv(*p) for p in pixels[::3]])
    saturated = hsv[:, 1] > 0.35
    shares = []
    for colour in colours:
        hue = colorsys.rgb_to_hsv(*(int(colour[k:k + 2], 16) / 255 for k in (1, 3, 5)))[0]
        near = np.abs((hsv[:, 0] - hue + 0.5) % 1.0 - 0.5) < 0.03
        shares.append(float((near & saturated).mean()))
    return size, shares


def test_parts_picture_shows_every_part_in_its_colour(described, tmp_path):
    out = tmp_path / "parts.png"
    r = dmorph("parts", described / "rig.toml", "--out", out, "--size", "320x240", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    names = [p["name"] for p in report["parts"]]
    assert names == ["head", "tail", "leg", "rest"]
    counts = {p["name"]: p["vertices"] for p in report["parts"]}
    assert report["conjunctions"][0]["group"] == "blend.neck"
    assert sum(counts.values()) + report["conjunctions"][0]["vertices"] == 778
    assert len({p["colour"] for p in report["parts"]}) == 4
    size, shares = hue_shares(out, [p["colour"] for p in report["parts"]])
    assert size == (320, 240)
    print(f"\nshare of the picture in each part's hue: {dict(zip(names, shares))}")
    assert all(share > 0.0004 for share in shares), shares  # the tail: ~0.1%
    assert shares[names.index("rest")] == max(shares)        # the body is the biggest part

    r = dmorph("parts", described / "rig.toml", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "part.head" in r.stdout and f"{counts['head']} vertices" in r.stdout


@pytest.mark.parametrize("text, message", [
    ('template = "cat.obj"\n[groups]\n"blend.x" = [1, 2]\n', "has no part.* group"),
    ('template = "cat.obj"\n[groups]\n"part.a" = {around = ["marker.x"], radius = 0.1}\n',
     "group 'part.a': around: unknown marker 'marker.x'"),
    ('[groups]\n"part.a" = [1]\n', "no template"),
])
def test_parts_bad_description_is_exit_2(described, tmp_path, text, message):
    spec = described / "bad.toml"
    spec.write_text(text)
    out = tmp_path / "p.png"
    r = dmorph("parts", spec, "--out", out)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not out.exists()
