"""Coupling robustness on a packed specimen: does a bed below initiation stay at rest?

Loads a specimen (``erodem pack ... -o specimen.h5``), applies a constant gradient with the
chosen porosity method, fluid mode and storage term, and prints per exchange block the range
of the excess pressure relative to the inlet value, the lowest cell porosity, the fastest
fine and coarse grain and the contact count. The last line is the verdict against the bound
of issue 12 (p' within [-0.05, 1.05] p_in, grains below ``--speed-bound``).

    python benchmarks/coupling_stability.py specimen.h5 --gradient 0.25 --duration 5e-3 \
        --method exact --mode transient --rate exchange
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SCENARIO = """
name = "coupling stability"
seed = 1
[sample]
file = "{specimen}"
[dem]
timestep = {dt}
effective_modulus = 1e8
stiffness_ratio = 1.25
friction = 0.5
wall_friction = 0.5
[fluid]
cell_size = {cell}
porosity_method = "{method}"
mode = "{mode}"
headroom = 0.02
[coupling]
interval = {interval}
[loading]
gradient = {{ kind = "constant", value = {gradient} }}
duration = {duration}
"""

#: Pressure bound of issue 12 item 3, as fractions of the inlet excess pressure.
PRESSURE_BOUND = (-0.05, 1.05)


def _cell_report(model, cell, prev_nf) -> str:
    """What sits in a cell: porosity (grains', fluid's), storage rate, its grains and their speeds."""
    grid, s, w = model.grid, model.engine.state, model.weights
    flat = int(np.ravel_multi_index(cell, grid.shape))
    nf = model.fluid_porosity
    dndt = (nf[cell] - prev_nf[cell]) / model.fluid_dt if prev_nf is not None else float("nan")
    members = np.nonzero(np.any(w.cell_index == flat, axis=1))[0]
    speeds = np.linalg.norm(s.v[members], axis=1) if members.size else np.zeros(1)
    big = members[s.radius[members] > 1.5 * s.radius.min()] if members.size else members
    return (f"cell {cell} inside fraction {grid.inside_fraction[cell]:.3f}, n grains {model.porosity[cell]:.4f} "
            f"fluid {nf[cell]:.4f}, dn/dt {dndt:+.3g} 1/s, V dn/dt {dndt * grid.inside_volume[cell]:+.3g} m3/s, "
            f"beta {model.cell_beta[cell]:.3g}, {members.size} grains ({big.size} coarse), fastest "
            f"{speeds.max():.4f} m/s; coarse speeds {np.round(np.linalg.norm(s.v[big], axis=1), 5).tolist()}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("specimen", type=Path)
    ap.add_argument("--gradient", type=float, default=0.25)
    ap.add_argument("--duration", type=float, default=5e-3, help="simulated time [s]")
    ap.add_argument("--method", default="exact", choices=("exact", "polyhedron", "centroid"))
    ap.add_argument("--mode", default="transient", choices=("transient", "darcy"))
    ap.add_argument("--rate", default="implicit", choices=("implicit", "exchange", "none"),
                    help="how grain motion enters dn/dt (CoupledModel.porosity_rate)")
    ap.add_argument("--filter-time", type=float, default=None,
                    help="[s] porosity low-pass filter (default 5e-4 s; 0 = off)")
    ap.add_argument("--interval", type=int, default=100, help="DEM steps per exchange")
    ap.add_argument("--dt", type=float, default=2e-7, help="DEM step [s]")
    ap.add_argument("--cell", type=float, default=5e-3, help="fluid cell size [m]")
    ap.add_argument("--speed-bound", type=float, default=0.05, help="largest grain speed allowed [m/s]")
    ap.add_argument("--report-every", type=float, default=5e-4, help="[s] between printed rows")
    ap.add_argument("--json", type=Path, help="write the series and verdict here")
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args(argv)


    from erodem.config.scenario import parse_scenario_text
    from erodem.simulation import Simulation

    if args.threads:
        from erodem.threads import use_threads  # OpenMP first, then the thread count
        use_threads(args.threads)
    text = SCENARIO.format(specimen=args.specimen.resolve(), dt=args.dt, cell=args.cell, method=args.method,
                           mode=args.mode, interval=args.interval, gradient=args.gradient,
                           duration=args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        sim = Simulation(parse_scenario_text(text), run_dir=tmp, scenario_text=text)
        model = sim.build()
    model.porosity_rate = args.rate
    if args.filter_time is not None:
        model.porosity_filter_time = args.filter_time
    eng, grid = model.engine, model.grid
    s = eng.state
    fine_r = s.radius.min()
    active = grid.active
    n_ex = int(round(args.duration / model.fluid_dt))
    every = max(1, int(round(args.report_every / model.fluid_dt)))
    rows = []
    worst = {"p_min": 0.0, "p_max": 0.0, "v_fine": 0.0, "v_coarse": 0.0}
    contacts0 = int(np.count_nonzero(eng.neighbors.half_overlap > 0))
    print(f"{args.specimen.name}: {s.n} grains, {args.method}, {args.mode}, rate={args.rate}, "
          f"i={args.gradient}, interval={args.interval}, dt={args.dt:g} s, {n_ex} exchanges; "
          f"contacts at start {contacts0}")
    print(f"{'t [ms]':>8} {'pmin/pin':>9} {'pmax/pin':>9} {'n_min':>6} {'v_fine':>8} {'v_coarse':>8} {'contacts':>8}")
    t0 = time.perf_counter()
    status = "ok"
    try:
        for k in range(n_ex):
            prev_nf = None if model.fluid_porosity is None else model.fluid_porosity.copy()
            model.advance(n_exchanges=1)
            d = model.last
            p = model.fields.pressure[active] / d.inlet_pressure if d.inlet_pressure else model.fields.pressure[active]
            speed = np.linalg.norm(s.v, axis=1)
            fine = s.radius <= fine_r * 1.5
            vf = float(speed[fine].max()) if fine.any() else 0.0
            vc = float(speed[~fine].max()) if (~fine).any() else 0.0
            if float(p.min()) < worst["p_min"]:
                worst["p_min"], worst["t_p_min"] = float(p.min()), eng.time
                cell = tuple(int(c) for c in np.argwhere(active)[int(np.argmin(p))])
                worst["cell_p_min"] = list(cell)
                if p.min() < PRESSURE_BOUND[0]:
                    print(f"  below the bound at t = {eng.time * 1e3:.3f} ms: {_cell_report(model, cell, prev_nf)}")
            if float(p.max()) > worst["p_max"]:
                worst["p_max"], worst["t_p_max"] = float(p.max()), eng.time
            worst["v_fine"] = max(worst["v_fine"], vf)
            worst["v_coarse"] = max(worst["v_coarse"], vc)
            if (k + 1) % every == 0 or k == n_ex - 1:
                nc = int(np.count_nonzero(eng.neighbors.half_overlap > 0))
                row = dict(t=eng.time, p_min=float(p.min()), p_max=float(p.max()),
                           n_min=float(model.porosity[active].min()), v_fine=vf, v_coarse=vc, contacts=nc)
                rows.append(row)
                print(f"{row['t'] * 1e3:8.2f} {row['p_min']:9.3f} {row['p_max']:9.3f} {row['n_min']:6.3f} "
                      f"{vf:8.4f} {vc:8.4f} {nc:8d}", flush=True)
    except Exception as err:  # a blow-up is a result here
        status = f"stopped: {type(err).__name__}: {str(err).splitlines()[0]}"
        print(status)
    wall = time.perf_counter() - t0
    steps = eng.steps
    quiet = (status == "ok" and worst["p_min"] >= PRESSURE_BOUND[0] and worst["p_max"] <= PRESSURE_BOUND[1]
             and max(worst["v_fine"], worst["v_coarse"]) <= args.speed_bound)
    print(f"wall {wall:.1f} s, {steps / wall:.0f} DEM steps/s, exchange share {model.timers.coupling_share:.1%}")
    print(f"lowest p' at t = {worst.get('t_p_min', 0) * 1e3:.3f} ms in cell {worst.get('cell_p_min')}, "
          f"highest at t = {worst.get('t_p_max', 0) * 1e3:.3f} ms")
    print(f"verdict: {'QUIET' if quiet else 'NOT QUIET'}: p'/p_in in [{worst['p_min']:.3f}, {worst['p_max']:.3f}] "
          f"(bound {PRESSURE_BOUND}), fastest fine {worst['v_fine']:.4f} m/s, coarse {worst['v_coarse']:.4f} m/s "
          f"(bound {args.speed_bound}); {status}")
    if args.json:
        args.json.write_text(json.dumps(dict(args={k: str(v) for k, v in vars(args).items()}, rows=rows,
                                             worst=worst, quiet=quiet, status=status, wall_s=wall,
                                             steps_per_s=steps / wall)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
