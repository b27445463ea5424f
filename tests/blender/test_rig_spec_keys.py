# SPDX-License-Identifier: GPL-3.0-or-later
"""Every panel setting set from the rig description, parts described by markers,
and merges at the body's size: ``dmorph rig`` run as a user runs it, the
.blend read back."""

import json

import bpy
import numpy as np
import pytest

from deformation_morph.bridge import compat
from deformation_morph.bridge.mesh import evaluated_vertices
from deformation_morph.bridge.vertex_groups import read_weights
from deformation_morph.core import meshfile, part_spec
from deformation_morph.core.mesh import bounding_box_diagonal
from deformation_morph.core.primitives import CAT, creature
from dmtest import dmorph


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    d = tmp_path_factory.mktemp("spec")
    V, F = creature(CAT, resolution=1)
    meshfile.write_mesh(d / "cat.obj", V, F)
    meshfile.write_mesh(d / "big.obj", 2.0 * V + [0.5, 0.0, 0.2], F)
    nose, tail = int(np.argmax(V[:, 0])), int(np.argmin(V[:, 0]))
    (d / "m.txt").write_text(f"{nose} {nose}  # marker.nose\n{tail} {tail}  # marker.tail\n")
    return d, V, F, {"marker.nose": nose, "marker.tail": tail}


GROUPS = {"part.head": {"around": ["marker.nose"], "radius": 0.12},
          "blend.neck": {"difference": [{"around": ["marker.nose"], "radius": 0.22},
                                        "part.head"]},
          "part.tail": {"around": ["marker.tail"], "radius": 0.1}}


def spec(made, **changes):
    d = made[0]
    base = {"template": "cat.obj", "markers": "m.txt", "models": {"Big": "big.obj"},
            "groups": GROUPS,
            "sliders": [{"name": "Head", "kind": "merge",
                         "merge": {"part.head": "Big", "rest": "template"},
                         "keyframes": [[1, 0.0], [10, 1.0]]}]}
    for key, value in changes.items():
        if key.startswith("slider_"):
            base["sliders"][0][key[len("slider_"):]] = value
        else:
            base[key] = value
    path = d / "rig.json"
    path.write_text(json.dumps(base))
    return path


def build(made, tmp_path, **changes):
    out = tmp_path / "rig.blend"
    r = dmorph("rig", "--spec", spec(made, **changes), "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    bpy.ops.wm.open_mainfile(filepath=str(out))
    return bpy.data.objects["cat"], json.loads(r.stdout)


def key_interpolations(ob, prop):
    return {p.interpolation for fc in compat.action_fcurves(ob) if fc.data_path == f'["{prop}"]'
            for p in fc.keyframe_points}


# Each key with a value other than its default, and where the saved file holds it.
SETTINGS = [
    ({"method": "smooth"}, lambda ob, s: ob.dmorph.method == 'SMOOTH'),
    ({"method": "smooth", "smoothness": 2.5}, lambda ob, s: ob.dmorph.w_s == 2.5),
    ({"geodesics": "heat"}, lambda ob, s: ob.dmorph.geodesic == 'HEAT'),
    ({"slider_merge_blend": "polar"}, lambda ob, s: s.merge_mode == 'POLAR'),
    ({"slider_part_stiffness": 3.0}, lambda ob, s: s.merge_stiffness == 3.0),
    ({"slider_keep_sizes": True}, lambda ob, s: s.merge_keep_sizes),
    ({"slider_refine": {"moving": "part.tail", "obstacle": "part.head", "epsilon": 0.01,
                        "smooth_warp": 2.0, "damping": 0.5, "iterations": 7},
      "slider_samples": 3},
     lambda ob, s: (s.refine, s.refine_moving, s.refine_obstacle, s.refine_iterations)
     == (True, "part.tail", "part.head", 7) and np.allclose(
         [s.refine_epsilon, s.refine_w_s, s.refine_w_d], [0.01, 2.0, 0.5])),
    ({"interpolation": "linear"},
     lambda ob, s: key_interpolations(ob, s.prop_name) == {'LINEAR'}),
    ({"interpolation": "linear", "slider_interpolation": "bezier"},
     lambda ob, s: key_interpolations(ob, s.prop_name) == {'BEZIER'}),
]


@pytest.mark.parametrize("changes, holds", SETTINGS, ids=[",".join(c) for c, _ in SETTINGS])
def test_the_built_blend_carries_the_setting(made, tmp_path, changes, holds):
    ob, _ = build(made, tmp_path, **changes)
    assert holds(ob, ob.dmorph.sliders["Head"])


def test_defaults_are_explicit_bezier_keys_and_the_panels_defaults(made, tmp_path):
    ob, _ = build(made, tmp_path)
    s = ob.dmorph.sliders["Head"]
    assert key_interpolations(ob, s.prop_name) == {'BEZIER'}
    assert (ob.dmorph.method, ob.dmorph.geodesic, s.merge_mode, s.refine,
            s.merge_keep_sizes) == ('NORMAL', 'DIJKSTRA', 'LINEAR', False, False)


@pytest.mark.parametrize("changes, message", [
    ({"method": "fast"}, "method 'fast' is not one of normal, smooth"),
    ({"smoothness": 0}, "smoothness 0: must be >= 1e-06"),
    ({"geodesics": "euclid"}, "geodesics 'euclid' is not one of"),
    ({"interpolation": "cubic"}, "interpolation 'cubic' is not one of bezier, linear"),
    ({"slider_interpolation": 1}, "interpolation 1 is not one of"),
    ({"slider_merge_blend": "slerp"}, "merge_blend 'slerp' is not one of linear, polar"),
    ({"slider_part_stiffness": "stiff"}, "part_stiffness must be a number"),
    ({"slider_keep_sizes": "yes"}, "keep_sizes must be true or false"),
    ({"slider_refine": {"moving": "part.tail"}}, "refine needs obstacle"),
    ({"slider_refine": {"moving": "part.tail", "obstacle": "part.head", "iterations": 0}},
     "refine iterations 0: must be >= 1"),
    ({"slider_refine": {"moving": "part.tail", "obstacle": "part.head", "epsilon": -0.1}},
     "refine epsilon -0.1: must be >= 0"),
    ({"slider_refine": {"moving": "part.tail", "obstacle": "part.head", "damping": 0}},
     "refine damping 0: must be >= 1e-06"),
    ({"slider_refine": {"moving": "part.tail", "obstacle": "part.head",
                        "smooth_warp": "much"}}, "refine smooth_warp must be a number"),
    ({"slider_keep_sizes": True, "slider_kind": "morph", "slider_model": "Big"},
     "keep_sizes only apply to a merge slider"),
    ({"markers": {"marker.nose": 1.5}}, "marker 'marker.nose'"),
    ({"slider_refine": {"moving": "part.tail", "obstacle": "part.head", "speed": 1}},
     "refine: unknown key(s) ['speed']"),
    ({"slider_refine": {"moving": "part.ear", "obstacle": "part.head"}},
     "uses the vertex group 'part.ear', which [groups] does not define"),
    ({"markers": "gone.txt"}, "markers: "),
    ({"markers": {"marker.nose": 10 ** 6}}, "marker 'marker.nose' is vertex 1000000"),
    ({"groups": {"part.head": {"around": ["marker.ear"], "radius": 0.1}}},
     "group 'part.head': around: unknown marker 'marker.ear'"),
    ({"groups": {"part.head": {"plane": ["marker.nose", "marker.nose", "marker.tail"],
                               "keep": 0}}}, "collinear"),
])
def test_a_wrong_value_is_exit_2_naming_the_key(made, tmp_path, changes, message):
    out = tmp_path / "bad.blend"
    r = dmorph("rig", "--spec", spec(made, **changes), "--out", out)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not out.exists()


@pytest.mark.parametrize("keep", [False, True])
def test_a_merged_head_from_a_creature_twice_the_size_is_the_body_size_unless_kept(
        made, tmp_path, keep):
    _, V, F, markers = made
    ob, report = build(made, tmp_path, slider_keep_sizes=keep)
    head = part_spec.evaluate_groups(GROUPS, V, F, markers)["part.head"] > 0
    assert {g.name for g in ob.vertex_groups} == set(GROUPS)
    assert np.array_equal(read_weights(ob, "part.head") > 0, head)
    X = evaluated_vertices(ob, 10)
    ratio = bounding_box_diagonal(X[head]) / bounding_box_diagonal(V[head])
    assert abs(ratio - (2.0 if keep else 1.0)) < (0.2 if keep else 0.1), ratio


def test_a_blend_templates_marker_groups_name_its_points(made, tmp_path):
    d, V, F, markers = made
    from deformation_morph.bridge import markers as bm_markers
    from deformation_morph.bridge.mesh import new_mesh_object
    ob = new_mesh_object("Cat", V, F.tolist())
    bm_markers.add_marker(ob, "marker.snout", markers["marker.nose"])
    blend = tmp_path / "cat.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    path = tmp_path / "rig.json"
    path.write_text(json.dumps({
        "template": f"{blend}:Cat", "models": {"Big": str(d / "big.obj")},
        "groups": {"part.head": {"around": ["marker.snout"], "radius": 0.12}},
        "sliders": [{"name": "Head", "kind": "merge", "merge": {"part.head": "Big"}}]}))
    out = tmp_path / "rig.blend"
    r = dmorph("rig", "--spec", path, "--out", out)
    assert r.returncode == 0, r.stderr
    bpy.ops.wm.open_mainfile(filepath=str(out))
    expected = part_spec.evaluate_groups(GROUPS, V, F, markers)["part.head"] > 0
    assert np.array_equal(read_weights(bpy.data.objects["Cat"], "part.head") > 0, expected)
