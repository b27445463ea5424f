# SPDX-License-Identifier: GPL-3.0-or-later
"""correspond on a Dask distributed cluster (--scheduler): a real scheduler
and two real workers, each its own process; one worker killed mid-run; the
outputs equal a local run's; --resume; local:N; a bad target; Dask missing."""

import collections
import contextlib
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from deformation_morph.core import meshfile
from deformation_morph.core.atomic import TEMPORARY_MARK
from dmtest import REPO, dmorph, made_batch, wait_for

N_TARGETS = 6
# Slow enough (about 0.5 s a target here) that a worker killed after the first
# result is still running, or holding, tasks of the batch.
LEVELS = 2


def _start(args, cwd, log):
    # Workers run from a folder of their own: they find the package as an
    # installed one (the venv's .pth), not from the checkout they started in.
    return subprocess.Popen([sys.executable, *args], cwd=cwd, stdout=log, stderr=log,
                            start_new_session=True)


class Cluster:
    """A ``dask scheduler`` and ``dask worker`` processes on this machine."""

    def __init__(self, folder):
        self.folder = folder
        self.log = open(folder / "cluster.log", "w")
        file = folder / "scheduler.json"
        self.scheduler = _start(["-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                 "--port", "0", "--no-dashboard", "--scheduler-file", str(file)],
                                folder, self.log)
        self.address = wait_for(lambda: file.exists() and file.stat().st_size and
                                json.loads(file.read_text()).get("address"), 60, "the scheduler")
        self.workers = {name: self._worker(name) for name in ("w1", "w2")}
        import distributed

        self.client = distributed.Client(self.address, timeout=30)
        self.client.wait_for_workers(2, timeout=60)

    def _worker(self, name):
        return _start(["-m", "distributed.cli.dask_worker", self.address, "--nworkers", "1",
                       "--nthreads", "1", "--no-nanny", "--no-dashboard", "--name", name],
                      self.folder, self.log)

    def process_of(self, address):
        """The worker process (Popen) serving at ``address``."""
        return self.workers[self.client.scheduler_info()["workers"][address]["name"]]

    def rerun_tasks(self):
        """Keys of the batches' tasks the scheduler sent to a worker more than once."""
        def sent_twice(dask_scheduler):
            sent = collections.Counter(str(t.key) for t in dask_scheduler.transition_log
                                       if t.finish == "processing")
            return sorted(k for k, n in sent.items()
                          if n > 1 and k.startswith("dmorph-correspond-"))

        return self.client.run_on_scheduler(sent_twice)

    def close(self):
        with contextlib.suppress(Exception):  # asks the scheduler and its workers to stop
            self.client.shutdown()
        self.client.close()
        processes = [*self.workers.values(), self.scheduler]
        # A SIGTERM while a worker closes itself can leave it hanging: signals only after.
        for stop in (None, signal.SIGTERM, signal.SIGKILL):
            for process in processes:
                if stop is not None and process.poll() is None:
                    process.send_signal(stop)
            for process in processes:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    process.wait(10)
            if all(process.poll() is not None for process in processes):
                break
        self.log.close()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("cluster"))
    yield c
    c.close()


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    d = tmp_path_factory.mktemp("dask-batch")
    template, targets, truth = made_batch(d, N_TARGETS, levels=LEVELS)
    reference = d / "reference"
    r = dmorph("correspond", template, *targets, "--markers", d / "{stem}.txt",
               "--out-dir", reference, "--jobs", "1")
    assert r.returncode == 0, r.stderr
    return d, template, targets, reference


def _same_as_reference(out, reference, stems):
    for stem in stems:
        X = meshfile.read_mesh(out / f"{stem}.obj")
        Y = meshfile.read_mesh(reference / f"{stem}.obj")
        assert np.array_equal(X.loop_vertices, Y.loop_vertices)
        assert np.abs(X.V - Y.V).max() <= 1e-9, stem


def _report(path):
    return {row["target"].rsplit("/", 1)[-1]: row
            for row in json.loads(path.read_text())["targets"]}


def test_a_worker_killed_mid_run_then_resume(cluster, batch, tmp_path):
    d, template, targets, reference = batch
    out = tmp_path / "out"
    report = tmp_path / "batch.json"
    argv = [sys.executable, "-m", "deformation_morph.cli", "correspond", str(template),
            *map(str, targets), "--markers", str(d / "{stem}.txt"), "--out-dir", str(out),
            "--scheduler", cluster.address, "--retries", "2", "--batch-report", str(report)]
    run = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    lines = []
    for line in run.stderr:
        lines.append(line)
        if f"1/{N_TARGETS} " in line:
            break
    assert run.poll() is None, "".join(lines)   # the batch is still running
    first = lines[-1].rsplit(" on ", 1)[1].strip()
    victim_address = next(a for a in cluster.client.scheduler_info()["workers"] if a != first)
    victim = cluster.process_of(victim_address)
    victim.send_signal(signal.SIGKILL)
    stdout, rest = run.communicate(timeout=300)
    stderr = "".join(lines) + rest
    assert victim.wait(10) == -signal.SIGKILL
    assert run.returncode == 0, stderr
    assert stdout.count("wrote ") == N_TARGETS
    # The killed worker's tasks were sent to the other one.
    assert cluster.rerun_tasks(), stderr
    rows = _report(report)
    assert sorted(rows) == [t.name for t in targets]
    assert {row["status"] for row in rows.values()} == {"done"}
    assert sum(row["worker"] == first for row in rows.values()) >= N_TARGETS // 2
    for row in rows.values():
        assert row["exit"] == 0 and row["seconds"] > 0 and row["error"] == ""
        assert 0 < row["mean_distance_rel"] < 0.01 and row["matched"] > 0.9
        assert row["marker_max_rel"] >= row["marker_mean_rel"] >= 0
    csv_lines = (tmp_path / "batch.csv").read_text().splitlines()
    assert csv_lines[0].startswith("target,out,status,exit,error,seconds,worker,")
    assert len(csv_lines) == 1 + N_TARGETS
    # Every output whole, no temporary left by the killed worker.
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{t.stem}.obj" for t in targets)
    assert not [p for p in out.iterdir() if TEMPORARY_MARK in p.name]
    _same_as_reference(out, reference, [t.stem for t in targets])

    # --resume: all complete and newer than their inputs: nothing runs.
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    resume = argv + ["--resume", "--json"]
    r = subprocess.run(resume, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert [e["status"] for e in json.loads(r.stdout)] == ["skipped"] * N_TARGETS
    assert {row["status"] for row in _report(report).values()} == {"skipped"}
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before

    # One marker file edited after its output: that target alone runs again.
    touched = d / f"{targets[2].stem}.txt"
    later = (out / f"{targets[2].stem}.obj").stat().st_mtime + 5
    os.utime(touched, (later, later))
    r = subprocess.run(resume, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = _report(report)
    assert [n for n, row in rows.items() if row["status"] == "done"] == [targets[2].name]
    assert sum(row["status"] == "skipped" for row in rows.values()) == N_TARGETS - 1
    after = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert [n for n in before if after[n] != before[n]] == [f"{targets[2].stem}.obj"]
    _same_as_reference(out, reference, [targets[2].stem])


def test_a_task_never_imports_blender(cluster, batch, tmp_path):
    """What a worker runs for a target reads mesh files through the pure-numpy core."""
    d, template, targets, _ = batch

    def task(spec, target):
        from deformation_morph.services.batch import wrap_target

        result = wrap_target(spec, target)
        heavy = sorted({m.split(".")[0] for m in sys.modules} & {"bpy", "bmesh", "mathutils"})
        return result.status, result.error, heavy, "numpy" in sys.modules

    from deformation_morph.services.batch import Target, WrapSpec

    spec = WrapSpec(str(template))
    target = Target(str(targets[0]), str(tmp_path / "one.obj"), str(d / f"{targets[0].stem}.txt"))
    status, error, heavy, numpy_loaded = cluster.client.submit(task, spec, target,
                                                               pure=False).result(timeout=120)
    assert (status, error) == ("done", "")
    assert heavy == [] and numpy_loaded
    assert (tmp_path / "one.obj").exists()


def test_a_bad_target_fails_alone_gathered(cluster, batch, tmp_path):
    """An unreadable target reports its error (exit 2), the others finish; with
    --gather the client writes the results."""
    d, template, targets, reference = batch
    (tmp_path / "empty.off").write_text("")
    (d / "empty.txt").write_text("0 0\n")
    out = tmp_path / "out"
    r = dmorph("correspond", template, targets[0], tmp_path / "empty.off", targets[1],
               "--markers", d / "{stem}.txt", "--out-dir", out, "--scheduler", cluster.address,
               "--gather", "--batch-report", tmp_path / "b.json")
    assert r.returncode == 2, r.stderr
    assert "empty.off" in r.stderr and "Traceback" not in r.stderr
    rows = _report(tmp_path / "b.json")
    assert rows["empty.off"]["status"] == "failed" and rows["empty.off"]["exit"] == 2
    assert "empty.off" in rows["empty.off"]["error"]
    assert rows[targets[0].name]["status"] == rows[targets[1].name]["status"] == "done"
    assert sorted(p.name for p in out.iterdir()) == [f"{targets[0].stem}.obj",
                                                     f"{targets[1].stem}.obj"]
    _same_as_reference(out, reference, [targets[0].stem, targets[1].stem])


def test_local_cluster(batch, tmp_path):
    d, template, targets, reference = batch
    out = tmp_path / "out"
    r = dmorph("correspond", template, *targets[:3], "--markers", d / "{stem}.txt",
               "--out-dir", out, "--scheduler", "local:2", "--batch-report", tmp_path / "b.json")
    assert r.returncode == 0, r.stderr
    rows = _report(tmp_path / "b.json")
    assert {row["status"] for row in rows.values()} == {"done"}
    assert all(row["worker"].startswith("tcp://") for row in rows.values())
    assert json.loads((tmp_path / "b.json").read_text())["workers"] == 2
    _same_as_reference(out, reference, [t.stem for t in targets[:3]])


def test_without_dask_the_scheduler_says_how_to_get_it(batch, tmp_path):
    """A Python without dask: --scheduler is refused (exit 2) naming the install."""
    d, template, targets, _ = batch
    blocker = tmp_path / "site"
    blocker.mkdir()
    (blocker / "sitecustomize.py").write_text(
        "import sys\nfor name in ('dask', 'distributed'):\n    sys.modules[name] = None\n")
    env = dict(os.environ, PYTHONPATH=str(blocker))
    r = subprocess.run([sys.executable, "-m", "deformation_morph.cli", "correspond",
                        str(template), *map(str, targets[:2]), "--markers", str(d / "{stem}.txt"),
                        "--out-dir", str(tmp_path / "out"), "--scheduler", "local:2"],
                       cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    assert 'pip install "dask[distributed]"' in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()
    # The same Python runs the batch without a scheduler.
    r = subprocess.run([sys.executable, "-m", "deformation_morph.cli", "correspond",
                        str(template), *map(str, targets[:2]), "--markers", str(d / "{stem}.txt"),
                        "--out-dir", str(tmp_path / "out"), "--jobs", "2"],
                       cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("extra, message", [
    (("--scheduler", "local:0"), "local:N needs a whole number"),
    (("--scheduler", "local:2", "--jobs", "2"), "give one of them"),
    (("--gather",), "--gather needs --scheduler"),
    (("--retries", "1"), "--retries needs --scheduler"),
    (("--scheduler", "local:1", "--retries", "-1"), "--retries must be at least 0"),
    (("--batch-report", "b.csv"), "must be a .json file"),
])
def test_cluster_options_checked(batch, tmp_path, extra, message):
    d, template, targets, _ = batch
    r = dmorph("correspond", template, *targets[:2], "--markers", d / "{stem}.txt",
               "--out-dir", tmp_path / "out", *extra)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr, r.stderr


def test_blend_objects_are_refused_on_a_cluster(batch, tmp_path):
    """Workers have no Blender: a file.blend:Object input is exit 2 before any work."""
    d, template, targets, _ = batch
    r = dmorph("correspond", template, "scene.blend:Dog", targets[0], "--markers",
               d / "{stem}.txt", "--out-dir", tmp_path / "out", "--scheduler", "local:1")
    assert r.returncode == 2, r.stderr
    assert "scene.blend:Dog" in r.stderr and "mesh files only" in r.stderr
    assert not (tmp_path / "out").exists()


def test_a_dead_writers_temporaries_are_cleared(batch, tmp_path):
    """A worker killed while it wrote leaves its temporary beside the output
    (SIGKILL runs no clean-up): the batch removes those of its own outputs at
    the end, and nobody else's."""
    from deformation_morph.core import atomic

    d, template, targets, _ = batch
    out = tmp_path / "out"
    out.mkdir()
    left = atomic.Stage().path(out / f"{targets[0].stem}.obj")   # as the dead writer made it
    atomic.forget_all()
    other = out / f".notes.txt.abc{TEMPORARY_MARK}.txt"
    other.write_text("someone else's")
    assert os.path.exists(left)
    r = dmorph("correspond", template, targets[0], "--markers", d / "{stem}.txt",
               "--out-dir", out, "--batch-report", tmp_path / "b.json")
    assert r.returncode == 0, r.stderr
    assert not os.path.exists(left) and other.exists()
    assert (out / f"{targets[0].stem}.obj").exists()
