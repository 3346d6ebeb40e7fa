"""Wall time of a whole scenario run, and where it goes.

usage: python benchmarks/scenario_wall_time.py [SCENARIO] [-o RUN_DIR] [--duration S] [--lammps-rate R]

With ``--lammps-rate R`` (LAMMPS 40k on 2 ranks measured the same hour) it also prints the run's
wall time read on the reference machine (benchmarks/reference.py).

Prints the packing time (when the specimen is generated), the run's wall time,
DEM particle-steps per second and the share of the run spent outside the DEM
kernels (mapping, fluid solve, monitors, output).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from reference import normalised_line  # noqa: E402


def main(argv=None) -> int:
    from erodem.config.scenario import load_scenario, parse_scenario_text
    from erodem.simulation import DEFAULT_SCENARIO, Simulation

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", help="scenario TOML (default: the embedded quick one)")
    ap.add_argument("-o", "--output", default="bench-run")
    ap.add_argument("--duration", type=float, help="override loading.duration [s]")
    ap.add_argument("--lammps-rate", type=float, default=None,
                    help="LAMMPS 40k on 2 ranks measured the same hour [particle-steps/s]: normalise")
    args = ap.parse_args(argv)
    text = open(args.scenario).read() if args.scenario else DEFAULT_SCENARIO
    sc = load_scenario(args.scenario) if args.scenario else parse_scenario_text(DEFAULT_SCENARIO)
    if args.duration:
        sc = sc.model_copy(update={"loading": sc.loading.model_copy(update={"duration": args.duration})})
    sim = Simulation(sc, args.output, scenario_text=text)
    t0 = time.perf_counter()
    sim.build()
    t_build = time.perf_counter() - t0
    sim.model = None  # run() builds again from the cached specimen
    t1 = time.perf_counter()
    summary = sim.run(progress=False)
    wall = time.perf_counter() - t1
    m = sim.model
    n = summary["grains_initial"]
    steps = m.engine.steps
    tm = m.timers
    print(f"scenario: {sc.name}")
    print(f"grains: {n}, simulated {summary['simulated_time_s']:.4g} s = {steps} DEM steps, "
          f"{m.n_exchanges} fluid exchanges, grid {m.grid.shape}")
    print(f"build (packing or loading the specimen, compiling): {t_build:.1f} s")
    print(f"run wall time: {wall:.1f} s; DEM {tm.dem:.1f} s, exchanges {tm.exchange:.1f} s "
          f"(mapping {tm.mapping:.1f} s, fluid {tm.fluid:.1f} s), other {wall - tm.dem - tm.exchange:.1f} s")
    print(f"particle-steps/s over the run: {n * steps / wall:.3e}; outside the DEM kernels: "
          f"{100 * (wall - tm.dem) / wall:.1f} % of the wall time")
    print(f"final mass loss {summary['final_mass_loss_percent']:.3g} %, eroded {summary['grains_eroded']}")
    if args.lammps_rate:
        print(normalised_line(wall, args.lammps_rate, "run wall time"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
