# SPDX-License-Identifier: GPL-3.0-or-later
"""Correspondence accuracy on the shared research meshes (skipped without them).

Two kinds of truth:

* meshes that share the template's vertex numbering (SCAPE poses, FAUST
  people): every vertex has a known place on the target, and the fit is
  held to the mean distance from it;
* marker pairs the fit never saw (horse -> camel: the 17 pairs the 124-pair
  list adds to the 107 fitted; cat -> lion: every 5th of 55 pairs).

Bounds are about 1.3 times what the default schedule measures here
(``benchmarks/bench_correspond.py`` prints the figures).
"""

import numpy as np
import pytest

from deformation_morph.core.correspond import correspond, default_schedule, read_markers
from deformation_morph.core.meshfile import read_mesh
from dmtest import farthest_points, shared_data


def load(*parts):
    mesh = read_mesh(shared_data(*parts))
    return mesh.V, mesh.triangles()[0]


def held_out_error(result, V_target, pairs):
    diag = result.report["target_diagonal"]
    return np.linalg.norm(result.vertices[pairs[:, 0]] - V_target[pairs[:, 1]], axis=1) / diag


def test_horse_onto_camel():
    """Sumner's horse and camel: different topology, 8.4k vs 21.9k vertices."""
    (Vh, Fh), (Vc, Fc) = load("sumner_deftransfer", "horse", "horse-reference.obj"), \
        load("sumner_deftransfer", "camel", "camel-reference.obj")
    pairs = read_markers(shared_data("sumner_deftransfer", "markers", "horse_camel_markers.txt"))
    result = correspond(Vh, Fh, Vc, Fc, pairs[:107])
    rep = result.report
    assert rep["mean_distance_rel"] < 1e-3 and rep["coverage_max_rel"] < 0.02, rep   # 0.0005, 0.011
    assert rep["marker_max"] / rep["target_diagonal"] < 0.005, rep
    assert rep["flipped"] < 0.035, rep                                  # 0.021 (0.024 unrepaired)
    # Measured 0.034: these pairs (toes, ears) are where the shapes differ most.
    assert held_out_error(result, Vc, pairs[107:]).mean() < 0.045


def test_cat_onto_lion():
    (Va, Fa), (Vb, Fb) = load("sumner_deftransfer", "cat", "cat-reference.obj"), \
        load("sumner_deftransfer", "lion", "lion-reference.obj")
    pairs = read_markers(shared_data("sumner_deftransfer", "markers", "cat_lion_markers.txt"))
    held = np.arange(len(pairs)) % 5 == 4
    result = correspond(Va, Fa, Vb, Fb, pairs[~held])
    assert result.report["mean_distance_rel"] < 1e-3
    assert held_out_error(result, Vb, pairs[held]).mean() < 0.015                      # 0.0116


def test_faust_person_to_person():
    """Two people of FAUST share the vertex numbering: the true answer is known."""
    (Va, Fa), (Vb, Fb) = load("faust", "tr_reg_000.off"), load("faust", "tr_reg_024.off")
    picked = farthest_points(Va, 40)
    result = correspond(Va, Fa, Vb, Fb, np.c_[picked, picked])
    err = np.linalg.norm(result.vertices - Vb, axis=1) / result.report["target_diagonal"]
    assert err.mean() < 0.0065, err.mean()                                             # 0.0049
    # The plain markers-only solve is worse: the ICP levels earn their time.
    first = correspond(Va, Fa, Vb, Fb, np.c_[picked, picked],
                       schedule=default_schedule()[:1])
    err_first = np.linalg.norm(first.vertices - Vb, axis=1) / first.report["target_diagonal"]
    assert err.mean() < 0.8 * err_first.mean()


def test_scape_pose_to_pose_with_its_landmarks():
    (Va, Fa), (Vb, Fb) = load("scape", "mesh000.off"), load("scape", "mesh003.off")
    ids = np.loadtxt(shared_data("scape", "landmarks", "1.pid"))[:, 0].astype(np.int64)
    result = correspond(Va, Fa, Vb, Fb, np.c_[ids, ids])
    err = np.linalg.norm(result.vertices - Vb, axis=1) / result.report["target_diagonal"]
    assert err.mean() < 0.0095, err.mean()                                             # 0.0071
    assert result.report["mean_distance_rel"] < 1e-3


def test_lowpoly_cat_onto_dog():
    """The small real pair: quads and triangles, open borders, non-manifold edges."""
    from deformation_morph.core.correspond import apply_similarity, similarity_from_markers

    (Va, Fa), (Vb, Fb) = load("lowpoly_cat_dog", "cat", "cat_reference.obj"), \
        load("lowpoly_cat_dog", "dog", "dog_reference.obj")
    pairs = read_markers(shared_data("lowpoly_cat_dog", "markers-cat-dog.yml"))
    held = np.arange(len(pairs)) % 5 == 4
    result = correspond(Va, Fa, Vb, Fb, pairs[~held])
    assert result.report["mean_distance_rel"] < 0.004                                 # 0.0019
    err = held_out_error(result, Vb, pairs[held])
    # An edge here is about 4% of the diagonal; measured 0.034, against 0.047
    # for the markers' similarity alone.
    aligned = apply_similarity(Va, similarity_from_markers(Va[pairs[~held, 0]], Vb[pairs[~held, 1]]))
    baseline = np.linalg.norm(aligned[pairs[held, 0]] - Vb[pairs[held, 1]], axis=1) \
        / result.report["target_diagonal"]
    assert err.mean() < 0.045 and err.mean() < 0.85 * baseline.mean(), (err.mean(), baseline.mean())


def new_pleats(X, V_template, F):
    """Triangles the fit pleated (against their edge neighbours' mean normal)
    that are not pleated in the template."""
    from deformation_morph.core.correspond import pleated_triangles

    return int(np.sum(pleated_triangles(X, F) & ~pleated_triangles(V_template, F)))


def test_horse_onto_camel_makes_no_more_pleats_than_trimesh():
    """Issue 16: the default wrap leaves no more new pleats than trimesh's
    nricp_sumner while lying 5x closer to the camel (0.050 % against 0.27 %
    of the diagonal). Measured 1 against 1: the solve leaves 16, the
    untangle 9, the mending (a pleat's region re-solved for smoothness alone
    and set back towards the camel as far as it stays unpleated) 1; the
    other pairs of the benchmark: SCAPE 0 -> decimated 3 0 against 4, TOSCA
    dog 0 -> decimated 1 2 against 24."""
    trimesh_registration = pytest.importorskip("trimesh.registration")
    import trimesh

    (Vh, Fh), (Vc, Fc) = load("sumner_deftransfer", "horse", "horse-reference.obj"), \
        load("sumner_deftransfer", "camel", "camel-reference.obj")
    pairs = read_markers(shared_data("sumner_deftransfer", "markers", "horse_camel_markers.txt"))
    ours = correspond(Vh, Fh, Vc, Fc, pairs[:107]).vertices
    theirs = trimesh_registration.nricp_sumner(
        trimesh.Trimesh(Vh.copy(), Fh.copy(), process=False),
        trimesh.Trimesh(Vc.copy(), Fc.copy(), process=False),
        source_landmarks=pairs[:107, 0].copy(), target_positions=Vc[pairs[:107, 1]].copy())
    assert new_pleats(ours, Vh, Fh) <= new_pleats(np.asarray(theirs), Vh, Fh)

