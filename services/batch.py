# SPDX-License-Identifier: GPL-3.0-or-later
"""Batches of wraps: one template onto many target mesh files, on this
machine's processes (``correspond --jobs N``) or on a Dask distributed
cluster (``--scheduler tcp://HOST:PORT`` or ``local:N``).

The one place a batch is planned (:func:`plan_targets`: an output, marker
file and report per target), run (:func:`run_batch` on a :class:`LocalRunner`
or a :class:`DaskRunner`; each target is one call of :func:`wrap_target`)
and reported (:func:`write_batch_report`: JSON, and a CSV beside it).

A task needs only this package's pure-numpy side: :func:`wrap_target` reads
mesh files (:mod:`services.meshfiles`), wraps (:mod:`services.correspond`)
and writes the unified model through :mod:`core.atomic`, so a worker never
imports Blender and a reader of the shared folder never sees half a file.
Dask itself is optional: it is imported when a :class:`DaskRunner` runs,
and its absence is an :class:`core.errors.InputError` saying how to get it.

Faults, on a cluster:

- a worker that dies mid-task: the scheduler runs the task again on
  another worker (its ``allowed-failures``, 3 by default; ``local:N`` sets
  it to ``retries``), and :func:`remove_leftovers` clears the temporaries a
  killed worker left beside the outputs once the batch is over;
- a task that raises something other than bad input (a shared folder
  that hiccuped) is run again up to ``retries`` times (Dask's ``retries=``);
- bad input (an unreadable mesh, a missing marker file) fails that target
  at once with its message; the others go on.

Length: planning, the task, the two runners, resuming and the report are
one workflow whose parts share its two records (:class:`Target`,
:class:`TargetResult`); most of the lines are their docstrings.
"""

import concurrent.futures
import contextlib
import csv
import dataclasses
import datetime
import multiprocessing
import os
import socket
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass, field

from ..core import atomic
from ..core.atomic import remove_leftovers
from ..core.errors import InputError
from ..core.meshfile import read_mesh
from . import meshfiles
from .correspond import CorrespondOptions, wrap_files
from .outputs import check_output, write_json
from .workers import start_worker, stop_pool

__all__ = ["DONE", "SKIPPED", "FAILED", "Target", "WrapSpec", "TargetResult", "plan_targets",
           "stem_of", "is_complete", "wrap_one", "wrap_target", "executor", "LocalRunner",
           "parse_scheduler", "DaskRunner", "run_batch", "check_batch_report",
           "write_batch_report", "INSTALL_DASK", "WORKER_WAIT_SECONDS", "CONNECT_SECONDS"]

DONE, SKIPPED, FAILED = "done", "skipped", "failed"

# What the message of a missing Dask says to run.
INSTALL_DASK = 'pip install "dask[distributed]"'

# How long a batch waits for the first worker of a remote scheduler.
WORKER_WAIT_SECONDS = 120.0

# How long a batch tries to reach a remote scheduler.
CONNECT_SECONDS = 10.0

# The fit figures a batch report carries for each target (core.correspond's report).
FIT_FIELDS = ("mean_distance_rel", "max_distance_rel", "marker_mean_rel", "marker_max_rel",
              "matched", "flipped", "markers", "vertices")
REPORT_FIELDS = ("target", "out", "status", "exit", "error", "seconds", "worker") + FIT_FIELDS


@dataclass(frozen=True)
class Target:
    """One target of a batch and where its results go.

    Attributes
    ----------
    target : str
        The target mesh (a file, or ``file.blend:Object`` for ``--jobs``).
    out : str
        Its unified model.
    markers : str
        Its marker file.
    report : str or None
        Its own fit report (JSON), when one is asked for.
    """

    target: str
    out: str
    markers: str
    report: str = None

    def absolute(self):
        """The same target with every path absolute (a worker elsewhere finds
        them in the shared folder at the same paths)."""
        return Target(_absolute(self.target), os.path.abspath(self.out),
                      os.path.abspath(self.markers),
                      os.path.abspath(self.report) if self.report else None)


def _absolute(spec):
    path, name = meshfiles.split_blend_spec(spec)
    return os.path.abspath(path) + (f":{name}" if name is not None else "")


@dataclass(frozen=True)
class WrapSpec:
    """What every task of a batch shares (small and picklable: it travels
    with each task).

    Attributes
    ----------
    template : str
        The template mesh.
    options : CorrespondOptions
    axes : core.axes.FileAxes or None
        The mesh files' frame.
    gather : bool
        Return the output's bytes to the client instead of writing it on
        the worker.
    verbose : bool
        Progress lines on the worker's stderr.
    advice : str
        What the message of too few markers to align by suggests.
    """

    template: str
    options: CorrespondOptions = CorrespondOptions()
    axes: object = None
    gather: bool = False
    verbose: bool = False
    advice: str = ""


@dataclass
class TargetResult:
    """How one target of a batch ended.

    Attributes
    ----------
    target, out : str
    status : {"done", "skipped", "failed"}
    code : int
        Its exit code: 0, 2 for bad input, 1 for a failure of ours.
    error : str
        Why it failed (``error: ...`` or ``failed: ...``), empty otherwise.
    fit : dict or None
        The fit report (:func:`services.correspond.wrap_files`) of a done target.
    seconds : float
        The task's wall time on its worker.
    worker : str
        Where it ran: a Dask worker's address, or ``host pid N``.
    data : bytes or None
        The output file, while it travels back to the client (``gather``).
    """

    target: str
    out: str
    status: str
    code: int = 0
    error: str = ""
    fit: dict = None
    seconds: float = 0.0
    worker: str = ""
    data: bytes = field(default=None, repr=False)

    def row(self):
        """The target's row of the batch report: plain values, blanks where none."""
        fit = self.fit or {}
        row = {"target": self.target, "out": self.out, "status": self.status, "exit": self.code,
               "error": self.error, "seconds": round(self.seconds, 4), "worker": self.worker}
        row.update({name: fit.get(name) for name in FIT_FIELDS})
        return row


def stem_of(spec):
    """File stem of a mesh argument ('a/dog.off' -> 'dog'; 'x.blend:Dog' -> 'Dog')."""
    path, name = meshfiles.split_blend_spec(spec)
    return name if name is not None else os.path.splitext(os.path.basename(path))[0]


def plan_targets(targets, markers, out=None, out_dir=None, suffix=".obj", report=None):
    """The :class:`Target` of each target mesh, checked for clashes.

    Parameters
    ----------
    targets : list of str
    markers : str
        The marker file; ``{stem}`` is replaced by each target's stem.
    out : str, optional
        The output (``{stem}`` in it with several targets) ...
    out_dir : str, optional
        ... or the folder of ``<stem><suffix>`` outputs.
    suffix : str
    report : str, optional
        Each target's fit report when it holds ``{stem}``; the one report of
        a single target otherwise (several targets without ``{stem}`` share
        one file, the caller's to write).

    Returns
    -------
    list of Target

    Raises
    ------
    InputError
        Several targets and an ``out`` without ``{stem}``; two targets of one stem.
    """
    many = len(targets) > 1
    if out is not None and many and "{stem}" not in out:
        raise InputError(f"--out {out}: several targets need '{{stem}}' in --out, or --out-dir")
    stems = [stem_of(t) for t in targets]
    clash = sorted({s for s in stems if stems.count(s) > 1})
    if clash:
        raise InputError(f"several targets have the stem {clash}: their outputs would collide")
    plans = []
    for target, stem in zip(targets, stems):
        path = os.path.join(out_dir, stem + suffix) if out is None else out.replace("{stem}", stem)
        own_report = (report.replace("{stem}", stem) if report and "{stem}" in report
                      else (report if not many else None))
        plans.append(Target(target, path, markers.replace("{stem}", stem), own_report))
    return plans


def _mtime(path):
    try:
        return os.path.getmtime(path)
    except OSError:
        return None


def is_complete(target, template, template_mesh):
    """Whether a target's results can be kept (``--resume``): its output
    reads back as a mesh of the template's vertex and polygon counts, it
    is newer than the template, the target and the marker file, and its own
    report, when it has one, exists.

    Parameters
    ----------
    target : Target
    template : str
        The template argument.
    template_mesh : core.meshfile.Polygons
        The template, read.

    Returns
    -------
    bool
    """
    written = _mtime(target.out)
    inputs = [_mtime(meshfiles.split_blend_spec(spec)[0]) for spec in (template, target.target)]
    inputs.append(_mtime(target.markers))
    if written is None or None in inputs or written <= max(inputs):
        return False   # a missing input is the run's to report
    if target.report and _mtime(target.report) is None:
        return False
    try:
        mesh = read_mesh(target.out)
    except (InputError, OSError, ValueError):
        return False
    return (len(mesh.V) == len(template_mesh.V)
            and len(mesh.loop_totals) == len(template_mesh.loop_totals))


def _worker_name():
    """The Dask worker running this task (its address), or this host and process."""
    if "distributed" in sys.modules:  # never imported for a local batch
        try:
            return sys.modules["distributed"].get_worker().address
        except (ValueError, AttributeError):
            pass
    return f"{socket.gethostname()} pid {os.getpid()}"


def wrap_one(spec, target, prefix=""):
    """Wrap the template onto one target (the whole run of a task, or of a
    single-target ``correspond``).

    Parameters
    ----------
    spec : WrapSpec
    target : Target
    prefix : str
        Put before the ``--verbose`` progress lines.

    Returns
    -------
    fit : dict
        The fit report (:func:`services.correspond.wrap_files`).
    data : bytes or None
        The output file's bytes when ``spec.gather`` (nothing is written
        then); None when it was written to ``target.out``.

    Raises
    ------
    InputError
        Bad input or an output that cannot be written, naming it.
    """
    if not spec.gather:
        meshfiles.check_output(target.out, "--out")
    if not os.path.isfile(target.markers):
        raise InputError(f"{target.markers}: no such marker file")

    def progress(fraction, message):
        if spec.verbose:
            print(f"{prefix}[{100 * fraction:5.1f}%] {message}", file=sys.stderr, flush=True)

    if not spec.gather:
        return wrap_files(spec.template, target.target, target.markers, target.out,
                          spec.options, progress=progress, advice=spec.advice,
                          axes=spec.axes), None
    with tempfile.TemporaryDirectory(prefix="dmorph-gather-") as folder:
        local = os.path.join(folder, os.path.basename(target.out))
        fit = wrap_files(spec.template, target.target, target.markers, local, spec.options,
                         progress=progress, advice=spec.advice, axes=spec.axes)
        with open(local, "rb") as fh:
            data = fh.read()
    fit["out"] = target.out
    return fit, data


def wrap_target(spec, target, raise_failures=False):
    """One task of a batch: wrap ``spec.template`` onto ``target`` and write
    its output (or, ``spec.gather``, return it).

    Parameters
    ----------
    spec : WrapSpec
    target : Target
    raise_failures : bool
        Raise a failure that is not bad input, so Dask's ``retries`` run the
        task again; otherwise it is returned as a failed result.

    Returns
    -------
    TargetResult
        Done (with the fit) or failed with exit code 2 (bad input, the
        message naming the file) or 1.
    """
    start = time.perf_counter()
    worker = _worker_name()

    def failed(code, error):
        return TargetResult(target.target, target.out, FAILED, code, error,
                            seconds=time.perf_counter() - start, worker=worker)

    try:
        fit, data = wrap_one(spec, target, prefix=f"{target.target}: ")
    except InputError as exc:
        return failed(2, f"error: {exc}")
    except Exception as exc:  # noqa: BLE001 - reported with the others
        if raise_failures:
            raise
        return failed(1, f"failed: {type(exc).__name__}: {exc}")
    return TargetResult(target.target, target.out, DONE, fit=fit, worker=worker, data=data,
                        seconds=time.perf_counter() - start)


def executor(jobs, platform=None):
    """The pool ``--jobs`` runs targets on.

    Processes where they can be forked (Linux): each target in its own
    interpreter, no GIL shared. Threads elsewhere: a spawned worker (macOS,
    Windows) starts a fresh interpreter that must import this module again,
    by a path (``bl_ext.<repo>.deformation_morph``) that only Blender's own
    start-up puts on ``sys.path``; the core's heavy parts (numpy, scipy's
    k-d trees, the factorisations) run in C, so threads still overlap.
    """
    platform = sys.platform if platform is None else platform
    if platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods():
        # Each worker dies with this process and writes nothing after it (services.workers).
        return concurrent.futures.ProcessPoolExecutor(
            max_workers=jobs, mp_context=multiprocessing.get_context("fork"),
            initializer=start_worker, initargs=(os.getpid(),))
    return concurrent.futures.ThreadPoolExecutor(max_workers=jobs)


def _lost(target, error, worker=""):
    return TargetResult(target.target, target.out, FAILED, 1, error, worker=worker)


class LocalRunner:
    """Targets on this machine: one after another, or ``jobs`` at once
    (:func:`executor`).

    Parameters
    ----------
    jobs : int
    """

    def __init__(self, jobs=1):
        self.jobs = int(jobs)
        self.workers = self.jobs
        self.scheduler = f"--jobs {self.jobs}"

    def run(self, spec, targets):
        """Yield ``(index, TargetResult)`` as targets finish."""
        if self.jobs == 1 or len(targets) == 1:
            for k, target in enumerate(targets):
                yield k, wrap_target(spec, target)
            return
        self.workers = min(self.jobs, len(targets))
        with executor(self.workers) as pool:
            try:
                futures = {pool.submit(wrap_target, spec, target): k
                           for k, target in enumerate(targets)}
                for future in concurrent.futures.as_completed(futures):
                    k = futures[future]
                    try:
                        result = future.result()
                    except Exception as exc:  # noqa: BLE001 - a worker that died
                        result = _lost(targets[k], f"failed: {type(exc).__name__}: {exc}")
                    yield k, result
            except BaseException:  # a signal, Ctrl-C, an abandoned batch: the workers go too
                stop_pool(pool)
                raise


def _distributed():
    """The ``distributed`` module, or an InputError saying how to install it."""
    try:
        import distributed
    except ImportError as exc:
        raise InputError(f"--scheduler needs Dask's distributed scheduler, which is not "
                         f"installed in this Python ({exc}): {INSTALL_DASK}") from None
    return distributed


def parse_scheduler(address):
    """``local:N`` -> N (a LocalCluster of N processes); a scheduler address -> None.

    Raises
    ------
    InputError
        ``local:`` without a whole number of at least 1.
    """
    if not address.startswith("local:"):
        if "://" not in address and ":" not in address:
            raise InputError(f"--scheduler {address}: give a scheduler address "
                             "(tcp://HOST:PORT) or local:N")
        return None
    count = address[len("local:"):]
    if not count.isdigit() or int(count) < 1:
        raise InputError(f"--scheduler {address}: local:N needs a whole number of worker "
                         "processes, at least 1")
    return int(count)


def make_runner(jobs=1, scheduler=None, retries=None):
    """The runner of ``--jobs N`` or ``--scheduler ADDRESS [--retries K]``,
    the options checked before any work (the verbs that batch wraps share it).

    Returns
    -------
    LocalRunner or DaskRunner

    Raises
    ------
    InputError
        ``--jobs`` below 1, both ``--jobs`` and ``--scheduler``, ``--retries``
        without ``--scheduler`` or below 0, a bad address, no dask installed.
    """
    if jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {jobs}")
    if scheduler is None:
        if retries is not None:
            raise InputError("--retries needs --scheduler")
        return LocalRunner(jobs)
    parse_scheduler(scheduler)
    if jobs != 1:
        raise InputError("--jobs and --scheduler: give one of them (--scheduler local:N runs N "
                         "processes here)")
    if retries is not None and retries < 0:
        raise InputError(f"--retries must be at least 0, got {retries}")
    return DaskRunner(scheduler, 2 if retries is None else retries)


class DaskRunner:
    """Targets as tasks of a Dask distributed cluster, one task per target.

    Parameters
    ----------
    scheduler : str
        A running scheduler's address (``tcp://HOST:PORT``) or ``local:N``:
        a LocalCluster of N single-threaded worker processes here, started
        and stopped with the batch.
    retries : int
        Runs again of a task that raised (Dask's ``retries=``); for
        ``local:N`` also the worker deaths a task survives (the scheduler's
        ``allowed-failures``; a remote scheduler keeps its own, 3 by default).
    """

    def __init__(self, scheduler, retries=2):
        self.local = parse_scheduler(scheduler)
        self.scheduler, self.retries = scheduler, int(retries)
        self.workers = 0
        self.distributed = _distributed()  # missing: said now, before any work

    def _connect(self, distributed):
        if self.local is not None:
            import dask

            with dask.config.set({"distributed.scheduler.allowed-failures": self.retries}):
                cluster = distributed.LocalCluster(
                    n_workers=self.local, threads_per_worker=1, processes=True,
                    dashboard_address=None)
            return distributed.Client(cluster), cluster
        try:
            client = distributed.Client(self.scheduler, timeout=CONNECT_SECONDS)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler {self.scheduler}: no Dask scheduler answers "
                             f"there ({exc})") from None
        return client, None

    def _check_workers(self, client):
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_SECONDS)
        except TimeoutError:
            raise InputError(f"--scheduler {self.scheduler}: no worker joined in "
                             f"{WORKER_WAIT_SECONDS:.0f} s") from None
        try:  # every worker must import this module to run its tasks
            client.run(exec, f"import {__name__}")
        except Exception as exc:  # noqa: BLE001 - what the worker raised, named
            raise InputError(
                f"--scheduler {self.scheduler}: a worker cannot import {__name__} "
                f"({type(exc).__name__}: {exc}); every worker needs this package, numpy and "
                "scipy importable (README, 'Scaling out')") from None
        self.workers = len(client.nthreads())

    def run(self, spec, targets):
        """Yield ``(index, TargetResult)`` as tasks finish."""
        distributed = self.distributed
        if __name__.startswith("bl_ext."):
            raise InputError("--scheduler: run it from ./dmorph (or any Python where this "
                             "package imports as deformation_morph), not inside Blender, "
                             "whose package name workers cannot import")
        client, cluster = self._connect(distributed)
        futures = {}
        try:
            self._check_workers(client)
            batch = uuid.uuid4().hex[:8]
            for k, target in enumerate(targets):
                key = f"dmorph-correspond-{batch}-{k}-{stem_of(target.target)}"
                futures[client.submit(wrap_target, spec, target, True, key=key, pure=False,
                                      retries=self.retries)] = k
            for future in distributed.as_completed(list(futures)):
                k = futures[future]
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 - after its retries, or its worker lost
                    result = _lost(targets[k], f"failed on the cluster: {type(exc).__name__}: "
                                               f"{exc}")
                future.release()
                yield k, result
        except BaseException:
            # Queued tasks are dropped; one running on a worker finishes (a
            # thread cannot be stopped) and writes a whole output, or none.
            with contextlib.suppress(Exception):
                client.cancel(list(futures), force=True)
            raise
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def _settle(result, target, spec):
    """On the client: write what a gathered task brought back, and the target's
    own report."""
    if result.status != DONE:
        return result
    try:
        if result.data is not None:
            with atomic.open_replacing(target.out, "wb") as fh:
                fh.write(result.data)
        if target.report:
            write_json(target.report, result.fit, indent=1)
    except InputError as exc:
        return dataclasses.replace(result, status=FAILED, code=2, error=f"error: {exc}",
                                   data=None)
    return dataclasses.replace(result, data=None)


def _check_client_outputs(target, spec):
    """Refuse, before the work, what the client itself will write for a target."""
    if spec.gather:
        meshfiles.check_output(target.out, "--out")
    if target.report:
        check_output(target.report, "--report")


def run_batch(spec, targets, runner, resume=False, on_result=None):
    """Run a batch and return every target's result, in the targets' order.

    Parameters
    ----------
    spec : WrapSpec
    targets : list of Target
    runner : LocalRunner or DaskRunner
    resume : bool
        Skip targets whose results are complete and newer than their inputs
        (:func:`is_complete`).
    on_result : callable, optional
        ``on_result(result)`` as each target ends (skipped ones first).

    Returns
    -------
    list of TargetResult

    Raises
    ------
    InputError
        A ``file.blend:Object`` input for a Dask cluster (its workers have
        no Blender); the cluster cannot be reached or has no worker that can
        run the tasks.
    """
    on_result = on_result or (lambda result: None)
    if isinstance(runner, DaskRunner):
        blend = [t for t in [spec.template, *(t.target for t in targets)]
                 if meshfiles.is_blend_spec(t)]
        if blend:
            raise InputError(f"{blend[0]}: --scheduler workers read mesh files only (OBJ, PLY, "
                             "OFF, STL), not .blend objects: export it, or use --jobs")
        spec = dataclasses.replace(spec, template=_absolute(spec.template))
        targets = [t.absolute() for t in targets]
    results = [None] * len(targets)
    template_mesh = meshfiles.load_mesh(spec.template, spec.axes) if resume else None
    pending = []
    for k, target in enumerate(targets):
        if resume and is_complete(target, spec.template, template_mesh):
            results[k] = TargetResult(target.target, target.out, SKIPPED)
            on_result(results[k])
            continue
        try:
            _check_client_outputs(target, spec)
        except InputError as exc:
            results[k] = TargetResult(target.target, target.out, FAILED, 2, f"error: {exc}")
            on_result(results[k])
            continue
        pending.append(k)
    if pending:
        work = [targets[k] for k in pending]
        try:
            with contextlib.closing(runner.run(spec, work)) as finished:
                for j, result in finished:
                    k = pending[j]
                    results[k] = _settle(result, targets[k], spec)
                    on_result(results[k])
        finally:
            if not spec.gather:  # what a killed worker left; no task of ours writes now
                for k in pending:
                    remove_leftovers(targets[k].out)
    return results


def check_batch_report(path):
    """Refuse a batch report path before the work (a .json; its CSV goes beside it).

    Returns
    -------
    str
        The CSV's path.
    """
    check_output(path, "--batch-report", suffixes=(".json",))
    return os.path.splitext(path)[0] + ".csv"


def write_batch_report(path, results, **about):
    """Write the batch report: ``path`` (JSON: ``about``, the counts and one
    row per target) and a CSV of the rows beside it (``.csv`` for ``.json``).

    Parameters
    ----------
    path : str
    results : list of TargetResult
    **about
        What the run was (template, scheduler, workers, wall_seconds, ...).

    Returns
    -------
    str
        The CSV's path.
    """
    csv_path = check_batch_report(path)
    rows = [r.row() for r in results]
    counts = {status: sum(r.status == status for r in results)
              for status in (DONE, SKIPPED, FAILED)}
    write_json(path, {**about, "finished": datetime.datetime.now(datetime.timezone.utc)
                      .isoformat(timespec="seconds"), "counts": counts, "targets": rows},
               indent=1)
    with atomic.open_replacing(csv_path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=REPORT_FIELDS)
        writer.writeheader()
        writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)
    return csv_path
