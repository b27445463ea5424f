# SPDX-License-Identifier: GPL-3.0-or-later
"""Speed and accuracy of the correspondence step (eq. 9, ``core.correspond``).

Each case wraps a template onto a target with markers, once with the
defaults and once as the paper has it (its weights, valid pairs within 90°,
template-to-target closest points only; solved the same way, reusing
factors), and prints:

* seconds (best of ``--repeats``), solves and factorisations, and beside
  them one bare factorisation of the same system matrix, so the run time
  reads as "so many factorisations' worth";
* accuracy where it is known: the **true** error (mean and 90th percentile
  of the distance of every vertex to where it truly belongs, as a share of
  the target's bounding-box diagonal) for targets that share the template's
  vertex numbering, or the error at **held-out** marker pairs that the fit
  never saw;
* fit figures of the report: mean and largest distance to the target,
  coverage (largest distance of a target vertex to the wrapped template),
  marker residual and folded triangles.

Cases: made creatures (cat template onto a 1:4 re-tessellated, moved dog;
true answer known by construction) at three resolutions, always; then, when
``../shared/data`` is present (research data, not redistributable), horse →
camel (107 markers fitted, the 17 extra pairs of the 124-pair list held
out), cat → lion (every 5th of 55 pairs held out), the low-poly cat → dog
(every 5th of 41 pairs held out), SCAPE pose 0 → 3 and
FAUST person 0 → person 2 (shared numbering: true error), TOSCA cat 0 → 1.

    .venv/5.0/bin/python benchmarks/bench_correspond.py [--repeats 1] [--only NAME,...] [--json FILE]
"""

import argparse
import json
import os
import pathlib
import sys
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parent.parent
DATA = pathlib.Path(os.environ.get("DMORPH_SHARED_DATA", REPO.parent / "shared" / "data"))


def farthest_points(V, k):
    """k well-spread vertex indices (farthest-point sampling from the +x extreme)."""
    picked = [int(np.argmax(V[:, 0]))]
    d = np.linalg.norm(V - V[picked[0]], axis=1)
    for _ in range(k - 1):
        picked.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(V - V[picked[-1]], axis=1))
    return np.array(picked)


def load(*parts):
    from deformation_morph.core.meshfile import read_mesh

    mesh = read_mesh(DATA.joinpath(*parts))
    return mesh.V, mesh.triangles()[0]


def landmarks(*parts):
    """TOSCA/SCAPE ``.pid`` files: the vertex index is the first column (0-based)."""
    return np.loadtxt(DATA.joinpath(*parts))[:, 0].astype(np.int64)


def made_case(resolution):
    from deformation_morph.core.correspond import apply_similarity
    from deformation_morph.core.primitives import CAT, DOG, creature, subdivide

    Vc, Fc = creature(CAT, resolution=resolution)
    Vd, Fd = creature(DOG, resolution=resolution)
    Vt, Ft = subdivide(Vd, Fd, 1, method="midpoint")
    a = 0.8
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    Vt = apply_similarity(Vt, (1.7, R, np.array([3.0, -1.0, 2.0])))
    picked = farthest_points(Vc, 30)
    return dict(template=(Vc, Fc), target=(Vt, Ft), markers=np.c_[picked, picked],
                truth=Vt[:len(Vd)], held=None)


def case_horse_camel():
    from deformation_morph.core.correspond import read_markers

    M = read_markers(DATA / "sumner_deftransfer/markers/horse_camel_markers.txt")
    return dict(template=load("sumner_deftransfer/horse/horse-reference.obj"),
                target=load("sumner_deftransfer/camel/camel-reference.obj"),
                markers=M[:107], held=M[107:], truth=None)


def case_cat_lion():
    from deformation_morph.core.correspond import read_markers

    M = read_markers(DATA / "sumner_deftransfer/markers/cat_lion_markers.txt")
    held = np.arange(len(M)) % 5 == 4
    return dict(template=load("sumner_deftransfer/cat/cat-reference.obj"),
                target=load("sumner_deftransfer/lion/lion-reference.obj"),
                markers=M[~held], held=M[held], truth=None)


def case_lowpoly():
    from deformation_morph.core.correspond import read_markers

    M = read_markers(DATA / "lowpoly_cat_dog/markers-cat-dog.yml")
    held = np.arange(len(M)) % 5 == 4
    return dict(template=load("lowpoly_cat_dog/cat/cat_reference.obj"),
                target=load("lowpoly_cat_dog/dog/dog_reference.obj"),
                markers=M[~held], held=M[held], truth=None)


def case_same_numbering(template, target, marker_ids):
    A, B = load(*template), load(*target)
    return dict(template=A, target=B, markers=np.c_[marker_ids, marker_ids], held=None,
                truth=B[0])


CASES = {
    "made-r1": lambda: made_case(1),
    "made-r2": lambda: made_case(2),
    "made-r3": lambda: made_case(3),
    "horse-camel": case_horse_camel,
    "cat-lion": case_cat_lion,
    "lowpoly-cat-dog": case_lowpoly,
    "scape-0-3": lambda: case_same_numbering(
        ("scape", "mesh000.off"), ("scape", "mesh003.off"), landmarks("scape", "landmarks", "1.pid")),
    "faust-0-24": lambda: case_same_numbering(
        ("faust", "tr_reg_000.off"), ("faust", "tr_reg_024.off"),
        farthest_points(load("faust", "tr_reg_000.off")[0], 40)),
    "tosca-cat-0-1": lambda: case_same_numbering(
        ("tosca", "cat0.off"), ("tosca", "cat1.off"), landmarks("tosca", "landmarks", "cat.pid")),
}
NEEDS_DATA = {"horse-camel": "sumner_deftransfer", "cat-lion": "sumner_deftransfer",
              "lowpoly-cat-dog": "lowpoly_cat_dog",
              "scape-0-3": "scape", "faust-0-24": "faust", "tosca-cat-0-1": "tosca"}


def bare_factorisation(V, F, repeats):
    """Seconds of one factorisation of the correspondence matrix of (V, F),
    built the same way as in ``core.correspond`` (the level w_C = 1)."""
    import scipy.sparse as sp

    from deformation_morph.core import correspond as cc
    from deformation_morph.core.deformation import invert_frames, normal_frames
    from deformation_morph.core.mesh import face_adjacency
    from deformation_morph.core.solve import factorize

    n, m = len(V), len(F)
    G = cc._transform_operator(F, n, invert_frames(normal_frames(V, F)))
    K = sp.kron(cc._face_laplacian(face_adjacency(F), m), sp.identity(3))
    A = (G.T @ K @ G + 1e-3 * G.T @ G + sp.diags(np.r_[np.ones(n), np.zeros(m)])).tocsc()
    best = float("inf")
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        factorize(A)
        best = min(best, time.perf_counter() - t)
    return best, n + m


def measure(name, case, schedule_name, repeats):
    from deformation_morph.core import correspond as cc

    (Vs, Fs), (Vt, Ft) = case["template"], case["target"]
    if schedule_name == "paper":
        # The paper as written: its weights, the 90 degree test, one-way closest points.
        options = dict(schedule=cc.paper_schedule(), max_angle=90.0, reverse=0.0)
    else:
        options = {}
    best, result = float("inf"), None
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        result = cc.correspond(Vs, Fs, Vt, Ft, case["markers"], **options)
        best = min(best, time.perf_counter() - t)
    rep = result.report
    diag = rep["target_diagonal"]
    row = {"case": name, "schedule": schedule_name, "vertices": len(Vs), "target_vertices": len(Vt),
           "markers": len(case["markers"]), "seconds": best, "solves": rep["solves"],
           "factorisations": sum(e["solver"] == "factor" for e in result.log),
           "mean_distance": rep["mean_distance_rel"], "max_distance": rep["max_distance_rel"],
           "coverage_max": rep["coverage_max_rel"], "marker_mean": rep["marker_mean"] / diag,
           "flipped": rep["flipped"], "matched": rep["matched"]}
    if case["truth"] is not None:
        err = np.linalg.norm(result.vertices - case["truth"], axis=1) / diag
        row["true_mean"], row["true_p90"] = float(err.mean()), float(np.percentile(err, 90))
    if case["held"] is not None:
        err = np.linalg.norm(result.vertices[case["held"][:, 0]] - Vt[case["held"][:, 1]],
                             axis=1) / diag
        row["held_mean"], row["held_max"] = float(err.mean()), float(err.max())
    return row


def fmt(value, width=8, digits=4):
    if value is None:
        return "-".rjust(width)
    return f"{value:{width}.{digits}f}"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--only", help="comma-separated case names: " + ", ".join(CASES))
    parser.add_argument("--json", help="also write the rows as JSON to this file")
    args = parser.parse_args(argv)
    names = args.only.split(",") if args.only else list(CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        parser.error(f"unknown cases {unknown}; known: {', '.join(CASES)}")

    rows, skipped = [], []
    head = (f"{'case':15} {'sched':7} {'verts':>6} {'target':>6} {'mk':>4} {'sec':>6} "
            f"{'solv':>4} {'fac':>3} {'1 fac':>6} {'true':>8} {'true90':>8} {'held':>8} "
            f"{'dist':>8} {'distmax':>8} {'covmax':>8} {'marker':>8} {'folded':>7}")
    print(head)
    print("-" * len(head))
    for name in names:
        if name in NEEDS_DATA and not (DATA / NEEDS_DATA[name]).exists():
            skipped.append(name)
            continue
        case = CASES[name]()
        one_factor, unknowns = bare_factorisation(*case["template"], args.repeats)
        for schedule_name in ("default", "paper"):
            row = measure(name, case, schedule_name, args.repeats)
            row["one_factorisation"], row["unknowns"] = one_factor, unknowns
            rows.append(row)
            print(f"{name:15} {schedule_name:7} {row['vertices']:6d} {row['target_vertices']:6d} "
                  f"{row['markers']:4d} {row['seconds']:6.2f} {row['solves']:4d} "
                  f"{row['factorisations']:3d} {one_factor:6.2f} {fmt(row.get('true_mean'))} "
                  f"{fmt(row.get('true_p90'))} {fmt(row.get('held_mean'))} "
                  f"{fmt(row['mean_distance'])} {fmt(row['max_distance'])} "
                  f"{fmt(row['coverage_max'])} {fmt(row['marker_mean'])} "
                  f"{fmt(row['flipped'], 7, 4)}", flush=True)
    print()
    print("true: mean distance of every vertex to where it truly belongs; held: mean error at "
          "marker pairs the fit never saw; dist/distmax: template to target surface; covmax: "
          "target vertices to the wrapped template; marker: marker residual; all as shares of "
          "the target's bounding-box diagonal. folded: share of triangles facing away from "
          "the target. '1 fac': one bare factorisation of the system matrix, seconds.")
    if skipped:
        print(f"skipped (no shared data at {DATA}): {', '.join(skipped)}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
