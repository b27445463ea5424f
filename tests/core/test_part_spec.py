# SPDX-License-Identifier: GPL-3.0-or-later
"""Parts described by the template's geometry (core.part_spec), on made creatures."""

import numpy as np
import pytest

from deformation_morph.core import part_spec, regions
from deformation_morph.core.mesh import bounding_box_diagonal
from deformation_morph.core.primitives import CAT, creature, uv_sphere


@pytest.fixture(scope="module")
def cat():
    V, F = creature(CAT, resolution=1)
    markers = {"marker.nose": int(np.argmax(V[:, 0])), "marker.tail": int(np.argmin(V[:, 0])),
               "marker.top": int(np.argmax(V[:, 2]))}
    return V, F, markers


def groups(cat, where="rig.toml", **descriptions):
    V, F, markers = cat
    return part_spec.evaluate_groups(descriptions, V, F, markers, where)


def test_ball_around_markers_is_the_geodesic_ball_and_several_centres_their_union(cat):
    V, F, markers = cat
    diagonal = bounding_box_diagonal(V)
    w = groups(cat, head={"around": ["marker.nose"], "radius": 0.2})["head"]
    d = regions.geodesic_distance(V, F, [markers["marker.nose"]])
    assert set(np.unique(w)) == {0.0, 1.0}
    assert np.array_equal(w > 0, d <= 0.2 * diagonal)
    assert 20 < w.sum() < 0.5 * len(V)
    both = groups(cat, ends={"around": ["marker.nose", markers["marker.tail"]], "radius": 0.1},
                  nose={"around": "marker.nose", "radius": 0.1},
                  tail={"around": markers["marker.tail"], "radius": 0.1})
    assert np.array_equal(both["ends"] > 0, (both["nose"] > 0) | (both["tail"] > 0))
    assert both["nose"].sum() > 0 and both["tail"].sum() > 0


def test_plane_keeps_the_side_holding_the_marker():
    V, F = uv_sphere(24, 12)
    # Three vertices of the ring nearest z = 0.5; keep the north pole's side.
    ring = np.flatnonzero(np.isclose(V[:, 2], V[np.argmin(np.abs(V[:, 2] - 0.5)), 2]))
    a, b, c = ring[0], ring[len(ring) // 3], ring[2 * len(ring) // 3]
    north, south = int(np.argmax(V[:, 2])), int(np.argmin(V[:, 2]))
    found = part_spec.evaluate_groups(
        {"cap": {"plane": [int(a), int(b), int(c)], "keep": "marker.n"},
         "rest_of": {"plane": [int(a), int(b), int(c)], "keep": south}},
        V, F, {"marker.n": north})
    cap, other = found["cap"] > 0, found["rest_of"] > 0
    assert np.array_equal(cap, V[:, 2] >= V[a, 2] - 1e-9)
    assert cap[north] and not cap[south] and other[south]
    assert np.array_equal(cap & other, np.isclose(V[:, 2], V[a, 2]))  # the plane's own ring


def test_slab_piece_holding_a_foot_is_that_leg_alone(cat):
    V, F, _ = cat
    low = V[:, 2] <= 0.2 * V[:, 2].max()
    foot = int(np.flatnonzero(low & (V[:, 0] > 0) & (V[:, 1] > 0))[0])
    found = groups(cat, legs={"axis": "Z", "from": 0.0, "to": 0.2},
                   leg={"axis": "z", "to": 0.2, "holding": foot})
    legs, leg = found["legs"] > 0, found["leg"] > 0
    assert np.array_equal(legs, low)
    assert leg[foot] and leg.sum() < 0.4 * legs.sum()
    assert (V[leg, 0] > 0).all() and (V[leg, 1] > 0).all()     # the front-left leg only
    assert (leg <= legs).all()


def test_union_and_difference_of_named_groups_and_descriptions(cat):
    found = groups(cat, head={"around": ["marker.nose"], "radius": 0.2},
                   tail={"around": ["marker.tail"], "radius": 0.15},
                   ends={"union": ["head", {"around": ["marker.tail"], "radius": 0.15}]},
                   body={"difference": [list(range(len(cat[0]))), "head", "tail"]})
    head, tail = found["head"] > 0, found["tail"] > 0
    assert np.array_equal(found["ends"] > 0, head | tail)
    assert np.array_equal(found["body"] > 0, ~(head | tail))


@pytest.mark.parametrize("descriptions, message", [
    ({"a": {"around": ["marker.ear"], "radius": 0.2}}, "group 'a': around: unknown marker "
                                                       "'marker.ear'"),
    ({"a": {"around": ["marker.nose"], "radius": 0.0}}, "group 'a': radius must be above 0"),
    ({"a": {"around": ["marker.nose"], "radius": float("nan")}}, "radius must be a finite"),
    ({"a": {"around": ["marker.nose"]}}, "around needs a radius"),
    ({"a": {"around": [True], "radius": 0.1}}, "neither a vertex index nor a marker"),
    ({"a": {"around": [10 ** 6], "radius": 0.1}}, "vertex 1000000 is outside 0..777"),
    ({"a": {"plane": [0, 0, 1], "keep": 5}}, "collinear"),
    ({"a": {"plane": [0, 1], "keep": 5}}, "plane must name three"),
    ({"a": {"plane": [0, 1, 2]}}, "plane needs keep"),
    ({"a": {"axis": "X", "from": 0.9, "to": 0.1}}, "0 <= from <= to <= 1"),
    ({"a": {"axis": "W"}}, "axis must be X, Y or Z"),
    ({"a": {"axis": "X", "from": 0.0, "to": 0.1, "holding": "marker.nose"}},
     "is outside the slab"),
    ({"a": {"union": ["b"]}, "b": {"difference": ["a"]}}, "refers back to itself: 'a' -> 'b' "
                                                           "-> 'a'"),
    ({"a": {"union": ["nowhere"]}}, "no group called 'nowhere'"),
    ({"a": {"union": ["rest"]}}, "cannot be used in a description"),
    ({"rest": [1, 2]}, "'rest' is the implicit part"),
    ({"a": {"difference": [[1, 2], [1, 2, 3]]}}, "group 'a': selects no vertex"),
    ({"a": {"union": []}}, "union must be a non-empty list"),
    ({"a": {"around": ["marker.nose"], "radius": 0.1, "size": 2}}, "unknown key(s) ['size']"),
    ({"a": {"around": ["marker.nose"], "axis": "X"}}, "needs exactly one of"),
    ({"a": "head"}, "must be a list of vertex indices or a table"),
    ({"a": {"indices": [1.5]}}, "indices must be a list of whole numbers"),
])
def test_malformed_descriptions_name_the_file_the_group_and_the_problem(cat, descriptions,
                                                                         message):
    with pytest.raises(part_spec.PartSpecError) as error:
        groups(cat, **descriptions)
    assert str(error.value).startswith("rig.toml: ") and message in str(error.value), error.value


def test_template_markers_from_a_pair_file_take_their_names_from_the_comments(tmp_path):
    path = tmp_path / "m.txt"
    path.write_text("# marker pairs\n12 40  # marker.nose\n7 8  # tail\n3 9\n")
    assert part_spec.read_template_markers(path) == {"marker.nose": 12, "marker.tail": 7,
                                                     "marker.003": 3}
