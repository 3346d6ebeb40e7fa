"""Projected wall time of the seed's prototype ramp (issue 13 item 5).

Loads the prototype specimen (or packs it once and caches it under ``benchmarks/.cache``),
runs the scenario under seepage for a short window at the ramp's first and at its last
gradient (the skeleton moves more at the last, so its DEM steps cost more and its automatic
step may be smaller), times one checkpoint and one snapshot, and projects the whole run:

    T = sum over the ramp's steps of  period x (wall per simulated second at that gradient,
        interpolated linearly between the two windows)
      + (duration / checkpoint_interval) x t_checkpoint + (duration / snapshot_interval) x t_snapshot

The series rows are inside the windows (their interval is the scenario's). The last line is
``projected wall time of SCENARIO: X min on T threads``.

With ``--lammps-rate R`` (LAMMPS's 40k case on 2 ranks measured the same hour, particle-steps
per second: ``bash ../shared/peers/run.sh 40k 1 2``) it also prints the time read on the
reference machine, T x R / 1.4e7 (benchmarks/reference.py; issue 24: these VMs drift 2-3x by day).
``--drag-update exchange`` runs the windows with the drag coefficient held over each exchange
(``coupling.drag_update``; default: the scenario's); ``--grain-order spatial`` with the grains
sorted by cell (``dem.grain_order``).

usage: python benchmarks/prototype_wall_time.py [SCENARIO] [--threads 2] [--window 0.004]
                                                [--specimen FILE] [--lammps-rate R]
                                                [--drag-update step|exchange]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from reference import normalised_line  # noqa: E402

HERE = Path(__file__).resolve().parent
DEFAULT_SCENARIO = HERE.parent / "examples" / "prototype-ramp.toml"
CACHE = HERE / ".cache"
#: exchanges run before a window's clock starts (compilation, the first mapping)
WARMUP_EXCHANGES = 5


def _specimen(sc, scenario_path: Path, given: str | None):
    """The packed specimen: ``given``, or the cache keyed by the packer's inputs
    (:func:`erodem.sweep.packing.specimen_hash`, as a sweep's specimen cache is: a [dem] key
    that does not reach the packing, such as ``grain_order``, keeps the cached specimen; until
    2026-12-25 the key was the whole [sample] and [dem] tables, and each new [dem] option
    orphaned it)."""
    from erodem.simulation.build import obtain_specimen
    from erodem.specimen.io import load_specimen
    from erodem.sweep.packing import specimen_hash

    if given:
        return load_specimen(given), Path(given)
    folder = CACHE / f"{scenario_path.stem}-{specimen_hash(sc, scenario_path.parent)}"
    folder.mkdir(parents=True, exist_ok=True)
    cached = folder / "specimen.h5"
    if not cached.exists():
        print(f"packing the specimen once (cached in {folder}) ...", flush=True)
        t0 = time.perf_counter()
        obtain_specimen(sc, folder, scenario_path.parent)
        print(f"packed in {(time.perf_counter() - t0) / 60:.1f} min", flush=True)
    return load_specimen(cached), cached


def _ramp(sc) -> list[tuple[float, float]]:
    """(gradient, period [s]) of each step of the scenario's loading."""
    g, duration = sc.loading.gradient, sc.loading.duration
    if g.kind == "constant":
        return [(g.value, duration)]
    if g.kind == "steps":
        n = int(round(duration / g.period))
        return [(g.start + k * g.step, g.period) for k in range(n)]
    # a table: piecewise linear; sampled at its points (the window rates are interpolated anyway)
    times = [0.0] + [t for t in g.time if 0.0 < t < duration] + [duration]
    from erodem.schedules import GradientSchedule

    i_of = GradientSchedule.from_config(g)
    return [(i_of(0.5 * (t0 + t1)), t1 - t0) for t0, t1 in zip(times[:-1], times[1:])]


def _window(sc, specimen_file: Path, gradient: float, window: float, run_dir: Path,
            drag_update: str | None = None, grain_order: str | None = None):
    """Wall seconds per simulated second at ``gradient``, and the DEM steps per fluid step."""
    from erodem.config.scenario import load_scenario
    from erodem.simulation import Simulation

    doc = sc.to_toml_dict()
    doc["sample"] = {"file": str(specimen_file)}
    doc["loading"] = {"gradient": {"kind": "constant", "value": gradient}, "duration": window}
    if drag_update is not None:
        doc.setdefault("coupling", {})["drag_update"] = drag_update
    if grain_order is not None:
        doc.setdefault("dem", {})["grain_order"] = grain_order
    sim = Simulation(load_scenario(doc), run_dir)
    model = sim.build()
    model.advance(n_exchanges=WARMUP_EXCHANGES)
    eng = model.engine
    steps0, t_sim0, t0 = eng.steps, eng.time, time.perf_counter()
    from erodem.simulation.rows import SeriesRows

    rows = sim.rows = SeriesRows(model, sim.geometry, sc.seed, sc.output.measurement_radius)
    n_ex = max(1, round(window / model.fluid_dt))
    row_every = max(1, round(sc.output.interval / model.fluid_dt))
    for k in range(1, n_ex + 1):
        model.advance(n_exchanges=1)
        if k % row_every == 0:
            rows.row(model)
    wall = time.perf_counter() - t0
    simulated = eng.time - t_sim0
    return wall / simulated, (eng.steps - steps0) / n_ex, eng.state.n, sim, model


def _output_costs(sim, model, folder: Path) -> tuple[float, float]:
    """Seconds for one checkpoint and one snapshot of ``model``."""
    from erodem.schedules import TimeInterval
    from erodem.simulation.checkpoint import save_checkpoint
    from erodem.simulation.outputs import RunOutputs
    from erodem.simulation.rows import COLUMNS

    outputs = RunOutputs(folder, COLUMNS)
    dt_f = model.fluid_dt
    parts = {"model": model, "rows": sim.books, "outputs": outputs,
             **{k: TimeInterval(1e-3, dt_f) for k in ("series", "snapshots", "checkpoints")}}
    t0 = time.perf_counter()
    save_checkpoint(folder / "checkpoint.h5", parts, time=model.engine.time)
    t_ck = time.perf_counter() - t0
    t0 = time.perf_counter()
    outputs.snapshot(model)
    t_snap = time.perf_counter() - t0
    return t_ck, t_snap


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", type=Path, default=DEFAULT_SCENARIO)
    ap.add_argument("--threads", type=int, default=2, help="Numba threads (default 2)")
    ap.add_argument("--window", type=float, default=4e-3, help="simulated seconds per window (default 4 ms)")
    ap.add_argument("--specimen", help="a packed specimen to use instead of the cache")
    ap.add_argument("--lammps-rate", type=float, default=None,
                    help="LAMMPS 40k on 2 ranks measured the same hour [particle-steps/s]: normalise")
    ap.add_argument("--grain-order", choices=("packed", "spatial"), default=None,
                    help="dem.grain_order for the windows (default: the scenario's)")
    ap.add_argument("--drag-update", choices=("step", "exchange"), default=None,
                    help="coupling.drag_update for the windows (default: the scenario's)")
    args = ap.parse_args(argv)


    from erodem.config.scenario import load_scenario

    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(args.threads)
    sc = load_scenario(args.scenario)
    specimen, specimen_file = _specimen(sc, args.scenario, args.specimen)
    print(f"scenario {args.scenario.name}: {specimen.state.n} grains, DEM step "
          f"{'auto' if sc.auto_timestep else f'{sc.dem.timestep:g} s'}, fluid step {sc.fluid_timestep:g} s, "
          f"{args.threads} threads, windows of {args.window:g} s", flush=True)
    ramp = _ramp(sc)
    g_first, g_last = ramp[0][0], ramp[-1][0]
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        for g in sorted({g_first, g_last}):
            rate, per_exchange, n, sim, model = _window(sc, specimen_file, g, args.window, Path(tmp) / f"i{g:g}",
                                                        args.drag_update, args.grain_order)
            rates[g] = rate
            print(f"i = {g:g}: {rate:.4g} s wall per simulated s, {per_exchange:.1f} DEM steps per fluid "
                  f"step ({n * per_exchange / model.fluid_dt / rate:.3g} particle-steps/s)", flush=True)
        t_ck, t_snap = _output_costs(sim, model, Path(tmp) / "outputs")
    print(f"one checkpoint {t_ck:.2f} s, one snapshot {t_snap:.2f} s")

    def rate_at(g):
        if g_last == g_first:
            return rates[g_first]
        return rates[g_first] + (g - g_first) / (g_last - g_first) * (rates[g_last] - rates[g_first])

    duration = sc.loading.duration
    seepage = sum(period * rate_at(g) for g, period in ramp)
    outputs = (duration / sc.output.checkpoint_interval) * t_ck + (duration / sc.output.snapshot_interval) * t_snap
    total = seepage + outputs
    print(f"seepage {seepage / 60:.1f} min + checkpoints and snapshots {outputs / 60:.1f} min "
          f"(packing not included: {'cached' if not args.specimen else 'given'} specimen)")
    print(f"projected wall time of {args.scenario.relative_to(HERE.parent) if args.scenario.is_relative_to(HERE.parent) else args.scenario}: "
          f"{total / 60:.1f} min on {args.threads} threads"
          + (f", drag_update = {args.drag_update!r}" if args.drag_update else "")
          + (f", grain_order = {args.grain_order!r}" if args.grain_order else ""))
    if args.lammps_rate:
        print(normalised_line(total, args.lammps_rate, "projected wall time"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
