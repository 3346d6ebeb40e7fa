"""The automatic DEM step against the fixed one on a whole scenario (issue 13 item 3).

Runs (or reuses) four runs of a scenario: the fixed step as written, and "auto", each twice,
the second with the porosity filter time perturbed by 2e-7 of itself. Grain paths are chaotic,
so the two runs of one step differ; their difference is the replicate scatter. The automatic
step passes where, for every bulk series, its difference from the fixed step is no larger
than ``SCATTER_FACTOR`` x the larger replicate scatter of the two steps.

    python benchmarks/auto_timestep.py [SCENARIO] [--specimen FILE] [--runs DIR] [--threads 1]

Default: examples/test-model-i4.toml (i = 4 for 0.05 s). Prints the table and the ratio of
DEM steps; exit status 1 if a series fails.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
DEFAULT_SCENARIO = HERE.parent / "examples" / "test-model-i4.toml"
#: the bulk series compared (issue 13 item 3)
SERIES = ("porosity_mean", "porosity_region_1", "porosity_region_2", "porosity_region_3",
          "outlet_velocity", "mass_loss_percent")
#: auto vs fixed may differ by this multiple of the replicate scatter: two replicate pairs'
#: RMS differences themselves scatter by a factor ~1.5 (benchmarks/RESULTS.md, issue 12's
#: interval and filter comparisons: 0.8-1.6 x), so 2 is the smallest factor that does not
#: flag noise as a difference
SCATTER_FACTOR = 2.0
#: relative perturbation of the replicate runs (of coupling.porosity_filter_time)
PERTURBATION = 2e-7


def _variants(doc: dict) -> dict[str, dict]:
    import copy

    from erodem.config.scenario import DEFAULT_FLUID_TIMESTEP_S, Scenario

    sc = Scenario.model_validate(doc)
    fixed = copy.deepcopy(doc)
    auto = copy.deepcopy(doc)
    auto["dem"]["timestep"] = "auto"
    auto.setdefault("coupling", {}).pop("interval", None)
    auto.setdefault("fluid", {})["timestep"] = sc.fluid_timestep if not sc.auto_timestep else DEFAULT_FLUID_TIMESTEP_S
    out = {"fixed": fixed, "auto": auto}
    filt = sc.coupling.porosity_filter_time
    from erodem.coupling.cfddem import DEFAULT_POROSITY_FILTER_TIME_S

    filt = DEFAULT_POROSITY_FILTER_TIME_S if filt is None else filt
    for name in ("fixed", "auto"):
        pert = copy.deepcopy(out[name])
        pert.setdefault("coupling", {})["porosity_filter_time"] = filt * (1.0 + PERTURBATION)
        out[f"{name}-replicate"] = pert
    return out


def _run(name: str, doc: dict, runs: Path, specimen: str | None) -> Path:
    from erodem.config.scenario import load_scenario
    from erodem.simulation import Simulation

    run_dir = runs / name
    summary = run_dir / "summary.json"
    if summary.exists() and json.loads(summary.read_text()).get("status") == "completed":
        return run_dir
    if specimen:
        doc = dict(doc, sample={"file": str(Path(specimen).resolve())})
    print(f"running {name} ...", flush=True)
    Simulation(load_scenario(doc), run_dir).run(progress=False)
    return run_dir


def _rms(a: dict, b: dict, column: str) -> float:
    ta, tb = np.round(a["time"], 9), np.round(b["time"], 9)
    t = np.intersect1d(ta, tb)
    ya, yb = a[column][np.searchsorted(ta, t)], b[column][np.searchsorted(tb, t)]
    return float(np.sqrt(np.nanmean((ya - yb) ** 2)))


def main(argv=None) -> int:
    import tomllib

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", type=Path, default=DEFAULT_SCENARIO)
    ap.add_argument("--specimen", help="packed specimen (default: the scenario's sample)")
    ap.add_argument("--runs", type=Path, default=Path("auto-timestep-runs"), help="folder of the four runs")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)


    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(args.threads)
    doc = tomllib.loads(args.scenario.read_text())
    dirs = {name: _run(name, d, args.runs, args.specimen) for name, d in _variants(doc).items()}
    from erodem.io.outputs import read_series

    s = {name: read_series(d / "timeseries.csv") for name, d in dirs.items()}
    summaries = {name: json.loads((d / "summary.json").read_text()) for name, d in dirs.items()}
    print(f"{args.scenario.name}: auto against fixed, replicate scatter from a {PERTURBATION:g} perturbation")
    print(f"{'series':>20} {'auto-fixed':>11} {'scatter fixed':>14} {'scatter auto':>13} {'ratio':>6}")
    failed = []
    for c in SERIES:
        diff = _rms(s["auto"], s["fixed"], c)
        scatter = max(_rms(s["fixed"], s["fixed-replicate"], c), _rms(s["auto"], s["auto-replicate"], c))
        ratio = diff / scatter if scatter > 0 else (0.0 if diff == 0 else np.inf)
        print(f"{c:>20} {diff:11.3g} {_rms(s['fixed'], s['fixed-replicate'], c):14.3g} "
              f"{_rms(s['auto'], s['auto-replicate'], c):13.3g} {ratio:6.2f}")
        if ratio > SCATTER_FACTOR:
            failed.append(c)
    steps_f, steps_a = summaries["fixed"]["dem_steps"], summaries["auto"]["dem_steps"]
    wall_f, wall_a = summaries["fixed"]["wall_time_s"], summaries["auto"]["wall_time_s"]
    print(f"step used: fixed {summaries['fixed']['dem_timestep']}, auto {summaries['auto']['dem_timestep']}")
    print(f"DEM steps fixed / auto = {steps_f} / {steps_a} = {steps_f / steps_a:.2f}; "
          f"wall {wall_f:.0f} s / {wall_a:.0f} s = {wall_f / wall_a:.2f}")
    print("bulk series agree within the replicate scatter" if not failed else
          f"differ by more than {SCATTER_FACTOR} x the scatter: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
