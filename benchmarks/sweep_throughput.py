"""Sweep throughput: runs per hour on a local Dask cluster against the same runs one after
another, and the scheduling overhead per task.

Run:  python benchmarks/sweep_throughput.py [--runs 8] [--workers 2] [--duration 0.02]
                                            [--noop-tasks 200]

Prints plain ``key: value`` lines. The runs are tiny seepage runs (~220 grains, 3 mm / 1 mm
in a 12 mm cylinder, one Numba thread each) of one specimen packed beforehand, so that
both ways time the same work:

- **sequential**: :func:`erodem.sweep.tasks.run_point` called in this process, one run
  after another (Numba's compiled kernels loaded once);
- **Dask**: :func:`erodem.sweep.run_sweep` on a ``LocalCluster`` of ``--workers``
  single-threaded worker processes (the cluster's start and each worker's loading of the
  compiled kernels included, as a user sees it).

The overhead per task is measured two ways: the sweep's worker time not spent inside
its tasks, ``(workers x wall - sum of task times) / runs`` (cluster start, kernel loading,
scheduling and the idle tail), and the wall time per task of a sweep of ``--noop-tasks``
runs that do nothing (scheduling, the results row and its fsync, the progress bar).
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

#: the benchmark's base scenario (the example test's tiny scenario, loading a specimen file)
BASE = """
name = "sweep benchmark"
seed = 1

[sample]
file = "specimen.h5"
container = {{ diameter = 0.012, height = 0.008 }}
grading = [ {{ diameter = 3.0e-3, mass_fraction = 0.8 }}, {{ diameter = 1.0e-3, mass_fraction = 0.2 }} ]
density = 2650.0
porosity = 0.45

[dem]
timestep = 2e-7
effective_modulus = 1e8
stiffness_ratio = 1.25
friction = 0.5
wall_friction = 0.5

[fluid]
cell_size = 4e-3
headroom = 0.008

[coupling]
interval = 100

[loading]
gradient = {{ kind = "steps", start = 0.5, step = 0.5, period = {period} }}
duration = {duration}

[output]
interval = 1e-3
snapshot_interval = {duration}
checkpoint_interval = {duration}
"""
#: the packing of the benchmark's specimen (short: it only has to be the same for both)
PACK_TABLE = ("packing = { max_steps = 20000, deposition_steps = 20000, compaction_steps = 10000, "
              "stage_steps = 500 }")
#: gradient steps per run
GRADIENT_STEPS = 4
SECONDS_PER_HOUR = 3600.0


def noop_run(task, specimen):
    """A task that does nothing but return a row (for the scheduling overhead)."""
    return {"point": task["point"], "seed": task["seed"], "status": "ok", "initiation_gradient": None,
            "skeleton_deformation_gradient": None, "final_mass_loss_percent": None,
            "wall_time_s": 0.0, "worker": "noop", "error": ""}


def _pack(work: Path, base_text: str) -> float:
    from erodem.config.scenario import parse_scenario_text
    from erodem.specimen import DemSettings, SampleSpec, generate
    from erodem.specimen.io import save_specimen

    text = base_text.replace('file = "specimen.h5"', PACK_TABLE)
    sc = parse_scenario_text(text)
    t0 = time.perf_counter()
    spec = SampleSpec.from_scenario(sc.to_toml_dict())
    dem = DemSettings(timestep=sc.dem.timestep, effective_modulus=sc.dem.effective_modulus,
                      stiffness_ratio=sc.dem.stiffness_ratio, friction=sc.dem.friction,
                      wall_friction=sc.dem.wall_friction)
    save_specimen(generate(spec, dem=dem, threads=1), work / "specimen.h5")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=8, help="runs in the sweep")
    ap.add_argument("--workers", type=int, default=2, help="local Dask workers")
    ap.add_argument("--duration", type=float, default=0.02, help="simulated time per run [s]")
    ap.add_argument("--noop-tasks", type=int, default=200, help="no-op tasks for the overhead")
    ap.add_argument("--keep", action="store_true", help="keep the work folder")
    args = ap.parse_args()

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import dask
    import distributed

    from erodem.sweep import load_sweep, run_sweep
    from erodem.sweep.tasks import run_point

    work = Path(tempfile.mkdtemp(prefix="erodem-sweep-bench-"))
    base_text = BASE.format(duration=args.duration, period=args.duration / GRADIENT_STEPS)
    (work / "base.toml").write_text(base_text)
    pack_s = _pack(work, base_text)
    names = ", ".join(f'"run-{k}"' for k in range(args.runs))
    (work / "sweep.toml").write_text(f'base = "base.toml"\nreplicates = 1\n[grid]\nname = [{names}]\n')
    spec = load_sweep(work / "sweep.toml")

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} at the start")
    print(f"dask: {dask.__version__}, distributed: {distributed.__version__}")
    print(f"runs: {args.runs} x {args.duration:g} s simulated, 1 thread each; specimen packed once "
          f"in {pack_s:.1f} s (not timed below)")

    seq_dir = work / "sequential"
    t0 = time.perf_counter()
    seq_times = []
    for t in spec.tasks:
        payload = {"point": t.point, "seed": t.seed, "run_dir": str(seq_dir / t.run_id),
                   "scenario_text": t.scenario_text, "doc": t.doc, "base_dir": str(spec.base_dir)}
        row = run_point(payload, None)
        assert row["status"] == "ok", row["error"]
        seq_times.append(row["wall_time_s"])
    seq = time.perf_counter() - t0
    print(f"sequential: {seq:.1f} s wall, {args.runs / seq * SECONDS_PER_HOUR:.0f} runs/h "
          f"(first run {seq_times[0]:.2f} s, the others {sum(seq_times[1:]) / max(1, len(seq_times) - 1):.2f} s each)")

    outcome = run_sweep(spec, work / "dask", workers=args.workers, progress=False,
                        dashboard_address=None, echo=lambda *_: None)
    assert outcome.ok == args.runs, f"{outcome.failed} runs failed"
    wall = outcome.wall_time_s
    busy = sum(outcome.task_times_s)
    print(f"dask, {args.workers} workers: {wall:.1f} s wall, {args.runs / wall * SECONDS_PER_HOUR:.0f} runs/h, "
          f"speed-up {seq / wall:.2f} x over sequential")
    print(f"dask worker time outside the tasks: {(args.workers * wall - busy) / args.runs:.2f} s per run "
          f"(cluster start, kernel loading, scheduling, idle tail; tasks took {busy / args.runs:.2f} s each)")

    (work / "noop.toml").write_text(f'base = "base.toml"\nreplicates = {args.noop_tasks}\n')
    noop_spec = load_sweep(work / "noop.toml")
    t0 = time.perf_counter()
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        started = time.perf_counter() - t0
        t1 = time.perf_counter()
        run_sweep(noop_spec, work / "noop", client=client, progress=False, runner=noop_run,
                  echo=lambda *_: None)
        per = (time.perf_counter() - t1) / args.noop_tasks
    print(f"scheduling overhead: {1e3 * per:.1f} ms per task ({args.noop_tasks} no-op tasks on "
          f"{args.workers} workers, results row and fsync included); local cluster start {started:.1f} s")
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")
    if args.keep:
        print(f"work folder: {work}")
    else:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
