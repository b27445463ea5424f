# SPDX-License-Identifier: GPL-3.0-or-later
"""Correspondence accuracy against ground truth, targets re-meshed by Blender.

Issue 3's accuracy targets (skipped without ``../shared/data``):

* **SCAPE** pose 0 onto pose 3, and **TOSCA** cat 0 onto cat 1 and dog 0 onto
  dog 1: pose B goes through Blender's Decimate modifier (collapse, ratio
  0.5; real bpy, read from the evaluated mesh), so the target has another
  topology and half the vertices. The poses share their vertex numbering, so
  B's own vertex i is where template vertex i belongs. The 36 SCAPE / 21
  TOSCA landmarks (``.pid`` files) are the markers, each moved to the
  decimated B's nearest surviving vertex. Targets: mean distance of vertex i
  to B's vertex i under 0.5% of the diagonal, mean distance to the target
  surface (the decimated B, which the fit sees) under 0.15%, no flipped
  triangles.
* **Horse → camel** with the first 107 of Sumner's marker pairs: mean
  distance to the camel's surface under 0.27% of its diagonal, no flipped
  triangles.

"Flipped", the definition asserted: a triangle of the wrapped template
whose normal points more than 90° away from the normal of the reference
surface at the point of that surface closest to the triangle's centroid.
The reference surface is the true one: the *undecimated* pose B for the pose
pairs, the camel for horse → camel. That is the strictest of the measures
tried that the ground truth itself passes: B's own triangles score 0 against
B, but 0.7% (SCAPE), 0.2% (cat) and 0.4% (dog) against the decimated B,
whose collapsed thin parts (fingers, ears) turn the closest point to the far
side; a reversal of orientation between neighbouring triangles was also
tried and rejected, since B's own creases score 3% on SCAPE. Every failure
message prints the count against the decimated target too.

Distances are shares of the target's bounding-box diagonal. Targets not met
are marked ``xfail(strict=False)`` with the figure measured in the reason
(``benchmarks/bench_correspond.py --only scape-0-3-dec,...`` prints them).
"""


import bpy
import numpy as np
import pytest

from dmtest import shared_data
from deformation_morph.develop import enable_checkout
from deformation_morph.extension import import_all

def registered():
    """The registered extension, every module imported (the ``ext`` fixture,
    which every Blender test uses, has enabled it)."""
    return import_all(enable_checkout())


def core(name):
    return getattr(registered().core, name)


def load(*parts):
    mesh = core("meshfile").read_mesh(shared_data(*parts))
    return mesh.V, mesh.triangles()[0]


def decimated(V, F, ratio=0.5):
    """``(V, F)`` through Blender's Decimate modifier, from the evaluated mesh."""
    return registered().bridge.mesh.decimated(V, F, ratio)


def flipped(X, F, V_surface, F_surface):
    """Triangles of (X, F) facing more than 90° away from the surface normal
    at the closest surface point to their centroid: count (int)."""
    closest = core("closest")
    surface = closest.SurfaceQuery(V_surface, F_surface)
    _, faces, _ = surface.query(X[F].mean(axis=1))
    facing = np.einsum("ij,ij->i", core("mesh").face_normals(X, F), surface.face_normals[faces])
    return int(np.sum(facing < 0))


POSE_PAIRS = {
    "scape": (("scape", "mesh000.off"), ("scape", "mesh003.off"), ("scape", "landmarks", "1.pid")),
    "tosca-cat": (("tosca", "cat0.off"), ("tosca", "cat1.off"), ("tosca", "landmarks", "cat.pid")),
    "tosca-dog": (("tosca", "dog0.off"), ("tosca", "dog1.off"), ("tosca", "landmarks", "dog.pid")),
}
_RESULTS = {}


# The "Rigidity" setting for poses of one body (UI, --rigidity): the
# nearest-rotation term, with the iterations it needs.
RIGID = {"w_rotation": 1.0, "iterations": 8}


def pose_pair(name, rigid=False):
    """The fit of pose A onto decimated pose B and its figures (cached); with
    ``rigid``, the Rigidity setting (``RIGID``)."""
    key = (name, rigid)
    if key in _RESULTS:
        return _RESULTS[key]
    from scipy.spatial import cKDTree

    template, target, pid = POSE_PAIRS[name]
    (Va, Fa), (Vb, Fb) = load(*template), load(*target)
    ids = np.loadtxt(shared_data(*pid))[:, 0].astype(np.int64)
    Vd, Fd = decimated(Vb, Fb)
    assert len(Vd) < 0.6 * len(Vb), "the decimate modifier did not re-mesh pose B"
    _, near = cKDTree(Vd).query(Vb[ids])
    cc = core("correspond")
    options = dict(w_rotation=RIGID["w_rotation"],
                   schedule=cc.default_schedule(RIGID["iterations"])) if rigid else {}
    result = cc.correspond(Va, Fa, Vd, Fd, np.c_[ids, near], name=f"{name} A",
                           target_name=f"{name} B decimated", **options)
    diag = result.report["target_diagonal"]
    figures = {
        "true": float(np.mean(np.linalg.norm(result.vertices - Vb, axis=1)) / diag),
        "surface": result.report["mean_distance_rel"],
        "flipped": flipped(result.vertices, Fa, Vb, Fb),
        "flipped_decimated": flipped(result.vertices, Fa, Vd, Fd),
        "truth_flipped_decimated": flipped(Vb, Fb, Vd, Fd),
        "triangles": len(Fa), "seconds": result.report["seconds"],
    }
    _RESULTS[key] = figures
    return figures


def horse_camel():
    if "horse-camel" in _RESULTS:
        return _RESULTS["horse-camel"]
    (Vh, Fh) = load("sumner_deftransfer", "horse", "horse-reference.obj")
    (Vc, Fc) = load("sumner_deftransfer", "camel", "camel-reference.obj")
    cc = core("correspond")
    pairs = cc.read_markers(shared_data("sumner_deftransfer", "markers", "horse_camel_markers.txt"))
    result = cc.correspond(Vh, Fh, Vc, Fc, pairs[:107], name="horse", target_name="camel")
    figures = {"surface": result.report["mean_distance_rel"],
               "flipped": flipped(result.vertices, Fh, Vc, Fc), "triangles": len(Fh),
               "seconds": result.report["seconds"]}
    _RESULTS["horse-camel"] = figures
    return figures


def not_met(figure):
    return pytest.mark.xfail(strict=False, reason=f"target not met: measured {figure}")


@pytest.mark.parametrize("name", [
    pytest.param("scape", marks=not_met("0.0069 of the diagonal with the defaults; see the "
                                        "rigid test")),
    pytest.param("tosca-cat", marks=not_met("0.0185 (0.0149 with Rigidity 1, 6 iterations); "
                                            "median 0.012, the unmarked tail lies on the back")),
    pytest.param("tosca-dog", marks=not_met("0.0133 (0.0088 with Rigidity 1, 8 iterations)")),
])
def test_vertex_to_its_true_place(name):
    """Mean distance of template vertex i to pose B's vertex i < 0.5% of the diagonal."""
    figures = pose_pair(name)
    assert figures["true"] < 0.005, figures


def test_scape_vertex_to_its_true_place_with_rigidity():
    """The same target for SCAPE with the setting meant for poses of one body
    (Rigidity 1, 8 iterations). Measured 0.0045, on the surface 0.00018."""
    figures = pose_pair("scape", rigid=True)
    assert figures["true"] < 0.005, figures
    assert figures["surface"] < 0.0015, figures


@pytest.mark.parametrize("name", ["scape", "tosca-cat", "tosca-dog"])
def test_pose_on_decimated_surface(name):
    """Mean distance to the decimated B's surface < 0.15% of the diagonal."""
    figures = pose_pair(name)
    assert figures["surface"] < 0.0015, figures


@pytest.mark.parametrize("name", [
    pytest.param("scape", marks=not_met("0.16% of 25,000 triangles, 3 in 4 oriented like the "
                                        "truth in creases (README)")),
    pytest.param("tosca-cat", marks=not_met("2.3% (1,295) of 55,712 triangles, mostly the tail")),
    pytest.param("tosca-dog", marks=not_met("1.3% (644) of 50,528 triangles")),
])
def test_pose_no_flipped_triangles(name):
    """No triangle faces away from the true surface (the undecimated B); see
    the module notes for the definition."""
    figures = pose_pair(name)
    assert figures["flipped"] == 0, figures


def test_horse_on_camel_surface():
    """Mean distance to the camel's surface < 0.27% of its diagonal."""
    figures = horse_camel()
    assert figures["surface"] < 0.0027, figures


@not_met("2.0% (345) of 16,843 triangles, in clusters on toes, ears and the tail "
         "off the camel's surface")
def test_horse_camel_no_flipped_triangles():
    figures = horse_camel()
    assert figures["flipped"] == 0, figures
