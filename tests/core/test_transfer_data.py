# SPDX-License-Identifier: GPL-3.0-or-later
"""Deformation transfer against Sumner's own results (skipped without the shared data).

Sumner's camel-NN and lion-NN are his transfers of horse-NN and cat-NN. Each
pose is transferred here with the shared markers (horse -> camel: the 124
pairs; cat -> lion: the 55), and held to the mean distance of every target
vertex to its place in Sumner's pose, after removing a pure translation, as
a share of the target's bounding-box diagonal: under 1 %, and at most half
of what the nearest-point displacement copy gives.

Poses 01 were used to choose the wrap's options (``transfer_wrap_options``);
poses 02 only check them. ``benchmarks/bench_transfer.py`` prints the same
figures.
"""

import numpy as np
import pytest

from deformation_morph.core.correspond import read_markers
from deformation_morph.core.mesh import bounding_box_diagonal
from deformation_morph.core.meshfile import read_mesh
from deformation_morph.core.transfer import TransferSetup
from dmtest import shared_data

CASES = {"camel": ("horse", "horse_camel_markers.txt"), "lion": ("cat", "cat_lion_markers.txt")}
_SETUPS, _FIGURES = {}, {}


def load(*parts):
    mesh = read_mesh(shared_data("sumner_deftransfer", *parts))
    return mesh.V, mesh.triangles()[0]


def setup_for(target):
    if target not in _SETUPS:
        source, marker_file = CASES[target]
        Vs, Fs = load(source, f"{source}-reference.obj")
        Vt, Ft = load(target, f"{target}-reference.obj")
        markers = read_markers(shared_data("sumner_deftransfer", "markers", marker_file))
        _SETUPS[target] = TransferSetup.build(Vs, Fs, Vt, Ft, markers, source_name=source,
                                              target_name=target)
    return _SETUPS[target]


def mean_distance(X, truth, diag):
    d = X - truth
    return float(np.linalg.norm(d - d.mean(axis=0), axis=1).mean() / diag)


def figures(target, k):
    """(ours, displacement copy) for pose k: mean distances to Sumner's pose."""
    if (target, k) not in _FIGURES:
        setup = setup_for(target)
        source = CASES[target][0]
        pose = load(source, f"{source}-{k:02d}.obj")[0]
        truth = load(target, f"{target}-{k:02d}.obj")[0]
        diag = bounding_box_diagonal(setup.V_target)
        _FIGURES[target, k] = (mean_distance(setup.transfer(pose), truth, diag),
                               mean_distance(setup.displacement_copy(pose), truth, diag))
    return _FIGURES[target, k]


def camel_misses(what, figure):
    return pytest.mark.xfail(strict=True, reason=(
        f"{what}: measured {figure}; the camel's residual is where our wrap and Sumner's "
        "put the joints (fetlocks, hips, neck base); with these markers no wrap option tried "
        "reaches it (benchmarks/README.md)"))


UNDER_1 = "under 1% of the diagonal"
HALF_COPY = "at most half of the displacement copy"
WITHIN = [
    pytest.param("camel", 1, marks=camel_misses(UNDER_1, "0.0137 of the diagonal")),
    pytest.param("camel", 2, marks=camel_misses(UNDER_1, "0.0161 of the diagonal")),
    ("lion", 1), ("lion", 2),                                                  # 0.0063, 0.0060
]
HALF = [
    pytest.param("camel", 1, marks=camel_misses(HALF_COPY, "0.0137 against 0.0249 (0.55 of it)")),
    pytest.param("camel", 2, marks=camel_misses(HALF_COPY, "0.0161 against 0.0203 (0.79 of it)")),
    ("lion", 1), ("lion", 2),                                  # 0.0063 / 0.0202, 0.0060 / 0.0140
]


@pytest.mark.parametrize("target, k", WITHIN)
def test_within_one_percent_of_sumners_transfer(target, k):
    ours, _ = figures(target, k)
    assert ours < 0.01, ours


@pytest.mark.parametrize("target, k", HALF)
def test_at_most_half_of_the_displacement_copy(target, k):
    ours, copy = figures(target, k)
    assert ours <= 0.5 * copy, (ours, copy)


@pytest.mark.parametrize("target, k", [("camel", 1), ("camel", 2), ("lion", 1), ("lion", 2)])
def test_closer_than_the_displacement_copy(target, k):
    """What holds on every pose, the camel's too."""
    ours, copy = figures(target, k)
    assert ours < 0.85 * copy, (ours, copy)                  # camel 0.55 and 0.79 of it


def test_the_camel_in_many_pieces_of_trouble_transfers_every_horse_pose():
    """The camel has duplicated triangles, non-manifold edges and holes; the
    horse poses without a Sumner camel (03-05) are transferred too: all
    finite, the rest pose gives the camel back, no triangle left unpaired
    beyond a few per thousand."""
    setup = setup_for("camel")
    poses = np.stack([load("horse", f"horse-{k:02d}.obj")[0] for k in (3, 4, 5)])
    X = setup.transfer(poses)
    assert X.shape == (3, setup.n_target, 3) and np.isfinite(X).all()
    rest = setup.transfer(setup.V_source)
    assert np.abs(rest - setup.V_target).max() < 1e-9
    assert setup.report["unpaired_share"] < 0.01
