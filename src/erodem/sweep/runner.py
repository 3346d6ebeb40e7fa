"""Run a sweep on Dask (``dask.distributed``): a local cluster, or any scheduler address.

The graph is two kinds of tasks: ``pack-<hash>`` packs one specimen into
``DIR/specimens/<hash>.h5`` (one task per distinct packing input, however many runs
share it), and ``run-<point>-<seed>`` runs one scenario into ``DIR/runs/<point>-<seed>/``,
depending on its specimen's task. Dask does all the scheduling, the retrying and the
bookkeeping of dead workers:

- an exception raised by a task is retried ``retries`` times (``Client.submit(retries=)``);
- a task whose worker dies is rescheduled on another worker until more than
  ``distributed.scheduler.allowed-failures`` workers (Dask's default: 3) have died while
  it was assigned to them, then fails with ``KilledWorker``. It is the scheduler's
  setting: for the local cluster the Dask configuration of this process
  (``DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES=5``), for a remote scheduler its own.

Either way a task that finally fails is recorded as a ``failed`` row with its error,
and the sweep goes on. The client appends one row to ``DIR/results.csv`` as each run
finishes (:mod:`erodem.sweep.results`), then writes ``summary.csv`` and ``report.md``.

The sweep folder must be visible at the same path on every worker (a shared file
system, as on any cluster): the workers write the run folders and the specimen cache.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import signal
import socket
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from erodem.sweep import tasks as _tasks
from erodem.sweep.errors import SweepError, SweepFailed
from erodem.sweep.results import STATUS_FAILED, STATUS_INTERRUPTED, STATUS_OK, ResultsTable, read_rows
from erodem.sweep.spec import SweepSpec

#: retries of a task that raised before it is recorded as failed
DEFAULT_RETRIES = 2
#: dashboard of the local cluster (Dask's port; a free one when another cluster holds it)
DEFAULT_DASHBOARD_ADDRESS = ":8787"
#: seconds to wait for a scheduler given by address
SCHEDULER_CONNECT_TIMEOUT_S = 30
#: characters of the folder token in task keys (two sweeps on one scheduler never share a key)
KEY_TOKEN_CHARS = 8

RESULTS = "results.csv"
SUMMARY = "summary.csv"
REPORT = "report.md"
SWEEP_RECORD = "sweep.json"
#: what ``--overwrite`` removes from a sweep folder (the specimen cache stays: its entries
#: are named by the hash of their packer's inputs, so a new sweep reuses only equal ones)
SWEEP_FILES = (RESULTS, SUMMARY, REPORT, SWEEP_RECORD, "sweep.toml", "runs", "figures")
#: seconds the sweep waits for its interrupted runs to write their checkpoints and rows
INTERRUPT_WAIT_S = 600
#: tasks the local cluster's scheduler sends a worker per thread (a run is long: no queue)
WORKER_SATURATION = 1.0


class SweepInterrupted(Exception):
    """A SIGTERM or SIGINT reached the sweep; its running runs were stopped at an exchange
    (checkpoints written, rows ``interrupted``) and ``--resume`` continues it."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


@dataclass
class SweepOutcome:
    """What a sweep did."""

    out_dir: Path
    runs: int  # runs in the sweep
    already: int  # runs already in results.csv when it started (--resume)
    submitted: int  # runs submitted to Dask this time
    ok: int  # rows with status ok (all sessions)
    failed: int  # rows with status failed (all sessions)
    specimens_packed: int  # specimens packed this time (cache misses)
    wall_time_s: float
    dashboard: str | None = None
    task_times_s: list = field(default_factory=list)  # worker-side wall time of each task run now

    @property
    def results(self) -> Path:
        return self.out_dir / RESULTS

    @property
    def summary(self) -> Path:
        return self.out_dir / SUMMARY

    @property
    def report(self) -> Path:
        return self.out_dir / REPORT


def default_workers(threads_per_run: int) -> int:
    """Local workers: the machine's cores / threads per run (at least 1)."""
    return max(1, (os.cpu_count() or 1) // threads_per_run)


def run_sweep(spec: SweepSpec, out_dir: str | Path, *, workers: int | None = None,
              scheduler: str | None = None, client=None, resume: bool = False,
              retry_failed: bool = False, retries: int = DEFAULT_RETRIES, progress: bool = True,
              dashboard_address: str | None = DEFAULT_DASHBOARD_ADDRESS, runner=None,
              echo=print, overwrite: bool = False) -> SweepOutcome:
    """Run the sweep ``spec`` into ``out_dir`` and aggregate it.

    Parameters
    ----------
    spec : SweepSpec
        A validated sweep (:func:`erodem.sweep.load_sweep`).
    out_dir : path
        The sweep folder: ``results.csv``, ``summary.csv``, ``report.md``, ``runs/``,
        ``specimens/``, ``figures/``, ``sweep.json``.
    workers : int, optional
        Workers of the local cluster (default: cores / ``threads_per_run``).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``) instead of a local cluster.
    client : distributed.Client, optional
        An existing client to use (it is left open).
    resume : bool
        Continue the sweep in ``out_dir``: runs with a row in ``results.csv`` are skipped.
    retry_failed : bool
        With ``resume``: drop the ``failed`` rows first and run those again.
    retries : int
        Retries of a task that raised an exception (a task whose worker died is
        rescheduled by Dask's ``distributed.scheduler.allowed-failures``).
    progress : bool
        A progress bar over the runs.
    dashboard_address : str or None
        Dashboard of the local cluster (None: no dashboard, and no fixed port taken).
    runner : callable, optional
        The task function (default :func:`erodem.sweep.tasks.run_point`); it must be
        importable on the workers and have its signature and result.
    echo : callable
        Where the status lines go.
    overwrite : bool
        Replace the sweep the folder holds (:data:`SWEEP_FILES` are removed first; the
        specimen cache stays).

    Raises
    ------
    SweepError
        The folder holds a sweep and neither ``resume`` nor ``overwrite`` was given, holds
        another sweep, or the options cannot be used (nothing is run).
    SweepInterrupted
        A SIGTERM or SIGINT stopped the sweep: its running runs stopped at an exchange with
        a checkpoint, recorded ``interrupted``; ``resume`` continues them.
    SweepFailed
        The sweep itself failed (the scheduler was lost); the rows so far are kept.
    """
    start = time.perf_counter()
    out = Path(out_dir)
    if retries < 0:
        raise SweepError(f"retries = {retries}: must be >= 0")
    if workers is not None and workers < 1:
        raise SweepError(f"--workers = {workers}: must be >= 1")
    if scheduler is not None and workers is not None:
        raise SweepError("--workers sets the size of the local cluster; a scheduler given by "
                         "--scheduler has its own workers (start them with `dask worker`)")
    if retry_failed and not resume:
        raise SweepError("--retry-failed continues a sweep: give it with --resume")
    if resume and overwrite:
        raise SweepError("--resume continues the sweep in the folder, --overwrite replaces it: give one")
    if overwrite:
        _clear_sweep(out)
    _prepare_folder(out, spec, resume)
    table = ResultsTable(out / RESULTS, spec.keys).open()
    interrupted = None
    try:
        stopped = table.drop(STATUS_INTERRUPTED)  # continued from their checkpoints
        if stopped:
            echo(f"erodem sweep: {stopped} interrupted run(s) continue from their checkpoints")
        if retry_failed:
            dropped = table.drop(STATUS_FAILED)
            if dropped:
                echo(f"erodem sweep: {dropped} failed run(s) will be run again")
        pending = [t for t in spec.tasks if not table.done(t.point, t.seed)]
        already = len(spec.tasks) - len(pending)
        packed, dashboard, times = 0, None, []
        if pending:
            try:
                packed, dashboard, times = _execute(spec, out, pending, table, already,
                                                    workers=workers, scheduler=scheduler, client=client,
                                                    retries=retries, progress=progress,
                                                    dashboard_address=dashboard_address,
                                                    runner=runner or _tasks.run_point, echo=echo)
            except SweepInterrupted as err:
                interrupted = err
        else:
            echo(f"erodem sweep: all {len(spec.tasks)} runs are already in {out / RESULTS}")
    finally:
        table.close()
    rows = read_rows(out / RESULTS)
    aggregate(spec, out, rows)
    if interrupted is not None:
        raise interrupted
    return SweepOutcome(out_dir=out, runs=len(spec.tasks), already=already, submitted=len(pending),
                        ok=sum(r["status"] == STATUS_OK for r in rows),
                        failed=sum(r["status"] == STATUS_FAILED for r in rows),
                        specimens_packed=packed, wall_time_s=time.perf_counter() - start,
                        dashboard=dashboard, task_times_s=times)


def aggregate(spec: SweepSpec, out: Path, rows: list[dict] | None = None) -> None:
    """Write ``summary.csv`` and ``report.md`` from ``results.csv``."""
    from erodem.sweep.report import write_report
    from erodem.sweep.stats import summarise, write_summary

    rows = read_rows(out / RESULTS) if rows is None else rows
    summary = summarise(rows, {p.id: p.values for p in spec.points}, spec.keys)
    write_summary(out / SUMMARY, summary, spec.keys)
    write_report(out, spec, rows, summary)


# ------------------------------------------------------------------ folder
def _prepare_folder(out: Path, spec: SweepSpec, resume: bool) -> None:
    record = out / SWEEP_RECORD
    desc = spec.describe()
    recorded = (out / RESULTS).exists() and bool(read_rows(out / RESULTS))
    if record.exists() and recorded:  # a folder without a recorded run holds nothing to lose
        try:
            old = json.loads(record.read_text())
        except (OSError, ValueError):
            old = {}
        if not resume:
            rows = read_rows(out / RESULTS)
            counts = ", ".join(f"{sum(r['status'] == st for r in rows)} {st}"
                               for st in (STATUS_OK, STATUS_FAILED, STATUS_INTERRUPTED))
            when = time.strftime("%Y-%m-%d %H:%M", time.localtime((out / RESULTS).stat().st_mtime))
            raise SweepError(f"{out} already holds a sweep ({len(rows)} run(s) recorded: {counts}; "
                             f"last recorded {when}). Give --resume to continue it, --overwrite to "
                             f"replace it (its runs are removed first; the specimen cache stays), "
                             f"or another -o folder")
        if old.get("fingerprint") != desc["fingerprint"]:
            raise SweepError(
                f"--resume: {out} holds a different sweep (its runs' scenarios differ from "
                f"{spec.path} with base {spec.base_path}); choose another -o folder"
            )
    elif recorded and not record.exists():
        raise SweepError(f"{out} has a {RESULTS} but no {SWEEP_RECORD}: not a sweep folder of "
                         f"this version; choose another -o folder")
    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
        (out / "specimens").mkdir(exist_ok=True)
        tmp = out / f".{SWEEP_RECORD}.tmp"
        tmp.write_text(json.dumps(desc, indent=2, default=str))
        os.replace(tmp, record)
        (out / "sweep.toml").write_text(spec.text)
    except OSError as err:
        raise SweepError(f"-o {out}: cannot write the sweep folder: {err}") from None


def _clear_sweep(out: Path) -> None:
    """Remove a sweep's files (:data:`SWEEP_FILES`) from ``out``; the rest stays."""
    for name in SWEEP_FILES:
        p = out / name
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        elif p.exists() or p.is_symlink():
            p.unlink()


# ------------------------------------------------------------------ signals
class _ClientSignals:
    """In the sweep's own process (main thread): the first SIGTERM/SIGINT raises
    :class:`SweepInterrupted` where the client waits; the handlers the process had are
    back from then on, so a second signal ends it at once."""

    def __init__(self):
        self._previous = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.restore()
        raise SweepInterrupted(signum)

    def restore(self):
        for sig, old in self._previous.items():
            signal.signal(sig, old)
        self._previous = {}

    def __exit__(self, *exc):
        self.restore()


def _stop_runs(c, futures, table, spec, signum, echo) -> None:
    """Ask every worker to stop its runs at the next exchange, cancel the runs not started,
    and record the rows of the stopped ones (``interrupted``) and of those that had ended
    (``ok`` or ``interrupted``) as they come."""
    from distributed import as_completed

    try:
        c.run(_tasks.request_stop, signum)
        states = c.run_on_scheduler(_task_states, keys=list(futures))
    except Exception:  # the cluster is going away with the signal: nothing more to record
        return
    # the scheduler's word, not the client's: a run its worker stopped within an exchange of
    # the signal is already done on the scheduler while the client's future may still read
    # "pending". Cancelling by the client's status lost such a run's row (seen in CI,
    # 2026-12-25); and a run that had ended before the signal was recorded by nobody before
    # the finished ones were looked for here (2026-12-24)
    started, not_started = [], []
    for f, _ in futures.values():
        (not_started if states.get(f.key, "released") in _NOT_STARTED else started).append(f)
    c.cancel(not_started)
    running = sum(states.get(f.key) == "processing" for f in started)
    echo(f"erodem sweep: interrupted by {signal.Signals(signum).name}: stopping {running} "
         f"running run(s) at their next exchange")
    try:
        for f in as_completed(started, timeout=INTERRUPT_WAIT_S):
            _record(f, futures[f.key][1], 0, spec, table)
    except Exception:  # a worker that died with the signal, or the wait ran out
        pass


#: scheduler task states of a run no worker has begun: cancelled at a stop
_NOT_STARTED = frozenset({"released", "waiting", "queued", "no-worker"})


def _task_states(dask_scheduler, keys) -> dict:
    """On the scheduler: each key's task state ("processing", "memory", "queued", ...)."""
    return {k: ts.state for k in keys if (ts := dask_scheduler.tasks.get(k)) is not None}


# ------------------------------------------------------------------ Dask
@contextmanager
def _connect(*, workers, scheduler, client, dashboard_address, threads_per_run):
    if client is not None:
        yield client
        return
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            c = Client(scheduler, timeout=SCHEDULER_CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as err:
            raise SweepError(f"--scheduler {scheduler}: cannot reach the scheduler: {err}") from None
        try:
            yield c
        finally:
            c.close()
        return
    n = workers or default_workers(threads_per_run)
    # one run per worker at a time: Dask's default saturation (1.1) hands a one-thread worker
    # two runs, so a worker that connects a little late can sit idle while another holds the
    # second run queued behind its first
    with dask.config.set({"distributed.scheduler.worker-saturation": WORKER_SATURATION}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               **_dashboard_options(dashboard_address))
    try:
        c = Client(cluster)
        try:
            yield c
        finally:
            c.close()
    finally:
        cluster.close()


def _dashboard_options(address: str | None) -> dict:
    """LocalCluster options for a dashboard at ``address``, or for none: Dask's scheduler
    serves HTTP (health, metrics) even without a dashboard, by default on 8787, so "none"
    is no dashboard on a free port. Not 8787: a second cluster (another sweep, a parallel
    test) would find it taken, warn, and leak the socket that failed to bind (tornado's
    ``bind_sockets``; under the suite's ``error`` filter a later test failed, 2026-12-25).
    A named port that is taken is replaced by a free one for the same reason (the sweep's
    dashboard line says so)."""
    if address is None:
        return {"dashboard_address": ":0", "scheduler_kwargs": {"dashboard": False}}
    host, port = _host_port(address)
    if port and not _port_free(host, port):  # taken: a free port, without Dask's warning and leak
        return {"dashboard_address": f"{host}:0"}
    return {"dashboard_address": address}


def _host_port(address: str) -> tuple[str, int]:
    """(host, port) of a dashboard address such as ``:8787`` or ``localhost:8787`` (port 0
    when none is named: any free one)."""
    host, _, port = address.rpartition(":")
    return host, int(port) if port.isdigit() else 0


def _port_free(host: str, port: int) -> bool:
    """Whether a TCP server could bind ``host:port`` now (the check Dask's server makes,
    SO_REUSEADDR as tornado sets it)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _execute(spec, out, pending, table, already, *, workers, scheduler, client, retries,
             progress, dashboard_address, runner, echo):
    """Submit the pending runs (and the packings they need) and record each as it finishes.

    Returns (specimens packed, dashboard address or None, worker time of each ok run [s]).
    """
    from distributed import as_completed
    from tqdm import tqdm

    token = hashlib.sha256(str(out.resolve()).encode()).hexdigest()[:KEY_TOKEN_CHARS]
    hashes = {t.specimen_hash for t in pending if t.specimen_hash is not None}
    cached = {h for h in hashes if (out / "specimens" / f"{h}.h5").exists()}
    with _ClientSignals(), _connect(workers=workers, scheduler=scheduler, client=client,
                                               dashboard_address=dashboard_address,
                                               threads_per_run=spec.threads_per_run) as c:
        try:
            c.run(_tasks.install_interrupts)  # a signal to a worker stops its run at an exchange
        except Exception:
            pass  # a worker that cannot take them still runs; a signal then ends its run at once
        dashboard = _dashboard(c)
        n_workers = len(c.scheduler_info().get("workers", {}))
        echo(f"erodem sweep: {len(spec.tasks)} runs ({len(spec.points)} point(s) x {spec.replicates} "
             f"replicate(s)), {already} already done, {len(pending)} to run; "
             f"{len(hashes) - len(cached)} specimen(s) to pack, {len(cached)} cached; "
             f"{n_workers} worker(s)" + ("" if n_workers else
                                        " (the tasks wait until `dask worker` connects one)"))
        hint = ""
        if dashboard and scheduler is None and client is None:
            wanted = _host_port(dashboard_address)[1] if dashboard_address else 0
            if wanted and f":{wanted}/" not in dashboard:
                hint = f" (port {wanted} was taken: another cluster on this machine?)"
            if importlib.util.find_spec("bokeh") is None:
                hint += " (its plots need `pip install bokeh>=3.1`)"
        echo(f"erodem sweep: Dask dashboard: {dashboard or 'not available'}{hint}")
        packs, futures, times = {}, {}, []
        bar = tqdm(total=len(spec.tasks), initial=already, unit="run", desc="sweep",
                   disable=not progress, dynamic_ncols=True)
        try:
            for t in pending:
                h = t.specimen_hash
                if h is not None and h not in packs:
                    request = {"doc": t.doc, "hash": h, "path": str(out / "specimens" / f"{h}.h5"),
                               "base_dir": str(spec.base_dir)}
                    packs[h] = c.submit(_tasks.pack_specimen, request, key=f"pack-{h}-{token}",
                                        retries=retries, pure=False)
            for t in pending:
                payload = {"point": t.point, "seed": t.seed, "run_dir": str(out / "runs" / t.run_id),
                           "scenario_text": t.scenario_text, "doc": t.doc, "base_dir": str(spec.base_dir)}
                f = c.submit(runner, payload, packs.get(t.specimen_hash), key=f"run-{t.run_id}-{token}",
                             retries=retries, pure=False)
                futures[f.key] = (f, t)
            for f in as_completed([f for f, _ in futures.values()]):
                _, t = futures[f.key]
                row, new = _record(f, t, retries, spec, table)
                if row is None:
                    raise SweepFailed(f"run {t.run_id} was cancelled: the scheduler or the client "
                                      f"was lost; rerun with --resume")
                if new:
                    bar.update(1)
                if row["status"] == STATUS_OK:
                    times.append(float(row["wall_time_s"]))
                bar.set_postfix_str(f"{t.run_id}: {row['status']}", refresh=False)
                f.release()
                del futures[f.key]  # recorded: what is left is what a stop must still record
        except SweepInterrupted as err:  # the runs stop at an exchange; their rows are kept
            _stop_runs(c, futures, table, spec, err.signum, echo)
            raise
        finally:
            bar.close()
        # counted from the cache, not from the pack results: a pack task whose worker
        # died after it finished is recomputed by Dask and then finds its own file
        packed = sum((out / "specimens" / f"{h}.h5").exists() for h in hashes - cached)
    return packed, dashboard, times


def _record(future, task, retries, spec, table) -> tuple[dict | None, bool]:
    """Write the results row of a finished or erred future (:func:`_row_of`, with its point's
    swept values) into ``table``: (the row, whether the table lacked it); (None, False) for a
    cancelled future."""
    row = _row_of(future, task, retries)
    if row is None:
        return None, False
    row.update({k: spec.point(task.point).values.get(k) for k in spec.keys})
    return row, table.append(row)


def _row_of(future, task, retries) -> dict | None:
    """The results row of a finished or erred future (None: it was cancelled)."""
    from concurrent.futures import CancelledError

    from distributed import KilledWorker

    if future.status == "finished":
        return dict(future.result())
    if future.status == "cancelled":
        return None
    try:
        exc = future.exception()
    except CancelledError:
        return None
    if isinstance(exc, KilledWorker):
        why = f"its worker died on every try (distributed.scheduler.allowed-failures): {exc}"
    else:
        why = f"{type(exc).__name__}: {exc} (after {retries} retries)"
    return {"point": task.point, "seed": task.seed, "status": STATUS_FAILED,
            "initiation_gradient": None, "skeleton_deformation_gradient": None,
            "final_mass_loss_percent": None, "wall_time_s": None, "worker": "", "error": why}


def _dashboard(client) -> str | None:
    """The dashboard's address, or None when the scheduler runs none."""
    try:
        if "dashboard" not in client.scheduler_info().get("services", {}):
            return None
        return client.dashboard_link or None
    except (KeyError, AttributeError):
        return None
