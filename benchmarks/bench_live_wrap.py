# SPDX-License-Identifier: GPL-3.0-or-later
"""The live wrap: a warm-started correspondence after one marker changes,
beside the cold wrap with the same markers, in the same process.

A user placing markers moves one at a time. Each update here changes one
marker pair as a user would (its target end slides to a neighbouring target
vertex, a new pair is added, one is removed) and wraps twice with the new
markers: cold (``core.correspond.correspond`` from scratch, the reference)
and warm (``start=`` the previous result: alignment, target search, system
matrices and the last factorisation reused, only the last closest-point
level run). Printed per case: the seconds of each (median over the
updates), the speed-up, the mean and 99th-percentile distance between the
two results, and the true error of both (distance of every vertex to where
it truly belongs; shares of the target's bounding-box diagonal) where it is
known. Warm updates chain: each starts from the previous warm result, as the
panel's Live toggle does.

The chain's first wrap (``first s``) is cold and, as the *Live* toggle's
first wrap does, takes the neighbourhoods that the warm updates track their
closest points with (``track=True``, :mod:`core.closest_tracking`); the
first warm update is printed apart too (``1st warm``); medians are over all
updates.

With ``--blender`` the same edits are made in Blender, to marker vertex
groups of two mesh objects, and timed as the *Live* toggle runs them
(``services.live_wrap.refresh``: read the objects and their groups, wrap
warm, write the key) beside the Wrap button's path on the same objects in
the same process (``correspond_scene.prepare``, a cold ``correspond.run``,
``write``).

Cases: the made cat onto the re-tessellated dog (resolution 2) always; SCAPE
pose 0 onto Blender-decimated pose 3 (12,500 template vertices, the issue's
case for "under 0.3 s per update") when ``../shared/data`` is present.

    .venv/5.0/bin/python benchmarks/bench_live_wrap.py [--updates 6] [--only NAME,...] [--blender]
"""

import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import bench_correspond as bc  # noqa: E402  (its cases: made and shared meshes)

CASES = ("made-r2", "scape-0-3-dec")


def changed(markers, pool, F_target, step, rng):
    """The markers after one user edit, in turn: a pair's target end slides to
    a neighbouring target vertex, a held-back pair of the case is added, a
    pair is removed. Returns the kind, the markers and the pool left."""
    kind = ("move", "add", "remove")[step % 3]
    new = markers.copy()
    if kind == "move":
        i = rng.integers(len(new))
        ring = np.unique(F_target[np.any(F_target == new[i, 1], axis=1)])
        new[i, 1] = rng.choice(ring[ring != new[i, 1]])
    elif kind == "add" and len(pool):
        new, pool = np.vstack([new, pool[:1]]), pool[1:]
    else:
        kind = "remove"
        new = np.delete(new, rng.integers(len(new)), axis=0)
    return kind, new, pool


def run_case(name, case, updates, seed=0):
    from deformation_morph.core.correspond import correspond
    from deformation_morph.core.mesh import bounding_box_diagonal

    (Vs, Fs), (Vt, Ft) = case["template"], case["target"]
    truth = case.get("truth")
    diag = bounding_box_diagonal(Vt)

    def true_error(result):
        if truth is None:
            return float("nan")
        return float(np.mean(np.linalg.norm(result.vertices - truth, axis=1)) / diag)

    rng = np.random.default_rng(seed)
    # A few of the case's pairs are held back for the "add" edits.
    markers, pool = case["markers"][:-3], case["markers"][-3:]
    t0 = time.perf_counter()
    # The chain's first wrap is cold and prepares the tracking, as the Live
    # toggle's first wrap does.
    previous = correspond(Vs, Fs, Vt, Ft, markers, track=True)
    first = time.perf_counter() - t0
    rows = []
    for step in range(updates):
        kind, markers, pool = changed(markers, pool, Ft, step, rng)
        t0 = time.perf_counter()
        cold = correspond(Vs, Fs, Vt, Ft, markers)
        t_cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        warm = correspond(Vs, Fs, Vt, Ft, markers, start=previous)
        t_warm = time.perf_counter() - t0
        gap = np.linalg.norm(warm.vertices - cold.vertices, axis=1) / diag
        rows.append((kind, t_cold, t_warm, gap.mean(), np.percentile(gap, 99),
                     true_error(cold), true_error(warm)))
        previous = warm
    a = np.array([r[1:] for r in rows])
    print(f"{name:16s} {len(Vs):7d} {first:8.2f} {np.median(a[:, 0]):8.2f} "
          f"{np.median(a[:, 1]):8.3f} {a[0, 1]:8.3f} {np.median(a[:, 0] / a[:, 1]):7.1f}x "
          f"{a[:, 2].mean():9.5f} {a[:, 3].max():9.5f} {np.nanmean(a[:, 4]):9.5f} "
          f"{np.nanmean(a[:, 5]):9.5f}")
    for kind, tc, tw, gm, g99, ec, ew in rows:
        print(f"    {kind:6s} cold {tc:6.2f} s  warm {tw:6.3f} s  gap {gm:.5f} / {g99:.5f}"
              f"  true error {ec:.5f} / {ew:.5f}")


def run_blender(name, case, updates, seed=0):
    """The same edits on marker groups of two Blender objects: the Live
    refresh (warm) against the Wrap button's path (cold), per update."""
    import importlib

    from deformation_morph.develop import enable_checkout

    root = enable_checkout(prefix="dmorph-bench-", cleanup=True).__name__
    mod = {n: importlib.import_module(f"{root}.{n}") for n in (
        "bridge.mesh", "bridge.markers", "services.live_wrap", "services.correspond",
        "services.correspond_scene")}
    live, scene, wrap = (mod["services.live_wrap"], mod["services.correspond_scene"],
                         mod["services.correspond"])
    (Vs, Fs), (Vt, Ft) = case["template"], case["target"]
    template = mod["bridge.mesh"].new_mesh_object(f"{name}-template", Vs, Fs)
    target = mod["bridge.mesh"].new_mesh_object(f"{name}-target", Vt, Ft)
    template.dmorph_correspond.target = target
    markers, pool = case["markers"][:-3], case["markers"][-3:]
    add = mod["bridge.markers"].add_marker
    for k, (i, j) in enumerate(case["markers"]):
        add(template, f"marker.{k:02d}", int(i))
        if k < len(markers):
            add(target, f"marker.{k:02d}", int(j))
    names = [f"marker.{k:02d}" for k in range(len(markers))]
    spare = [f"marker.{k:02d}" for k in range(len(markers), len(case["markers"]))]

    def edit(kind, old, new):
        # The target's groups follow the new pairs: one group moved, added or removed.
        if kind == "move":
            k = int(np.flatnonzero(np.any(old != new, axis=1))[0])
            group = target.vertex_groups[names[k]]
            group.remove([int(old[k, 1])])
            group.add([int(new[k, 1])], 1.0, 'REPLACE')
        elif kind == "add":
            names.append(spare.pop(0))
            add(target, names[-1], int(new[-1, 1]))
        else:
            k = next(i for i in range(len(old)) if i == len(new) or np.any(old[i] != new[i]))
            target.vertex_groups.remove(target.vertex_groups[names.pop(k)])

    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    live.refresh(template, target)
    first = time.perf_counter() - t0
    rows = []
    for step in range(updates):
        kind, new, pool = changed(markers, pool, Ft, step, rng)
        edit(kind, markers, new)
        markers = new
        t0 = time.perf_counter()
        report = live.refresh(template, target)
        t_warm = time.perf_counter() - t0
        assert report is not None and report.get("warm_start"), report
        t0 = time.perf_counter()
        options = scene.options_from_settings(template.dmorph_correspond)
        job = scene.prepare(template, target, options)
        scene.write(job, wrap.run(job))
        t_cold = time.perf_counter() - t0
        rows.append((kind, t_cold, t_warm))
    a = np.array([r[1:] for r in rows])
    print(f"{name + ' (Blender)':24s} first {first:6.2f} s  Wrap button {np.median(a[:, 0]):6.2f} s"
          f"  Live {np.median(a[:, 1]):6.3f} s (1st {a[0, 1]:.3f} s)"
          f"  {np.median(a[:, 0] / a[:, 1]):5.1f}x")
    for kind, tc, tw in rows:
        print(f"    {kind:6s} Wrap button {tc:6.2f} s  Live {tw:6.3f} s")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=6)
    parser.add_argument("--only", help="comma-separated case names: " + ", ".join(CASES))
    parser.add_argument("--blender", action="store_true",
                        help="also time the Live refresh in Blender beside the Wrap button")
    args = parser.parse_args(argv)
    names = args.only.split(",") if args.only else CASES
    print(f"{'case':16s} {'verts':>7s} {'first s':>8s} {'cold s':>8s} {'warm s':>8s} "
          f"{'1st warm':>8s} {'speed':>8s} {'gap mean':>9s} {'gap p99':>9s} {'err cold':>9s} "
          f"{'err warm':>9s}")
    for name in names:
        need = bc.NEEDS_DATA.get(name)
        if need and not (bc.DATA / need).exists():
            print(f"{name:16s} skipped: {bc.DATA / need} not present (research data)")
            continue
        case = bc.CASES[name]()
        run_case(name, case, args.updates)
        if args.blender:
            run_blender(name, case, args.updates)


if __name__ == "__main__":
    main()
