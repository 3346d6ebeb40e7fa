"""A round-off lever against the exact default on a whole scenario, within the replicate scatter
(issue 24: a lever that changes round-off must leave the bulk series within their noise).

The lever (``--lever``): ``fast_math`` (the default: ``DEMEngine.fast_math`` on) or
``drag_update`` (``coupling.drag_update = "exchange"``: the drag coefficient held over each
exchange, which changes the physics slightly as well as the round-off).

Four runs of a scenario (default: the embedded quick default), each in its own process,
two at a time (one Numba thread each, so the pair shares the 2 cores alike): ``exact`` and
``fast`` (the lever on), then their replicates, each with the porosity filter
time perturbed by 2e-7 of itself, as benchmarks/auto_timestep.py does. Grain paths are
chaotic, so two runs of one kernel set differ; that difference is the replicate scatter.
Fast-math passes where, for every bulk series, its RMS difference from the exact run is no
larger than ``SCATTER_FACTOR`` x the larger of the two replicate scatters, and the summary's
conclusion (initiation and skeleton gradients, the fraction lost first) is the same.
Printed also: each run's ``wall_time_s`` and the ratio exact / fast of the runs that ran
side by side.

    python benchmarks/fast_math_scatter.py [SCENARIO] --specimen FILE [--runs DIR] [--lever drag_update]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from auto_timestep import PERTURBATION, SCATTER_FACTOR, SERIES, _rms  # noqa: E402

#: one run in a child process: argv = scenario-or-"-", run folder, specimen, lever on (0/1),
#: perturb (0/1), lever name
CHILD = r"""
import os, shutil, sys
os.environ["NUMBA_NUM_THREADS"] = "1"
from erodem.config.scenario import load_scenario, parse_scenario_text
from erodem.coupling.cfddem import DEFAULT_POROSITY_FILTER_TIME_S
from erodem.simulation import DEFAULT_SCENARIO, Simulation
scenario, run_dir, specimen, fast, perturb, lever = sys.argv[1:7]
text = DEFAULT_SCENARIO if scenario == "-" else open(scenario).read()
sc = parse_scenario_text(DEFAULT_SCENARIO) if scenario == "-" else load_scenario(scenario)
if lever == "fast_math":  # the scenario key (build.py passes it to the engine)
    sc = sc.model_copy(update={"dem": sc.dem.model_copy(update={"fast_math": fast == "1"})})
elif fast == "1":
    sc = sc.model_copy(update={"coupling": sc.coupling.model_copy(update={"drag_update": "exchange"})})
if perturb == "1":
    filt = sc.coupling.porosity_filter_time
    filt = DEFAULT_POROSITY_FILTER_TIME_S if filt is None else filt
    sc = sc.model_copy(update={"coupling": sc.coupling.model_copy(
        update={"porosity_filter_time": filt * (1.0 + %r)})})
os.makedirs(run_dir, exist_ok=True)
shutil.copy(specimen, os.path.join(run_dir, "specimen.h5"))
Simulation(sc, run_dir, scenario_text=text).run(progress=False)
""" % PERTURBATION

RUNS = (("exact", "0", "0"), ("fast", "1", "0"), ("exact-replicate", "0", "1"),
        ("fast-replicate", "1", "1"))


def main(argv=None) -> int:
    from erodem.io.outputs import read_series

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", help="scenario TOML (default: the quick default)")
    ap.add_argument("--specimen", required=True, help="the packed specimen (specimen.h5)")
    ap.add_argument("--runs", type=Path, default=Path("fast-math-runs"))
    ap.add_argument("--lever", choices=("fast_math", "drag_update"), default="fast_math")
    args = ap.parse_args(argv)
    scen = args.scenario or "-"
    dirs = {name: args.runs / name for name, _, _ in RUNS}
    for pair in (RUNS[:2], RUNS[2:]):
        procs = []
        for name, fast, perturb in pair:
            done = dirs[name] / "summary.json"
            if done.exists() and json.loads(done.read_text()).get("status") == "completed":
                continue
            print(f"running {name} ...", flush=True)
            procs.append(subprocess.Popen([sys.executable, "-c", CHILD, scen, str(dirs[name]),
                                           args.specimen, fast, perturb, args.lever]))
        if any(p.wait() != 0 for p in procs):
            print("a run failed")
            return 2
    s = {n: read_series(d / "timeseries.csv") for n, d in dirs.items()}
    summ = {n: json.loads((d / "summary.json").read_text()) for n, d in dirs.items()}
    print(f"{args.lever} ('fast') against exact, replicate scatter from a {PERTURBATION:g} perturbation")
    print(f"{'series':>20} {'fast-exact':>11} {'scatter exact':>14} {'scatter fast':>13} {'ratio':>6}")
    failed = []
    for c in SERIES:
        diff = _rms(s["fast"], s["exact"], c)
        se, sf = _rms(s["exact"], s["exact-replicate"], c), _rms(s["fast"], s["fast-replicate"], c)
        scatter = max(se, sf)
        ratio = diff / scatter if scatter > 0 else (0.0 if diff == 0 else np.inf)
        print(f"{c:>20} {diff:11.3g} {se:14.3g} {sf:13.3g} {ratio:6.2f}")
        if ratio > SCATTER_FACTOR:
            failed.append(c)
    for n in dirs:
        print(f"{n:>16}: wall {summ[n]['wall_time_s']:.1f} s, {summ[n]['dem_steps']} steps; "
              f"initiation {summ[n]['initiation_gradient']}, skeleton "
              f"{summ[n]['skeleton_deformation_gradient']}, lost {summ[n].get('eroded_by_fraction')}")
    for a, b in (("exact", "fast"), ("exact-replicate", "fast-replicate")):
        print(f"side by side: wall {a} / {b} = {summ[a]['wall_time_s'] / summ[b]['wall_time_s']:.3f}")
    same = len({(summ[n]["initiation_gradient"], summ[n]["skeleton_deformation_gradient"]) for n in dirs}) == 1
    print("conclusions " + ("the same in all four runs" if same else "DIFFER"))
    print("bulk series agree within the replicate scatter" if not failed else
          f"differ by more than {SCATTER_FACTOR} x the scatter: {', '.join(failed)}")
    return 1 if failed or not same else 0


if __name__ == "__main__":
    sys.exit(main())
