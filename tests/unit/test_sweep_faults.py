"""Fault handling on a real Dask LocalCluster, with stand-in runs (milliseconds each):

- a run that raises is retried by Dask ``retries`` times, then recorded as failed with
  its error, and the sweep goes on;
- a run whose worker dies every time ends as Dask's KilledWorker after
  ``distributed.scheduler.allowed-failures``, recorded as failed;
- the sweep process killed half way: ``--resume`` runs exactly the missing runs, and
  every (point, seed) has one row, whatever was torn;
- a sweep file with a bad key is refused before any cluster or folder exists.
"""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import dask
import pytest

from erodem.cli import main
from erodem.sweep import load_sweep, run_sweep
from erodem.sweep.results import read_rows
from tests.unit.test_sweep_spec import TINY_BASE, write_sweep

#: seconds a stand-in run that kills its worker waits first (the other runs finish by then)
DIE_DELAY_S = 1.0
#: seconds each stand-in run of the interrupted sweep takes
SLOW_RUN_S = 0.4

# the stand-in runs load a specimen file, so that nothing is packed
FILE_BASE = TINY_BASE.replace('[sample]\n', '[sample]\nfile = "specimen.h5"\n').replace(
    "packing = {", "# packing = {")


def stub_run(task, specimen):
    """A stand-in for erodem.sweep.tasks.run_point, chosen by the scenario name:
    "ok" returns initiation gradient 0.5 x seed, "raise" raises, "die" kills its worker,
    "slow" sleeps first. Each call appends a line to the run folder's attempts.log."""
    run_dir = Path(task["run_dir"])
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / "attempts.log", "a") as fh:
        fh.write(f"{os.getpid()}\n")
    kind = task["doc"]["name"]
    if kind == "raise":
        raise OSError("disk on fire")
    if kind == "die":
        time.sleep(DIE_DELAY_S)
        os._exit(1)
    if kind == "slow":
        time.sleep(SLOW_RUN_S)
    return {"point": task["point"], "seed": task["seed"], "status": "ok",
            "initiation_gradient": 0.5 * task["seed"], "skeleton_deformation_gradient": 1.0,
            "final_mass_loss_percent": 0.0, "wall_time_s": 0.0, "worker": "stub", "error": ""}


def _file_sweep(tmp_path, body):
    (tmp_path / "specimen.h5").write_bytes(b"")  # only its existence is checked up front
    return load_sweep(write_sweep(tmp_path, body, base=FILE_BASE))


def _attempts(out, run_id):
    return (out / "runs" / run_id / "attempts.log").read_text().splitlines()


def test_a_raising_run_is_retried_by_dask_then_recorded_and_the_sweep_goes_on(tmp_path):
    spec = _file_sweep(tmp_path, 'replicates = 2\n[[points]]\nname = "ok"\n[[points]]\nname = "raise"\n')
    out = tmp_path / "out"
    outcome = run_sweep(spec, out, workers=2, retries=1, progress=False, dashboard_address=None,
                        runner=stub_run, echo=lambda *_: None)
    rows = read_rows(out / "results.csv")
    by = {(r["point"], r["seed"]): r for r in rows}
    assert sorted(by) == [("p000", "1"), ("p000", "2"), ("p001", "1"), ("p001", "2")]
    assert [by["p000", s]["status"] for s in ("1", "2")] == ["ok", "ok"]
    assert [by["p000", s]["initiation_gradient"] for s in ("1", "2")] == ["0.5", "1.0"]
    for s in ("1", "2"):
        assert by["p001", s]["status"] == "failed"
        assert by["p001", s]["error"] == "OSError: disk on fire (after 1 retries)"
        assert len(_attempts(out, f"p001-{s}")) == 2  # the try and its one retry
    assert (outcome.ok, outcome.failed) == (2, 2)
    summary = {r["point"]: r for r in read_rows(out / "summary.csv")}
    assert summary["p000"]["initiation_gradient_mean"] == "0.75"
    assert (summary["p000"]["initiation_gradient_ci95_low"],
            summary["p000"]["initiation_gradient_ci95_high"]) == ("0.5", "1.0")
    assert (summary["p001"]["runs_failed"], summary["p001"]["runs_ok"]) == ("2", "0")
    # --resume skips finished runs, failed ones included; --retry-failed runs those again
    again = run_sweep(spec, out, resume=True, progress=False, runner=stub_run, echo=lambda *_: None)
    assert again.submitted == 0 and len(read_rows(out / "results.csv")) == 4
    retried = run_sweep(spec, out, resume=True, retry_failed=True, workers=1, retries=0, progress=False,
                        dashboard_address=None, runner=stub_run, echo=lambda *_: None)
    assert retried.submitted == 2 and len(read_rows(out / "results.csv")) == 4
    assert len(_attempts(out, "p001-1")) == 3
    assert "(after 0 retries)" in read_rows(out / "results.csv")[-1]["error"]


def test_a_sweep_without_a_dashboard_takes_no_fixed_port(tmp_path):
    """dashboard_address=None: Dask's HTTP server on a free port, not 8787. With 8787 taken
    (here by this test; in the suite by a parallel test's cluster) Dask warned "Port 8787 is
    already in use" and tornado leaked the socket that failed to bind, failing a later test
    under the suite's ``error`` filter (2026-12-25). Any such warning fails this test."""
    spec = _file_sweep(tmp_path, 'replicates = 1\n[[points]]\nname = "ok"\n')
    held = socket.socket()
    try:
        held.bind(("", 8787))
        held.listen()
    except OSError:  # taken already (a dashboard on this machine): the case itself
        pass
    try:
        outcome = run_sweep(spec, tmp_path / "out", workers=1, progress=False, dashboard_address=None,
                            runner=stub_run, echo=lambda *_: None)
    finally:
        held.close()
    assert (outcome.ok, outcome.failed) == (1, 0)


def test_a_run_whose_worker_dies_each_time_ends_as_killed_worker_and_the_sweep_goes_on(tmp_path):
    spec = _file_sweep(tmp_path, 'replicates = 1\n[[points]]\nname = "ok"\n[[points]]\nname = "die"\n')
    out = tmp_path / "out"
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        outcome = run_sweep(spec, out, workers=2, progress=False, dashboard_address=None,
                            runner=stub_run, echo=lambda *_: None)
    by = {r["point"]: r for r in read_rows(out / "results.csv")}
    assert by["p000"]["status"] == "ok"
    assert by["p001"]["status"] == "failed"
    assert by["p001"]["error"].startswith("its worker died on every try")
    assert "on 2 different workers" in by["p001"]["error"]  # Dask's KilledWorker message
    assert len(_attempts(out, "p001-1")) == 2  # allowed-failures = 1: rerun once on another worker
    assert (outcome.ok, outcome.failed) == (1, 1)


INTERRUPTED = """
import sys
from erodem.sweep import load_sweep, run_sweep
from tests.unit.test_sweep_faults import stub_run
run_sweep(load_sweep(sys.argv[1]), sys.argv[2], workers=2, progress=False, dashboard_address=None,
          runner=stub_run)
"""


def test_sweep_killed_half_way_then_resumed_has_every_row_once(tmp_path):
    spec_path = write_sweep(tmp_path, 'replicates = 4\n[grid]\nname = ["slow", "ok"]\n', base=FILE_BASE)
    (tmp_path / "specimen.h5").write_bytes(b"")
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    proc = subprocess.Popen([sys.executable, "-c", INTERRUPTED, str(spec_path), str(out)],
                            start_new_session=True, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    results = out / "results.csv"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if results.exists() and results.read_text().count("\n") >= 3:  # header + 2 rows
                break
            time.sleep(0.05)
        else:
            pytest.fail("the sweep recorded no rows within 60 s")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, mid-sweep
        proc.wait()
    before = read_rows(results)
    assert 2 <= len(before) < 8
    with open(results, "a") as fh:  # and as if it had been killed in the middle of a row
        fh.write("p000,9,slow,o")
    spec = load_sweep(spec_path)
    outcome = run_sweep(spec, out, resume=True, workers=2, progress=False, dashboard_address=None,
                        runner=stub_run, echo=lambda *_: None)
    rows = read_rows(results)
    keys = [(r["point"], r["seed"]) for r in rows]
    assert len(keys) == len(set(keys)) == 8  # complete, nothing duplicated
    assert rows[: len(before)] == before  # the rows written before the kill are kept as they were
    assert outcome.already == len(before) and outcome.submitted == 8 - len(before)
    assert all(r["status"] == "ok" for r in rows)


def test_a_bad_key_is_refused_before_anything_runs(tmp_path, capsys):
    path = write_sweep(tmp_path, '[grid]\n"dem.fricton" = [0.3, 0.5]\n')
    out = tmp_path / "never"
    # an unreachable scheduler: the file is refused before any connection is tried
    rc = main(["sweep", str(path), "-o", str(out), "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "'dem.fricton': unknown key 'fricton' in dem; did you mean 'dem.friction'?" in err
    assert not out.exists()


def test_a_folder_holding_another_sweep_is_refused(tmp_path):
    spec = _file_sweep(tmp_path, 'replicates = 1\n[[points]]\nname = "ok"\n')
    out = tmp_path / "out"
    run_sweep(spec, out, workers=1, progress=False, dashboard_address=None, runner=stub_run,
              echo=lambda *_: None)
    from erodem.sweep import SweepError

    with pytest.raises(SweepError, match="already holds a sweep.*--resume"):
        run_sweep(spec, out, progress=False, runner=stub_run, echo=lambda *_: None)
    other = _file_sweep(tmp_path, 'replicates = 2\n[[points]]\nname = "ok"\n')
    with pytest.raises(SweepError, match="holds a different sweep"):
        run_sweep(other, out, resume=True, progress=False, runner=stub_run, echo=lambda *_: None)


def hold_run_lock(run_dir, seconds):
    """Hold the run-folder lock of erodem.sweep.tasks for ``seconds``; (enter, exit) times."""
    from erodem.sweep.tasks import _run_lock

    with _run_lock(Path(run_dir)):
        t0 = time.monotonic()
        time.sleep(seconds)
        return t0, time.monotonic()


def test_two_tasks_on_one_run_folder_never_overlap(tmp_path):
    # a resumed sweep's task and a still-running task of the killed sweep, on a remote cluster
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=3, threads_per_worker=1, processes=False, dashboard_address=":0") as c, \
            Client(c) as client:
        a = client.submit(hold_run_lock, str(tmp_path / "p000-1"), 0.5, pure=False)
        b = client.submit(hold_run_lock, str(tmp_path / "p000-1"), 0.5, pure=False)
        other = client.submit(hold_run_lock, str(tmp_path / "p001-1"), 0.5, pure=False)
        (a0, a1), (b0, b1), (o0, o1) = client.gather([a, b, other])
    assert a1 <= b0 or b1 <= a0  # one after the other
    assert min(a1, b1) > o0  # another folder's run was not held up


def test_a_sweep_on_a_scheduler_given_by_address(tmp_path, monkeypatch):
    # the scheduler of a cluster started elsewhere (`dask scheduler` + `dask worker`)
    from distributed import LocalCluster

    spec = _file_sweep(tmp_path, 'replicates = 3\n')
    out = tmp_path / "out"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        outcome = run_sweep(spec, out, scheduler=c.scheduler_address, progress=False, runner=stub_run,
                            echo=lambda *_: None)
    assert (outcome.ok, outcome.failed, outcome.submitted) == (3, 0, 3)
    rows = read_rows(out / "summary.csv")
    assert rows[0]["initiation_gradient_mean"] == "1.0"  # 0.5 x seeds 1, 2, 3
    assert rows[0]["initiation_gradient_std"] == "0.5"
    from erodem.sweep import SweepError, runner

    monkeypatch.setattr(runner, "SCHEDULER_CONNECT_TIMEOUT_S", 1)
    with pytest.raises(SweepError, match="cannot reach the scheduler"):
        run_sweep(spec, tmp_path / "out2", scheduler="tcp://127.0.0.1:9", progress=False,
                  runner=stub_run, echo=lambda *_: None)
    # nothing was recorded there, so the same folder is taken again without --resume
    again = run_sweep(spec, tmp_path / "out2", workers=1, progress=False, dashboard_address=None,
                      runner=stub_run, echo=lambda *_: None)
    assert again.ok == 3
