# SPDX-License-Identifier: GPL-3.0-or-later
"""Signals and concurrency, with real processes and real signals: a run
stopped by SIGTERM or SIGINT, or whose parent is killed, leaves no live
worker and no file; two runs on one --out each end with a whole file of one
of them; a staged pair (.blend and its cache) is replaced cache first."""

import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from deformation_morph.core import atomic, meshfile
from deformation_morph.core.primitives import CAT, DOG, HORSE, creature, subdivide
from dmtest import REPO
from dmtest import wait_for as _wait_for

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="reads /proc for the worker processes")


def _start(*args):
    return subprocess.Popen([sys.executable, "-m", "deformation_morph.cli", *map(str, args)],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _solving(run, timeout=60):
    """Wait until the run's stderr shows a solve under way (a ``--verbose``
    iteration line): a fixed sleep lets an idle machine finish the wrap
    before the signal comes."""
    import select

    end = time.monotonic() + timeout
    seen = []
    while time.monotonic() < end:
        ready, _, _ = select.select([run.stderr], [], [], 0.1)
        if ready:
            line = run.stderr.readline()
            seen.append(line)
            if "iteration" in line:
                return
            if not line and run.poll() is not None:
                break
    raise AssertionError(f"no solve seen on stderr: {''.join(seen)[-2000:]}")


def _children(pid):
    """Live (not zombie) processes whose parent is ``pid``."""
    found = []
    for entry in pathlib.Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(entry.name))
    return found


def _alive(pid):
    try:
        state = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _written(d, names=("*.obj", "*.json", "*.blend", "*.pc2", f"*{atomic.TEMPORARY_MARK}*")):
    return sorted(str(p.name) for pattern in names for p in d.glob(pattern))


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    """A cat template and two targets large enough that a wrap takes seconds."""
    d = tmp_path_factory.mktemp("signals")
    Vc, Fc = creature(CAT, resolution=2)
    meshfile.write_mesh(d / "cat.obj", Vc, Fc)
    picked = np.linspace(0, len(Vc) - 1, 40).astype(int)
    for name, params in (("dog", DOG), ("horse", HORSE)):
        V, F = creature(params, resolution=2)
        meshfile.write_mesh(d / f"{name}.off", V, F)
        (d / f"{name}.txt").write_text("".join(f"{i} {i}\n" for i in picked))
    return d


def _batch_run(d, out):
    out.mkdir()
    return _start("correspond", d / "cat.obj", d / "dog.off", d / "horse.off", "--markers",
                  d / "{stem}.txt", "--out-dir", out, "--jobs", "2", "--report",
                  out / "{stem}.json", "--iterations", "8", "--verbose")


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_stopping_a_batch_stops_its_workers_and_writes_nothing(batch, tmp_path, signum):
    out = tmp_path / "out"
    run = _batch_run(batch, out)
    workers = _wait_for(lambda: len(_children(run.pid)) >= 2 and _children(run.pid), 60,
                        "two workers")
    _solving(run)
    run.send_signal(signum)
    stdout, stderr = run.communicate(timeout=60)
    assert run.returncode == 128 + signum, stderr
    assert f"stopped by {signal.Signals(signum).name}" in stderr
    _wait_for(lambda: not any(_alive(w) for w in workers), 10, "the workers to end")
    time.sleep(3.0)  # a worker left running wrote its file seconds after (issue 12)
    assert _written(out) == []


def test_a_killed_parent_takes_its_workers_with_it(batch, tmp_path):
    """SIGKILL cannot be caught: the workers learn of it themselves
    (PR_SET_PDEATHSIG) and leave, removing their temporaries, writing nothing."""
    out = tmp_path / "out"
    run = _batch_run(batch, out)
    workers = _wait_for(lambda: len(_children(run.pid)) >= 2 and _children(run.pid), 60,
                        "two workers")
    _solving(run)
    run.kill()
    run.communicate(timeout=60)
    _wait_for(lambda: not any(_alive(w) for w in workers), 10, "the orphaned workers to end")
    time.sleep(3.0)
    assert _written(out) == []


def test_stopping_a_single_wrap_leaves_nothing(batch, tmp_path):
    run = _start("correspond", batch / "cat.obj", batch / "dog.off", "--markers",
                 batch / "dog.txt", "--out", tmp_path / "o.obj", "--report", tmp_path / "r.json",
                 "--iterations", "8", "--verbose")
    _solving(run)
    run.send_signal(signal.SIGTERM)
    _, stderr = run.communicate(timeout=60)
    assert run.returncode == 128 + signal.SIGTERM, stderr
    assert _written(tmp_path) == []


def test_two_runs_on_one_out_each_leave_a_whole_file(tmp_path):
    """Both write a 50k-vertex mesh to one path at the same moment: each
    exits 0 and the file is, byte for byte, one of the two results (one
    shared temporary name let the run that ended last hold the other's, or
    a mix, or fail to find its own)."""
    Vc, Fc = creature(CAT, resolution=3)
    Vd, _ = creature(DOG, resolution=3)
    V, F = subdivide(Vc, Fc, 1, method="midpoint")
    W, _ = subdivide(Vd, Fc, 1, method="midpoint")
    meshfile.write_mesh(tmp_path / "cat.obj", V, F)
    meshfile.write_mesh(tmp_path / "dog.obj", W, F)
    expected = {}
    for weight in ("0.25", "0.75"):
        ref = tmp_path / f"ref{weight}.obj"
        r = subprocess.run([sys.executable, "-m", "deformation_morph.cli", "morph",
                            str(tmp_path / "cat.obj"), str(tmp_path / "dog.obj"), "--weights",
                            weight, "--out", str(ref)], cwd=REPO, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        expected[weight] = ref.read_bytes()
    assert expected["0.25"] != expected["0.75"]
    for attempt in range(3):
        out = tmp_path / f"same{attempt}.obj"
        runs = [_start("morph", tmp_path / "cat.obj", tmp_path / "dog.obj", "--weights", w,
                       "--out", out) for w in ("0.25", "0.75")]
        for run in runs:
            _, stderr = run.communicate(timeout=300)
            assert run.returncode == 0, stderr
        assert out.read_bytes() in expected.values()
    assert not list(tmp_path.glob(f"*{atomic.TEMPORARY_MARK}*"))


def test_a_stage_replaces_the_cache_before_the_blend_and_a_failure_leaves_neither(tmp_path,
                                                                                  monkeypatch):
    moved = []
    real = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (moved.append(os.path.basename(b)),
                                                     real(a, b)))
    with atomic.staged() as stage:
        pathlib.Path(stage.path(tmp_path / "rig.blend", last=True)).write_text("blend")
        pathlib.Path(stage.path(tmp_path / "rig.pc2")).write_text("cache")
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
            p.name for p in tmp_path.glob(f".*{atomic.TEMPORARY_MARK}*"))
    assert moved == ["rig.pc2", "rig.blend"]
    assert (tmp_path / "rig.blend").read_text() == "blend"

    with pytest.raises(KeyboardInterrupt):
        with atomic.staged() as stage:
            pathlib.Path(stage.path(tmp_path / "b.blend", last=True)).write_text("blend")
            pathlib.Path(stage.path(tmp_path / "b.pc2")).write_text("half a cache")
            raise KeyboardInterrupt  # a stop during the bake
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.blend", "rig.pc2"]
    assert atomic.live_temporaries() == []


def test_a_bake_stopped_half_way_leaves_neither_the_blend_nor_its_cache(tmp_path):
    """``rig --bake`` saves the .blend before it bakes (the cache's path is
    relative to it): stopped in the bake, a .blend without its cache was
    left. Now both are temporaries until the end, so neither is."""
    import json

    V, F = creature(DOG, resolution=1)
    V_up, _ = creature(DOG, resolution=1, ear_angle=5.0)
    meshfile.write_mesh(tmp_path / "dog.obj", V, F)
    meshfile.write_mesh(tmp_path / "dog_up.obj", V_up, F)
    last = 4000  # a pose-separated solve a frame: seconds of baking
    (tmp_path / "dog.json").write_text(json.dumps({
        "template": str(tmp_path / "dog.obj"), "object": "Dog", "frames": [1, last],
        "models": {"Up": str(tmp_path / "dog_up.obj")},
        "sliders": [{"name": "Ears", "model": "Up", "mode": "triangle", "samples": 3,
                     "keyframes": [[1, 0.0], [last, 1.0]]}]}))
    out = tmp_path / "out"
    out.mkdir()
    run = _start("rig", "--spec", tmp_path / "dog.json", "--out", out / "dog.blend", "--bake")
    # The .blend's temporary appears when the bake starts.
    _wait_for(lambda: list(out.glob(f".dog.blend.*{atomic.TEMPORARY_MARK}.blend")) or
              run.poll() is not None, 300, "the bake to start")
    assert run.poll() is None, run.communicate()[1]
    time.sleep(0.5)
    run.send_signal(signal.SIGTERM)
    _, stderr = run.communicate(timeout=120)
    assert run.returncode == 128 + signal.SIGTERM, stderr
    assert sorted(p.name for p in out.iterdir()) == []
