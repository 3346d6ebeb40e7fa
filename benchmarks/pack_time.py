"""Packing wall time of the reference specimens (issues 3, 13 and 14).

Packs the specimens of the examples' scenarios - ``examples/test-model.toml`` (Ø 20 x
40 mm, n0 = 0.35, 7,426 grains) and ``examples/prototype.toml`` (Ø 40 x 80 mm, n0 =
0.30, ~64k grains) - with their ``[sample]`` (preparation included) and ``[dem]``
settings, and prints the stage log (steps, simulated time, wall time, step, ratio at
the first and last check, how each stage ended), the packing report, and one line per
specimen::

    pack <name>: N grains, W s wall, T threads, criterion met: yes/no, porosity n

Timing includes placement and all cycling, not the first Numba compilation (a tiny
specimen is packed first). ``--preparation`` overrides the scenarios' (A/B of the two
protocols); ``--max-wall S`` stops a specimen after S seconds of cycling and prints the
stage rates measured so far (steps per second by stage), to project a long packing
from a bounded run.

``--skeleton-ratio`` also reads, at every check, the unbalanced-force ratio of the skeleton
alone (the coarsest fraction, :func:`erodem.specimen.measure.unbalanced_force_ratio_by_fraction`)
and prints, per stage, the first step at which it was below the packing's tolerance: how many
steps a rest criterion on the skeleton would have ended the stage at (issue 24's lever "a
skeleton-based rest criterion"; a projection: a stage ended sooner hands the next another
state, and the fines' share of the ratio is not looked at).

usage: python benchmarks/pack_time.py [--cases test-model,prototype] [--threads 2]
                                      [--preparation settled|confined] [--max-wall S]
                                      [--set key=value ...] [--live] [--skeleton-ratio] [-o DIR] [--lammps-rate R]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numba  # noqa: E402
from reference import normalised_line  # noqa: E402

from erodem.config.scenario import load_scenario  # noqa: E402
from erodem.specimen import DemSettings, Fraction, Grading, SampleSpec, generate  # noqa: E402
from erodem.specimen.io import save_specimen  # noqa: E402
from erodem.specimen.spec import PackingParameters  # noqa: E402

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: case name -> scenario file
CASES = {"test-model": EXAMPLES / "test-model.toml", "prototype": EXAMPLES / "prototype.toml"}


#: ratios whose first crossing in each stage the rows give (the steps into the stage): what an
#: earlier end of a stage would have saved, read from one packing (issue 24 item 2)
TRACE_LEVELS = (1e-2, 1e-3, 5e-4, 3e-4)


class WallBudget(Exception):
    """Raised from the progress callback when ``--max-wall`` is spent."""


class StageClock:
    """Progress callback: per-stage steps, simulated and wall time from the checks."""

    def __init__(self, max_wall: float | None, live: bool = False):
        self.max_wall = max_wall
        self.live = live
        self.t0 = time.perf_counter()
        self.rows: list[dict] = []

    def __call__(self, ev) -> None:
        now = time.perf_counter() - self.t0
        # a new stage: another name, gravity or step (the settling's 10, 3.16 and 1 g stages,
        # the compaction's stiffening stages)
        key = (ev.stage, ev.gravity_factor, ev.dt)
        if not self.rows or self.rows[-1]["key"] != key:
            if self.live and self.rows:
                print(self.line(self.rows[-1]), flush=True)
            self.rows.append({"stage": ev.stage, "key": key, "steps0": ev.steps, "time0": ev.time, "wall0": now,
                              "ratio0": ev.unbalanced_force_ratio, "below": {}})
        row = self.rows[-1]
        for level in TRACE_LEVELS:  # the steps into the stage at which its ratio first read below
            if level not in row["below"] and ev.unbalanced_force_ratio < level:
                row["below"][level] = ev.steps - row["steps0"]
        row.update(steps=ev.steps, time=ev.time, wall=now, ratio=ev.unbalanced_force_ratio, dt=ev.dt,
                   overlap=ev.max_overlap_ratio)
        if self.max_wall is not None and now > self.max_wall:
            raise WallBudget

    @staticmethod
    def line(r: dict) -> str:
        """One stage's row: steps, simulated and wall time, rate, step, ratio, overlap."""
        steps, wall = r["steps"] - r["steps0"], r["wall"] - r["wall0"]
        rate = steps / wall if wall > 0 else float("nan")
        return (f"    {r['stage']:<11s} {steps:>9,d} steps {r['time'] - r['time0']:9.4f} s sim "
                f"{wall:8.1f} s wall ({rate:7.0f} steps/s) dt {r['dt']:.3g} s ratio "
                f"{r['ratio0']:.2e} -> {r['ratio']:.2e}, overlap {r['overlap']:.2e}"
                + "".join(f"; < {lv:g} after {n:,d}" for lv, n in r["below"].items()))

    def table(self) -> str:
        return "\n".join(self.line(r) for r in self.rows)


class SkeletonRatio:
    """Wraps the packing's ratio reading (``measure.equilibrium_ratio``) to record, at each
    check, the step and the coarsest fraction's own ratio; :meth:`first_below` per stage."""

    def __init__(self):
        from erodem.specimen import measure

        self.measure = measure
        self.inner = measure.equilibrium_ratio
        self.rows: list[tuple[int, float]] = []

    def __enter__(self):
        def reading(engine, how="mean"):
            by = self.measure.unbalanced_force_ratio_by_fraction(engine)
            s = engine.state
            coarsest = int(s.fraction[int(s.radius.argmax())]) if s.n else 0
            self.rows.append((int(engine.steps), float(by[coarsest]) if len(by) > coarsest else float("nan")))
            return self.inner(engine, how)

        self.measure.equilibrium_ratio = reading
        return self

    def __exit__(self, *exc):
        self.measure.equilibrium_ratio = self.inner

    def first_below(self, steps0: int, steps1: int, tol: float) -> int | None:
        """Steps into the stage [steps0, steps1] at which the skeleton's ratio first read below
        ``tol`` (a ratio of 0, a skeleton held fixed as in the compaction, does not count)."""
        for step, ratio in self.rows:
            if steps0 <= step <= steps1 and 0.0 < ratio < tol:  # 0: a held skeleton (no resultant)
                return step - steps0
        return None


def warm_up() -> None:
    """Compile the kernels on a tiny specimen (serial and parallel paths)."""
    g = Grading([Fraction.single(2e-3, 0.8), Fraction.single(1e-3, 0.2)])
    for prep in ("settled", "confined"):
        generate(SampleSpec(0.01, 0.01, g, porosity=0.5, seed=0, preparation=prep,
                            packing=PackingParameters(max_steps=2000, deposition_steps=2000)))


def _value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="test-model", help="comma-separated: " + ", ".join(CASES))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--preparation", choices=("settled", "confined"), default=None,
                    help="override the scenario's sample.preparation")
    ap.add_argument("--max-wall", type=float, default=None, help="stop each specimen after S s")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                    help="override sample.packing keys")
    ap.add_argument("--no-warm-up", action="store_true")
    ap.add_argument("--live", action="store_true", help="print each stage's row as it ends")
    ap.add_argument("--skeleton-ratio", action="store_true",
                    help="also read the skeleton's own ratio at each check (module docstring)")
    ap.add_argument("-o", "--out", type=Path, default=None, help="write the specimens here")
    ap.add_argument("--lammps-rate", type=float, default=None,
                    help="LAMMPS 40k on 2 ranks measured the same hour [particle-steps/s]: also print "
                         "each packing's wall time on the reference machine (benchmarks/reference.py)")
    args = ap.parse_args(argv)
    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(args.threads)
    load = os.getloadavg()
    print(f"erodem pack_time: numba {numba.__version__}, {os.cpu_count()} CPUs, {args.threads} "
          f"threads, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}", flush=True)
    if not args.no_warm_up:
        warm_up()
    overrides = dict(kv.split("=", 1) for kv in args.set)
    for name in args.cases.split(","):
        scenario = load_scenario(CASES[name], purpose="pack")
        spec = SampleSpec.from_scenario(scenario)
        packing = dataclasses.replace(spec.packing, **{k: _value(v) for k, v in overrides.items()})
        spec = dataclasses.replace(spec, packing=packing,
                                   preparation=args.preparation or spec.preparation)
        dem = DemSettings.from_scenario(scenario.dem)
        clock = StageClock(args.max_wall, live=args.live)
        skeleton = SkeletonRatio() if args.skeleton_ratio else None
        t0 = time.perf_counter()
        try:
            if skeleton is not None:
                with skeleton:
                    sp = generate(spec, dem=dem, progress=clock)
            else:
                sp = generate(spec, dem=dem, progress=clock)
        except WallBudget:
            wall = time.perf_counter() - t0
            print(f"\n== {name} ({spec.preparation}): stopped after {wall:.1f} s (--max-wall); "
                  f"stages so far:\n{clock.table()}", flush=True)
            continue
        wall = time.perf_counter() - t0
        r = sp.report
        print(f"\n== {name} ({spec.preparation}) ==\n{r.table()}", flush=True)
        print("  stage rates (from the checks)\n" + clock.table(), flush=True)
        print(f"pack {name}: {sp.state.n:,} grains, {wall:.1f} s wall, {r.threads} threads, "
              f"criterion met: {'yes' if r.converged else 'no'}, porosity {r.porosity:.4f}", flush=True)
        if args.lammps_rate:
            print("  " + normalised_line(wall, args.lammps_rate, "packing wall time"), flush=True)
        if skeleton is not None:
            tol = spec.packing.unbalanced_force_tol
            total = projected = 0
            print(f"  the skeleton's own ratio below {tol:g}, per stage (steps into it):")
            for row in clock.rows:
                steps = row["steps"] - row["steps0"]
                first = skeleton.first_below(row["steps0"], row["steps"], tol)
                total += steps
                projected += steps if first is None else first
                print(f"    {row['stage']:<11s} {row['key'][1]:5.3g} g {steps:>9,d} steps; skeleton below {tol:g} "
                      + ("never" if first is None else f"after {first:,d}"))
            print(f"  all stages {total:,d} steps; ended at the skeleton's criterion: {projected:,d} "
                  f"(x{projected / max(total, 1):.2f}, a projection)", flush=True)
        if args.out:
            save_specimen(sp, args.out / f"{name}-{spec.preparation}.specimen.h5")
    return 0


if __name__ == "__main__":
    sys.exit(main())
