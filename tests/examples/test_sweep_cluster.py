"""A real sweep of tiny scenarios on a LocalCluster of 2 workers, one worker killed (SIGKILL)
in the middle of a run: the table is still complete, the killed run resumed from its
checkpoint on another worker and gave exactly the series of its uninterrupted twin,
specimens were packed once per packing input, and ``--resume`` adds nothing.

~220-grain specimens, 8 ms of simulated time per run (~20 s in all on 2 cores with a warm
Numba cache).
"""

import os
import signal
import threading
import time

import pytest

from erodem.sweep import load_sweep, run_sweep
from erodem.sweep.results import read_rows
from tests.unit.test_sweep_spec import TINY_BASE, write_sweep

#: simulated time of each run [s]: long enough (~1-2 s of wall time) to be killed mid-run
DURATION_S = 8e-3
#: seconds to wait for a run to reach its first checkpoint
WAIT_S = 120

BASE = TINY_BASE.replace("duration = 3e-3", f"duration = {DURATION_S}").replace(
    'gradient = { kind = "steps", start = 1.0, step = 1.0, period = 1e-3 }',
    'gradient = { kind = "steps", start = 0.5, step = 0.5, period = 2e-3 }')

# two points that differ only in the name (which enters neither the physics nor the
# specimen): twins, so a killed run can be compared with its uninterrupted twin
SWEEP = """
replicates = 2
threads_per_run = 1
[grid]
name = ["twin-a", "twin-b"]
"""


#: the run-folder lock of a killed worker expires after this (Dask's default 30 s; shorter
#: here so that the retry need not wait for it)
LOCK_LEASE = {"distributed.scheduler.locks.lease-timeout": "3s",
              "distributed.scheduler.locks.lease-validation-interval": "0.5s"}


@pytest.fixture(scope="module")
def cluster():
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set(LOCK_LEASE):
        c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
        client = Client(c)
        yield client
        client.close()
        c.close()


def _victim(out):
    """A run that has written a checkpoint but not finished, and the worker running it."""
    for d in sorted((out / "runs").glob("*")):
        log = d / "attempts.log"
        if (d / "checkpoint.h5").exists() and not (d / "summary.json").exists() and log.exists():
            lines = log.read_text().split()
            return d.name, lines[-1]
    return None


def test_worker_killed_mid_run_table_complete_resume_adds_nothing(tmp_path, cluster):
    spec = load_sweep(write_sweep(tmp_path, SWEEP, base=BASE))
    assert len({t.specimen_hash for t in spec.tasks}) == 2  # 4 runs, one specimen per seed
    out = tmp_path / "out"
    pids = cluster.run(os.getpid)  # worker address -> process id
    result = {}

    def sweep():
        try:
            result["outcome"] = run_sweep(spec, out, client=cluster, progress=False, echo=lambda *_: None)
        except BaseException as err:  # noqa: BLE001 - re-raised in the test thread
            result["error"] = err

    th = threading.Thread(target=sweep)
    th.start()
    deadline = time.monotonic() + WAIT_S
    victim = None
    while victim is None and time.monotonic() < deadline and th.is_alive():
        victim = _victim(out) if (out / "runs").exists() else None
        time.sleep(0.02)
    assert victim is not None, "no run reached a checkpoint"
    run_id, address = victim
    os.kill(pids[address], signal.SIGKILL)
    th.join(WAIT_S)
    assert not th.is_alive() and "error" not in result, result.get("error")
    outcome = result["outcome"]

    rows = read_rows(out / "results.csv")
    keys = sorted((r["point"], r["seed"]) for r in rows)
    assert keys == [("p000", "1"), ("p000", "2"), ("p001", "1"), ("p001", "2")]  # once each
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert outcome.specimens_packed == 2  # packed once per seed, shared by the twins
    assert len(list((out / "specimens").glob("*.h5"))) == 2

    killed = out / "runs" / run_id
    tries = (killed / "attempts.log").read_text().split("\n")
    tries = [t.split()[-1] for t in tries if t]
    assert len(tries) == 2 and tries[0] == address and tries[1] != address  # retried elsewhere
    assert "resumed from t =" in (killed / "run.log").read_text()  # from the checkpoint
    point, seed = run_id.split("-")
    twin = out / "runs" / f"{'p001' if point == 'p000' else 'p000'}-{seed}"
    # the resumed run's series is the uninterrupted twin's, row for row and digit for digit
    assert (killed / "timeseries.csv").read_text() == (twin / "timeseries.csv").read_text()
    by = {(r["point"], r["seed"]): r for r in rows}
    for m in ("initiation_gradient", "skeleton_deformation_gradient", "final_mass_loss_percent"):
        assert by["p000", seed][m] == by["p001", seed][m]

    summary = read_rows(out / "summary.csv")
    assert [r["runs_ok"] for r in summary] == ["2", "2"]
    assert (out / "report.md").exists() and len(list((out / "figures").glob("*.png"))) == 3

    before = (out / "results.csv").read_bytes()
    again = run_sweep(spec, out, resume=True, client=cluster, progress=False, echo=lambda *_: None)
    assert (again.submitted, again.already) == (0, 4)
    assert (out / "results.csv").read_bytes() == before  # resume adds nothing


def test_the_command_line_runs_an_ensemble(tmp_path, capsys):
    """The command line's dashboard wants Dask's 8787. Held here (as another cluster on the
    machine would hold it), the sweep takes a free port and says so: no Dask warning and no
    leaked socket (CI of 2026-12-25 failed on the warning when a parallel test held 8787)."""
    import socket

    from erodem.cli import main

    path = write_sweep(tmp_path, "replicates = 2\n")
    out = tmp_path / "out"
    held = socket.socket()
    try:
        held.bind(("", 8787))
        held.listen()
        ours = True
    except OSError:  # taken already (a dashboard, a parallel test): it may be let go meanwhile
        ours = False
    try:
        rc = main(["sweep", str(path), "-o", str(out), "--workers", "2", "--no-progress"])
    finally:
        held.close()
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "Dask dashboard: http" in text and "2 ok, 0 failed of 2 runs" in text
    assert ours <= ("(port 8787 was taken" in text)
    rows = read_rows(out / "results.csv")
    assert sorted(r["seed"] for r in rows) == ["1", "2"] and all(r["status"] == "ok" for r in rows)
    assert list(rows[0]) == ["point", "seed", "status", "initiation_gradient",
                             "skeleton_deformation_gradient", "final_mass_loss_percent", "wall_time_s",
                             "worker", "error"]
    md = (out / "report.md").read_text()
    assert "over the replicates" in md and "## Grading assessment of each point" in md
    assert len(list((out / "specimens").glob("*.h5"))) == 2  # one per seed
