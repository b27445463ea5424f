# SPDX-License-Identifier: GPL-3.0-or-later
"""Speed and accuracy of deformation transfer (``core.transfer``) beside the displacement copy.

For each case, in one process:

* set-up: the correspondence (the wrap of ``core.correspond`` and the
  triangle pairs) and the target's matrix and factor, timed apart;
* per pose: ``TransferSetup.transfer`` on all the case's poses in one call,
  and one pose alone, beside the nearest-point displacement copy of the same
  poses (``TransferSetup.displacement_copy``, the reference the method must
  beat), best of ``--repeats``;
* accuracy where the answer is known: mean distance of every target vertex
  to its place, after removing a pure translation, as a share of the
  target's bounding-box diagonal, ours and the copy's.

Cases:

* **made character**: the made humanoid (``core.humanoid``) at resolution 1.5
  (9,623 vertices) carries ``--keys`` shape keys (default 100: the frames of
  its walk animation, skinned); they are transferred onto the humanoid at
  resolution 2.15 (20,262 vertices, another tessellation, 16 pieces), whose
  own skinning by the same poses is the answer. Markers: 60 well-spread
  source vertices and their nearest target vertices. Run with the transfer's
  wrap (``transfer_wrap_options``) and with a fast one (one ICP iteration per
  level, no rigidity), to show what the set-up time buys.
* **Sumner's poses** when ``../shared/data`` is present (research data, not
  redistributable): horse-01..05 onto the camel (21,887 vertices; 124
  markers) and cat-01..05 onto the lion (55 markers); the answer is Sumner's
  own transfer for poses 01 and 02. Poses 01 chose the wrap's options, 02
  only check them.

It ends with the aims, each MET or MISSED: under 50 ms per pose on the camel
once set up, and 100 shape keys of a 20k-vertex character under 10 s all
told (set-up included; the keys alone are printed too).

    .venv/5.0/bin/python benchmarks/bench_transfer.py [--repeats 3] [--keys 100] [--no-data]
"""

import argparse
import os
import pathlib
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parent.parent
DATA = pathlib.Path(os.environ.get("DMORPH_SHARED_DATA", REPO.parent / "shared" / "data"))
from deformation_morph.core import humanoid
from deformation_morph.core.correspond import read_markers
from deformation_morph.core.mesh import bounding_box_diagonal, edges
from deformation_morph.core.meshfile import read_mesh
from deformation_morph.core.transfer import (TransferSetup, transfer_wrap_options,
                                             triangle_correspondence)
from scipy.spatial import cKDTree
from timing import best_of, fmt

def mean_distance(X, truth):
    """(k,) mean distance after removing each pose's mean offset, target units."""
    d = X - truth
    return np.linalg.norm(d - d.mean(axis=-2, keepdims=True), axis=-1).mean(axis=-1)


def run_case(label, Vs, Fs, Vt, Ft, markers, poses, truth, repeats, wrap_options):
    """Time one case; returns its figures as a dict."""
    t0 = time.perf_counter()
    corr = triangle_correspondence(Vs, Fs, Vt, Ft, markers, wrap_options=wrap_options)
    t_corr = time.perf_counter() - t0
    t0 = time.perf_counter()
    setup = TransferSetup(Vs, Fs, Vt, Ft, corr)
    t_factor = time.perf_counter() - t0
    t_all, X = best_of(lambda: setup.transfer(poses), repeats)
    t_one, _ = best_of(lambda: setup.transfer(poses[0]), repeats)
    t_copy, D = best_of(lambda: setup.displacement_copy(poses), repeats)
    k = len(poses)
    row = {"label": label, "n_source": len(Vs), "n_target": len(Vt), "poses": k,
           "correspondence": t_corr, "factor": t_factor, "batch": t_all, "one": t_one,
           "copy": t_copy, "unpaired": corr.report["unpaired"],
           "pieces": setup.report["components"]}
    if truth is not None:
        diag = bounding_box_diagonal(Vt)
        known = [i for i, t in enumerate(truth) if t is not None]
        row["ours"] = mean_distance(X[known], np.stack([truth[i] for i in known])) / diag
        row["copy_error"] = mean_distance(D[known], np.stack([truth[i] for i in known])) / diag
        row["known"] = known
        unknown = [i for i, t in enumerate(truth) if t is None]
        if unknown:
            # No answer to measure against: how much each keeps the target's
            # own edge lengths (a transfer bends and turns; a copy tears).
            E = edges(Ft)
            rest = np.linalg.norm(Vt[E[:, 0]] - Vt[E[:, 1]], axis=1)

            def stretch(Y):
                return np.median(np.abs(np.linalg.norm(Y[:, E[:, 0]] - Y[:, E[:, 1]], axis=2)
                                        / rest - 1), axis=1)

            row["unknown"] = unknown
            row["stretch"], row["copy_stretch"] = stretch(X[unknown]), stretch(D[unknown])
    print(f"{label}: {len(Vs):,} -> {len(Vt):,} vertices, {k} poses, "
          f"{corr.report['pairs']:,} pairs, {row['unpaired']} target triangles unpaired, "
          f"{row['pieces']} target pieces")
    print(f"  set-up: correspondence {t_corr:6.2f} s (wrap {corr.report['wrap']['seconds']:.2f} s),"
          f" factor {t_factor * 1e3:.0f} ms")
    print(f"  per pose, {k} in one call: transfer {fmt(t_all / k)}   displacement copy "
          f"{fmt(t_copy / k)}")
    print(f"  one pose alone:            transfer {fmt(t_one)}")
    print(f"  all {k} poses:              transfer {t_all:6.2f} s, all told (set-up + poses) "
          f"{t_corr + t_factor + t_all:6.2f} s")
    return row


def character_markers(V_source, V_target, k=60):
    """(k, 2) marker pairs for the made characters: farthest-point samples of
    the source from its vertex 0, each with the target's nearest vertex."""
    picked = [0]
    d = np.linalg.norm(V_source - V_source[0], axis=1)
    for _ in range(k - 1):
        picked.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(V_source - V_source[picked[-1]], axis=1))
    _, partner = cKDTree(V_target).query(V_source[picked])
    return np.column_stack([picked, partner])


def made_character(args):
    source = humanoid.humanoid(resolution=1.5)
    target = humanoid.humanoid(resolution=2.15)
    V = source.V_rest
    markers = character_markers(V, target.V_rest)
    frames = humanoid.walk_animation(source.skeleton, args.keys)
    poses = np.stack([source.posed(p) for p in frames])
    truth = [target.posed(p) for p in frames]
    rows = []
    for name, options in (("transfer wrap", transfer_wrap_options()),
                          ("fast wrap", transfer_wrap_options("fast"))):
        row = run_case(f"made character, {name}", V, source.F, target.V_rest, target.F, markers,
                       poses, truth, args.repeats, options)
        print(f"  accuracy over the {args.keys} keys (mean / largest of the poses): ours "
              f"{row['ours'].mean():.5f} / {row['ours'].max():.5f}, copy "
              f"{row['copy_error'].mean():.5f} / {row['copy_error'].max():.5f}\n")
        rows.append(row)
    return rows


def load(*parts):
    mesh = read_mesh(DATA.joinpath("sumner_deftransfer", *parts))
    return mesh.V, mesh.triangles()[0]


def sumner(args):
    rows = []
    for source, target, marker_file in (("horse", "camel", "horse_camel_markers.txt"),
                                        ("cat", "lion", "cat_lion_markers.txt")):
        Vs, Fs = load(source, f"{source}-reference.obj")
        Vt, Ft = load(target, f"{target}-reference.obj")
        markers = read_markers(DATA / "sumner_deftransfer" / "markers" / marker_file)
        poses = np.stack([load(source, f"{source}-{k:02d}.obj")[0] for k in range(1, 6)])
        truth = [load(target, f"{target}-{k:02d}.obj")[0]
                 if DATA.joinpath("sumner_deftransfer", target, f"{target}-{k:02d}.obj").exists()
                 else None for k in range(1, 6)]
        row = run_case(f"{source} -> {target}", Vs, Fs, Vt, Ft, markers, poses, truth,
                       args.repeats, transfer_wrap_options())
        print("  pose   role          ours     copy    ours/copy   (shares of the diagonal)")
        for i, k in enumerate(row["known"]):
            role = "development" if k == 0 else "check"
            print(f"  {k + 1:02d}     {role:12s} {row['ours'][i]:.4f}   {row['copy_error'][i]:.4f}"
                  f"     {row['ours'][i] / row['copy_error'][i]:.2f}")
        for i, k in enumerate(row.get("unknown", [])):
            print(f"  {k + 1:02d}     no answer     median edge-length change ours "
                  f"{row['stretch'][i]:.3f}, copy {row['copy_stretch'][i]:.3f}")
        print()
        rows.append(row)
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--keys", type=int, default=100)
    parser.add_argument("--no-data", action="store_true", help="skip Sumner's poses")
    args = parser.parse_args()
    print(f"numpy {np.__version__}; best of {args.repeats}\n")
    made = made_character(args)
    data = []
    if args.no_data:
        pass
    elif DATA.joinpath("sumner_deftransfer").exists():
        data = sumner(args)
    else:
        print(f"skipped Sumner's poses (no shared data at {DATA})\n")
    print("Aims")
    total = made[0]["correspondence"] + made[0]["factor"] + made[0]["batch"]
    fast = made[1]["correspondence"] + made[1]["factor"] + made[1]["batch"]
    print(f"  {args.keys} keys of a {made[0]['n_target']:,}-vertex character under 10 s all told: "
          f"{'MET' if total < 10 else 'MISSED'} ({total:.1f} s; the keys alone "
          f"{made[0]['batch']:.1f} s; with the fast wrap {fast:.1f} s, "
          f"{'MET' if fast < 10 else 'MISSED'})")
    for row in data:
        if row["label"].endswith("camel"):
            per_pose = row["batch"] / row["poses"]
            print(f"  under 50 ms per pose on the camel once set up: "
                  f"{'MET' if per_pose < 0.05 else 'MISSED'} ({per_pose * 1e3:.0f} ms in a batch "
                  f"of {row['poses']}, {row['one'] * 1e3:.0f} ms alone)")


if __name__ == "__main__":
    main()
