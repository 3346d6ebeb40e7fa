"""Keep a run's checkpoint at the start of each gradient step (issue 23, part (c)).

A run keeps one checkpoint, overwritten every ``checkpoint_interval``. A variant that shares
a run's history up to some step and differs after it (the same ramp with a longer hold from
that step on) can start from the run's state anywhere inside that step's first period. So
this watcher, run beside a long run, copies the run's ``checkpoint.h5`` to
``steps/step-<k>-i<gradient>.checkpoint.h5`` the first time it finds one inside step k
(``--step-every`` seconds of simulated time a step, after a rest of ``--rest``). It reads
the checkpoint's ``time [s]`` attribute only, copies through a temporary name (the run
writes its checkpoint atomically, so a copy is never half a file) and never writes into the
run's own files.

usage: python benchmarks/keep_step_checkpoints.py RUN_DIR --rest 0.3 --step-every 0.1
       [--start 0.1 --step 0.1] [--poll 120] [--once]
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import time
from decimal import Decimal
from pathlib import Path

#: a checkpoint time this close above a step's start counts as inside that step [s]
STEP_TOLERANCE_S = 1e-9


def step_of(t: float, rest: float, every: float) -> int:
    """The step index holding time ``t`` [s] (-1 in the rest)."""
    return math.floor((t - rest) / every + STEP_TOLERANCE_S)


def keep_once(run_dir: Path, rest: float, every: float, start: float, step: float) -> Path | None:
    """Copy the run's checkpoint if it lies in a step not yet kept; returns the copy."""
    import h5py

    src = run_dir / "checkpoint.h5"
    if not src.exists():
        return None
    with h5py.File(src, "r") as f:
        t = float(f.attrs["time [s]"])
    k = step_of(t, rest, every)
    if k < 0:
        return None
    gradient = Decimal(repr(start)) + k * Decimal(repr(step))
    out = run_dir / "steps" / f"step-{k}-i{gradient}.checkpoint.h5"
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
    print(f"{time.strftime('%H:%M:%S')} kept {out.name} (t = {t:.6g} s, {t - rest - k * every:.4g} s "
          f"into the step)", flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--rest", type=float, required=True, help="the rest at i = 0 before the ramp [s]")
    ap.add_argument("--step-every", type=float, required=True, help="each step's hold [s]")
    ap.add_argument("--start", type=float, default=0.1, help="the first step's gradient")
    ap.add_argument("--step", type=float, default=0.1, help="the gradient's increment a step")
    ap.add_argument("--poll", type=float, default=120.0, help="seconds between looks")
    ap.add_argument("--once", action="store_true", help="look once and exit")
    args = ap.parse_args(argv)
    while True:
        keep_once(args.run_dir, args.rest, args.step_every, args.start, args.step)
        if args.once:
            return 0
        time.sleep(args.poll)


if __name__ == "__main__":
    sys.exit(main())
