"""A scenario against variants of it (a numerical parameter changed), each judged by the
replicate scatter, on one specimen: does the change move the answer more than round-off does?

Grain paths are chaotic, so two runs that differ by a 2e-7 perturbation of the porosity
filter time differ too: their difference is the replicate scatter (the method of
benchmarks/auto_timestep.py). A variant passes where, for every bulk series, its RMS
difference from the base run is no larger than ``SCATTER_FACTOR`` x the larger replicate
scatter of the two, and its conclusion (the two critical gradients) is the base's.

    python benchmarks/scenario_variants.py [SCENARIO] --variant NAME KEY=VALUE [KEY=VALUE ...]
        [--variant ...] [--specimen FILE] [--runs DIR] [--threads 1] [--lammps-rate R]

Default scenario: the embedded quick default. KEY is a dotted scenario key
(``fluid.timestep=1e-4``, ``dem.effective_modulus=1e6``), VALUE a TOML value. Without
``--specimen`` the base scenario's specimen is packed once into the runs folder, and every
run loads it (``sample.file``), so the variants differ from the base by their key alone.
Each run is kept (a completed run is reused); the table gives each variant's ratio per
series, its conclusion and its wall time against the base's. Exit status 1 if a variant
fails.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shutil
import sys
import tomllib
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from auto_timestep import PERTURBATION, SCATTER_FACTOR, _rms  # noqa: E402
from reference import normalised_line  # noqa: E402

#: the bulk series compared: auto_timestep.py's, and the fines' mean vertical velocity (the
#: quick default's initiation is the fines turning from settling to rising)
SERIES = ("porosity_mean", "porosity_region_1", "porosity_region_2", "porosity_region_3",
          "outlet_velocity", "mass_loss_percent", "fines_mean_vertical_velocity")


def _set(doc: dict, key: str, value) -> None:
    """Set the dotted scenario key ``key`` in ``doc``, as a sweep's override does (a key the
    scenario schema does not have is refused, naming it)."""
    from erodem.sweep.keys import apply, parse_key

    apply(doc, parse_key(key), value)


def _parse_assignment(text: str) -> tuple[str, object]:
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise SystemExit(f"--variant: {text!r} is not KEY=VALUE")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare string
    return key.strip(), value


def _replicate(doc: dict) -> dict:
    from erodem.coupling.cfddem import DEFAULT_POROSITY_FILTER_TIME_S

    out = copy.deepcopy(doc)
    filt = out.get("coupling", {}).get("porosity_filter_time", DEFAULT_POROSITY_FILTER_TIME_S)
    _set(out, "coupling.porosity_filter_time", filt * (1.0 + PERTURBATION))
    return out


def _run(name: str, doc: dict, runs: Path) -> tuple[Path, dict]:
    from erodem.config.scenario import load_scenario
    from erodem.simulation import Simulation

    run_dir = runs / name
    summary = run_dir / "summary.json"
    if summary.exists() and json.loads(summary.read_text()).get("status") == "completed":
        return run_dir, json.loads(summary.read_text())
    if run_dir.exists():
        shutil.rmtree(run_dir)
    print(f"running {name} ...", flush=True)
    Simulation(load_scenario(doc), run_dir).run(progress=False)
    return run_dir, json.loads(summary.read_text())


def _specimen(base: dict, runs: Path, given: str | None) -> Path:
    if given:
        return Path(given).resolve()
    path = runs / "specimen.h5"
    if not path.exists():
        from erodem.config.scenario import load_scenario
        from erodem.simulation import Simulation

        print("packing the base scenario's specimen ...", flush=True)
        Simulation(load_scenario(base), runs / "packing").build()
        shutil.copyfile(runs / "packing" / "specimen.h5", path)
    return path.resolve()


def main(argv=None) -> int:
    from erodem.simulation import DEFAULT_SCENARIO

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", type=Path, help="scenario TOML (default: the quick default)")
    ap.add_argument("--variant", nargs="+", action="append", default=[], metavar=("NAME", "KEY=VALUE"),
                    help="a variant: its name, then one or more KEY=VALUE")
    ap.add_argument("--specimen", help="packed specimen (default: the base scenario's, packed once)")
    ap.add_argument("--runs", type=Path, default=Path("scenario-variant-runs"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--lammps-rate", type=float, default=None,
                    help="LAMMPS 40k on 2 ranks measured the same hour [particle-steps/s]: normalise")
    args = ap.parse_args(argv)
    if not args.variant:
        ap.error("give at least one --variant NAME KEY=VALUE")

    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(args.threads)
    base = tomllib.loads(args.scenario.read_text() if args.scenario else DEFAULT_SCENARIO)
    args.runs.mkdir(parents=True, exist_ok=True)
    specimen = _specimen(base, args.runs, args.specimen)
    base["sample"] = {"file": str(specimen)}
    docs = {"base": base}
    for name, *assignments in args.variant:
        if not assignments:
            ap.error(f"--variant {name}: give at least one KEY=VALUE")
        doc = copy.deepcopy(base)
        for key, value in map(_parse_assignment, assignments):
            _set(doc, key, value)
        docs[name] = doc
    runs = {}
    for name, doc in docs.items():
        runs[name] = _run(name, doc, args.runs)
        runs[f"{name}-replicate"] = _run(f"{name}-replicate", _replicate(doc), args.runs)

    from erodem.io.outputs import read_series

    s = {name: read_series(d / "timeseries.csv") for name, (d, _) in runs.items()}
    summ = {name: summary for name, (_, summary) in runs.items()}
    scatter_base = {c: _rms(s["base"], s["base-replicate"], c) for c in SERIES}
    print(f"specimen {specimen}; replicate scatter from a {PERTURBATION:g} perturbation of the "
          f"porosity filter time; a series passes at a ratio <= {SCATTER_FACTOR:g}")
    failed = []
    for name in docs:
        if name == "base":
            continue
        print(f"\n{name}: {' '.join(a for v in args.variant if v[0] == name for a in v[1:])}")
        print(f"{'series':>30} {'variant-base':>13} {'scatter base':>13} {'scatter var.':>13} {'ratio':>6}")
        for c in SERIES:
            diff = _rms(s[name], s["base"], c)
            scat_v = _rms(s[name], s[f"{name}-replicate"], c)
            scatter = max(scatter_base[c], scat_v)
            ratio = diff / scatter if scatter > 0 else (0.0 if diff == 0 else float("inf"))
            flag = "" if ratio <= SCATTER_FACTOR else "  <- differs"
            print(f"{c:>30} {diff:13.3g} {scatter_base[c]:13.3g} {scat_v:13.3g} {ratio:6.2f}{flag}")
            if ratio > SCATTER_FACTOR:
                failed.append(f"{name}: {c}")
        for run in (name, f"{name}-replicate"):
            if (summ[run]["initiation_gradient"], summ[run]["skeleton_deformation_gradient"]) != (
                    summ["base"]["initiation_gradient"], summ["base"]["skeleton_deformation_gradient"]):
                failed.append(f"{run}: conclusion")
    print(f"\n{'run':>22} {'initiation':>10} {'skeleton':>9} {'lost':>6} {'DEM steps':>10} {'exchanges':>9} "
          f"{'wall [s]':>9} {'/ base':>7}")
    wall_base = summ["base"]["wall_time_s"]
    for name, sm in summ.items():
        print(f"{name:>22} {sm['initiation_gradient']!s:>10} {sm['skeleton_deformation_gradient']!s:>9} "
              f"{sm['grains_eroded']:6d} {sm['dem_steps']:10d} {sm['exchanges']:9d} {sm['wall_time_s']:9.1f} "
              f"{sm['wall_time_s'] / wall_base:7.2f}")
        if args.lammps_rate:
            print(" " * 24 + normalised_line(sm["wall_time_s"], args.lammps_rate))
    print("\nevery variant within the replicate scatter, its conclusion the base's" if not failed else
          "\ndiffers: " + "; ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
