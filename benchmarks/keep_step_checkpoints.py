"""Keep a run's checkpoint at the start of each gradient step (issue 23, part (c)).

A run keeps one checkpoint, overwritten every ``checkpoint_interval``. A variant that shares
a run's history up to some step and differs after it (the same ramp with a longer hold from
that step on) can start from the run's state anywhere inside that step's first period. So
this watcher, run beside a long run, copies the run's ``checkpoint.h5`` to
``steps/step-<k>-i<gradient>.checkpoint.h5`` the first time it finds one inside step k. The
steps are the run's own: its ``scenario.resolved.toml``'s ramp (``GradientSchedule``, a
longer hold included). It reads the checkpoint's ``time [s]`` attribute only, copies through
a temporary name (the run writes its checkpoint atomically, so a copy is never half a file)
and never writes into the run's own files.

usage: python benchmarks/keep_step_checkpoints.py RUN_DIR [--poll 120] [--once]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from erodem.config.scenario import load_scenario
from erodem.schedules import GradientSchedule
from erodem.simulation.branch import STEPS_FOLDER  # the folder of a run's kept step checkpoints
from erodem.simulation.outputs import RESOLVED_SCENARIO_FILE


def run_schedule(run_dir: Path) -> GradientSchedule:
    """The ramp of the run in ``run_dir`` (a ``"steps"`` load), from its resolved scenario."""
    schedule = GradientSchedule.from_config(load_scenario(run_dir / RESOLVED_SCENARIO_FILE).loading.gradient)
    if schedule.kind != "steps":
        raise SystemExit(f"{run_dir}: a {schedule.kind!r} load has no steps to keep")
    return schedule


def step_checkpoint_name(schedule: GradientSchedule, k: int) -> str:
    """The name of step k's kept checkpoint: ``step-<k>-i<gradient>.checkpoint.h5``."""
    return f"step-{k}-i{schedule.step_value(k)!r}.checkpoint.h5"


def keep_once(run_dir: Path, schedule: GradientSchedule) -> Path | None:
    """Copy the run's checkpoint if it lies in a step not yet kept; returns the copy."""
    import h5py

    src = run_dir / "checkpoint.h5"
    if not src.exists():
        return None
    with h5py.File(src, "r") as f:
        t = float(f.attrs["time [s]"])
    k = schedule.step_index(t)
    if k < 0:
        return None
    out = run_dir / STEPS_FOLDER / step_checkpoint_name(schedule, k)
    if out.exists():
        return None
    out.parent.mkdir(exist_ok=True)
    tmp = out.with_suffix(".part")
    shutil.copyfile(src, tmp)
    with h5py.File(tmp, "r") as f:  # the copy is the checkpoint read above
        if float(f.attrs["time [s]"]) != t:
            tmp.unlink()
            return None
    tmp.rename(out)
    print(f"{time.strftime('%H:%M:%S')} kept {out.name} (t = {t:.6g} s, {t - schedule.step_start(k):.4g} s "
          f"into the step)", flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--poll", type=float, default=120.0, help="seconds between looks")
    ap.add_argument("--once", action="store_true", help="look once and exit")
    args = ap.parse_args(argv)
    schedule = run_schedule(args.run_dir)
    while True:
        keep_once(args.run_dir, schedule)
        if args.once:
            return 0
        time.sleep(args.poll)


if __name__ == "__main__":
    sys.exit(main())
