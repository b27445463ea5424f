# SPDX-License-Identifier: GPL-3.0-or-later
"""A batch of wraps on this machine's processes (``--jobs``) and on a Dask
LocalCluster (``--scheduler local:N``): wall time and overhead per target.

The batch is made by ``tests/dmtest.py``'s ``made_batch``: the cat
(resolution 1, 778 vertices) wrapped onto ``--targets`` creatures between
the dog and the horse, each re-tessellated (``--levels`` midpoint
subdivisions), with true markers. Every mode runs the same batch through
``./dmorph correspond`` as a user would (its own process), one after the
other in one run: ``--jobs 1``, ``--jobs 2``, ``--scheduler local:1``,
``--scheduler local:2``. Columns:

* **wall**: the whole command, from start to exit (a LocalCluster's start
  and stop included);
* **tasks**: the sum of the targets' own seconds on their workers (the
  batch report's ``seconds``: reading, wrapping, writing);
* **fixed**: the wall of the same command on one target, less that target's
  seconds: what a run costs however many targets it has (the interpreter,
  the imports, the cluster);
* **overhead/target**: ``(wall - fixed - tasks / workers) / targets``, what
  each target costs beyond its own work once the run is going (sending it,
  its result back, the report; on a busy machine the share of cores it did
  not get too);
* **speed-up** against ``--jobs 1``.

Each command runs ``--repeats`` times and its fastest run is shown (its
report gives the tasks' seconds).

The machine this was written on has 2 cores (shared with other work), so 2
workers is its ceiling. Outputs of every mode are checked against
``--jobs 1``'s (largest coordinate difference).
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

from dmtest import made_batch  # noqa: E402  (the tests' batch maker, one copy)

from deformation_morph.core import meshfile  # noqa: E402

MODES = (("--jobs 1", ["--jobs", "1"], 1), ("--jobs 2", ["--jobs", "2"], 2),
         ("local:1", ["--scheduler", "local:1"], 1), ("local:2", ["--scheduler", "local:2"], 2))


def run_batch(template, targets, folder, out, extra, repeats):
    """Run one batch through the CLI ``repeats`` times: (the smallest wall
    seconds, that run's batch report)."""
    report = out.with_suffix(".json")
    argv = [sys.executable, "-m", "deformation_morph.cli", "correspond", str(template),
            *map(str, targets), "--markers", str(folder / "{stem}.txt"), "--out-dir", str(out),
            "--batch-report", str(report), *extra]
    best = (float("inf"), None)
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        r = subprocess.run(argv, capture_output=True, text=True, cwd=REPO)
        wall = time.perf_counter() - start
        if r.returncode != 0:
            raise SystemExit(f"{' '.join(extra)}: exit {r.returncode}\n{r.stderr}")
        if wall < best[0]:
            best = (wall, json.loads(report.read_text()))
    return best


def largest_difference(out, reference, targets):
    return max(float(np.abs(meshfile.read_mesh(out / f"{t.stem}.obj").V
                            - meshfile.read_mesh(reference / f"{t.stem}.obj").V).max())
               for t in targets)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--targets", type=int, default=24)
    parser.add_argument("--levels", type=int, default=1,
                        help="midpoint subdivisions of each target (default 1: 3,106 vertices)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="runs of each command; the fastest is shown (default 3)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp:
        folder = pathlib.Path(tmp)
        template, targets, _ = made_batch(folder, args.targets, levels=args.levels)
        print(f"{args.targets} targets ({len(meshfile.read_mesh(targets[0]).V)} vertices each) "
              f"wrapped by the cat ({len(meshfile.read_mesh(template).V)} vertices); "
              f"{os.cpu_count()} cores here\n")
        rows = []
        for label, extra, workers in MODES:
            name = label.replace(" ", "").replace(":", "").replace("-", "")
            wall1, one = run_batch(template, targets[:1], folder, folder / f"one-{name}", extra,
                                   args.repeats)
            fixed = wall1 - one["targets"][0]["seconds"]
            wall, report = run_batch(template, targets, folder, folder / name, extra,
                                     args.repeats)
            tasks = sum(row["seconds"] for row in report["targets"])
            overhead = (wall - fixed - tasks / workers) / len(targets)
            rows.append((label, workers, wall, tasks, fixed, overhead, folder / name))
        reference = rows[0][-1]
        base = rows[0][2]
        print(f"{'mode':10} {'workers':>7} {'wall s':>8} {'tasks s':>8} {'fixed s':>8} "
              f"{'overhead/target ms':>19} {'speed-up':>8} {'max diff':>9}")
        for label, workers, wall, tasks, fixed, overhead, out in rows:
            diff = largest_difference(out, reference, targets)
            print(f"{label:10} {workers:7d} {wall:8.2f} {tasks:8.2f} {fixed:8.2f} "
                  f"{1e3 * overhead:19.1f} {base / wall:8.2f} {diff:9.1e}")


if __name__ == "__main__":
    main()
