"""A real ``erodem sweep`` on a local Dask cluster of 2 workers, SIGTERM to its whole process
group (what a batch scheduler sends at its time limit) while both runs are running (issue 25
item 2): each worker's run stops at an exchange with a checkpoint, the sweep records both as
``interrupted`` (not failed) and exits 143; ``--resume`` continues them from their
checkpoints to completed runs.

Two 36-grain runs of 6 ms (300 exchanges); ~40 s in all on 2 cores.

The signal goes once both runs have passed 1.5 ms. On a loaded machine one run can start
seconds after the other (its worker busy, a cache being read) and be near its end by then
(seen once in CI, 2026-12-25: one run had finished). So a run that was within
END_MARGIN_S of its end at the signal may be ``ok``; every other run must be ``interrupted``,
and the one behind always is.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from erodem.sweep.results import read_rows
from tests.examples.small_runs import FILE_SCENARIO, specimen_file

DURATION_S = 6e-3
SIGNAL_AFTER_S = 1.5e-3
START_TIMEOUT_S = 240
STOP_TIMEOUT_S = 180
#: a run this close to its end at the signal [s] may finish before the signal reaches it (25
#: exchanges, ~1 s of wall time; a signal arrives within milliseconds)
END_MARGIN_S = 0.5e-3


def _erodem(*args):
    return [sys.executable, "-m", "erodem.cli", *map(str, args)]


def _series_time(run_dir):
    csv = run_dir / "timeseries.csv"
    if not csv.exists():
        return -1.0
    lines = csv.read_text().splitlines()
    try:
        return float(lines[-1].split(",")[0]) if len(lines) > 1 else -1.0
    except ValueError:  # a line being written
        return -1.0


def test_sigterm_to_a_sweep_records_its_runs_interrupted_and_resume_finishes_them(tmp_path):
    specimen_file(tmp_path)
    (tmp_path / "base.toml").write_text(FILE_SCENARIO.replace("DURATION", repr(DURATION_S))
                                        .replace("threads = 1\n", ""))
    sweep = tmp_path / "sweep.toml"
    sweep.write_text('base = "base.toml"\nreplicates = 2\nthreads_per_run = 1\n')
    out = tmp_path / "out"
    cmd = _erodem("sweep", sweep, "-o", out, "--workers", 2, "--no-progress")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        runs = [out / "runs" / "p000-1", out / "runs" / "p000-2"]
        while min(_series_time(r) for r in runs) < SIGNAL_AFTER_S:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the runs did not start in time"
            time.sleep(0.1)
        at_signal = [_series_time(r) for r in runs]
        os.killpg(proc.pid, signal.SIGTERM)  # the client and both workers
        _, err = proc.communicate(timeout=STOP_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 128 + signal.SIGTERM, err
    rows = {r["seed"]: r["status"] for r in read_rows(out / "results.csv")}
    assert sorted(rows) == ["1", "2"], rows  # both recorded
    assert min(at_signal) < DURATION_S - END_MARGIN_S  # (the wait above makes it ~1.5 ms)
    statuses = [rows[r.name.rsplit("-", 1)[1]] for r in runs]  # run folder p000-<seed>
    for r, t, status in zip(runs, at_signal, statuses):
        summary = json.loads((r / "summary.json").read_text())
        if t < DURATION_S - END_MARGIN_S:  # running at the signal: stopped there
            assert status == "interrupted", (rows, at_signal)
        if status == "interrupted":
            assert summary["status"] == "interrupted" and summary["simulated_time_s"] < DURATION_S
        else:
            assert status == "ok" and summary["status"] == "completed", (rows, at_signal)
    assert "interrupted" in (out / "report.md").read_text()

    done = subprocess.run(_erodem("sweep", sweep, "-o", out, "--resume", "--workers", 2, "--no-progress"),
                          capture_output=True, text=True, timeout=START_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    assert sorted(r["status"] for r in read_rows(out / "results.csv")) == ["ok", "ok"]
    for r, status in zip(runs, statuses):
        summary = json.loads((r / "summary.json").read_text())
        assert summary["status"] == "completed" and summary["simulated_time_s"] == pytest.approx(DURATION_S)
        if status == "interrupted":
            assert "resumed from t =" in (r / "run.log").read_text()
