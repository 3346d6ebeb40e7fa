"""Where a real coupled run's time goes, pass by pass (issue 24 item 1).

Builds the coupled model of a scenario on a specimen file (the quick default by default;
``--scenario examples/prototype-ramp.toml`` with its specimen for the prototype), runs
``--warmup`` exchanges, then ``--exchanges`` timed ones, and prints:

* per exchange, wall [ms]: the DEM (``engine.run_for``: the compiled step loop, list
  rebuilds, the time-step assessment at each rebuild, the rest of the call) and the exchange
  (mapping, fluid, the rest: erosion bookkeeping, diagnostics), from the model's timers and
  wrappers round the engine's methods;
* at the final state, the step's two passes apart, on one thread (the serial twins,
  alternated, ``--reps`` rounds; thread CPU time, min and median): the pair pass
  (``pair_forces``), the grain pass with the run's drag law (its coefficient held over the exchange when the run holds it), the same grain pass with the
  null drag law (the drag's share), and, where the engine has them, the fast-math twins
  (``DEMEngine.fast_math``); and a rebuild (list, stiffnesses, time-step bound), an
  exchange, and the kernel call's fixed cost (``engine._advance(0)``: bundles and dispatch).

Output rows, monitors and snapshots (``Simulation.run``'s events) are not in the loop here;
``py-spy record`` on ``erodem run`` gives their share (benchmarks/RESULTS.md).

usage: python benchmarks/workload_passes.py SPECIMEN.h5 [--scenario TOML] [--threads 1]
       [--exchanges 300] [--warmup 20] [--reps 5] [--gradient I]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def _timed(obj, name, totals, counts):
    """Wrap ``obj.name`` to add its wall time to ``totals[name]``."""
    inner = getattr(obj, name)

    def wrapper(*a, **k):
        t = time.perf_counter()
        try:
            return inner(*a, **k)
        finally:
            totals[name] += time.perf_counter() - t
            counts[name] += 1

    setattr(obj, name, wrapper)
    return inner


def _cpu_us(f, calls: int, reps: int) -> tuple[float, float]:
    """(min, median) thread-CPU microseconds per call of ``f`` over ``reps`` rounds."""
    per = []
    for _ in range(reps):
        t = time.thread_time()
        for _ in range(calls):
            f()
        per.append((time.thread_time() - t) / calls * 1e6)
    return min(per), statistics.median(per)


def main(argv=None) -> int:
    from erodem.config.scenario import load_scenario, parse_scenario_text
    from erodem.integrate import bundles, leapfrog
    from erodem.simulation import DEFAULT_SCENARIO
    from erodem.simulation.build import build_model
    from erodem.specimen.io import load_specimen

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("specimen")
    ap.add_argument("--scenario")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--exchanges", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--gradient", type=float, help="a constant gradient instead of the ramp")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario) if args.scenario else parse_scenario_text(DEFAULT_SCENARIO)
    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(args.threads)
    model, _ = build_model(sc, load_specimen(args.specimen))
    model.engine.threads = args.threads
    if args.gradient is not None:
        model.gradient = args.gradient
    eng = model.engine
    totals = dict.fromkeys(("rebuild", "_assess_timestep", "_advance"), 0.0)
    counts = dict.fromkeys(totals, 0)
    raw = {name: _timed(eng, name, totals, counts) for name in totals}
    model.advance(n_exchanges=args.warmup)
    for k in totals:
        totals[k], counts[k] = 0.0, 0
    tm = model.timers
    tm.dem = tm.exchange = tm.mapping = tm.fluid = 0.0
    s0, t0 = eng.steps, time.perf_counter()
    model.advance(n_exchanges=args.exchanges)
    wall = time.perf_counter() - t0
    steps = eng.steps - s0
    ms = 1e3 / args.exchanges
    s, nb, g = eng.state, eng.neighbors, eng.grains
    touching = int((nb.half_overlap > 0).sum())
    print(f"{sc.name}")
    print(f"grains {s.n}, listed pairs {nb.n_pairs} ({nb.n_pairs / s.n:.2f} a grain), touching {touching} "
          f"(Z = {2 * touching / s.n:.3f}), {args.threads} thread(s), dt {eng.dt:.3g} s")
    print(f"{args.exchanges} exchanges: {steps} steps ({steps / args.exchanges:.1f} an exchange), "
          f"{counts['rebuild']} rebuilds, wall {wall:.2f} s")
    kern = totals["_advance"]
    print(f"per exchange, wall [ms]: total {wall * ms:.3f} = DEM {tm.dem * ms:.3f} [step loop {kern * ms:.3f}, "
          f"rebuilds {totals['rebuild'] * ms:.3f}, time-step bound {totals['_assess_timestep'] * ms:.3f}, "
          f"rest of run_for {(tm.dem - kern - totals['rebuild'] - totals['_assess_timestep']) * ms:.3f}] "
          f"+ exchange {tm.exchange * ms:.3f} [mapping {tm.mapping * ms:.3f}, fluid {tm.fluid * ms:.3f}, "
          f"rest {(tm.exchange - tm.mapping - tm.fluid) * ms:.3f}] + loop {(wall - tm.dem - tm.exchange) * ms:.3f}")
    # the passes apart, at the final state, one thread (private copies of what they write)
    pkn, pks, wkn, wks = eng._stiffness(False)
    mass, inertia = eng._masses()
    pp, pn, pf, pa = eng.walls.plane_arrays()
    cc, cr, cf, ca = eng.walls.cylinder_arrays()
    ctl = bundles.StepControls(
        dt=eng.dt, gx=float(eng.gravity[0]), gy=float(eng.gravity[1]), gz=float(eng.gravity[2]),
        local_damping=eng.local_damping, half_skin2=1.0, max_overlap_ratio=eng.runaway_overlap_ratio,
        period_x=float(eng._period[0]), period_y=float(eng._period[1]), period_z=float(eng._period[2]))
    grains = bundles.Grains(s.x.copy(), s.v.copy(), s.omega.copy(), s.radius, mass, inertia, s.friction,
                            s.fixed, wkn, wks, s.force.copy(), s.torque.copy())
    contacts = bundles.Contacts(nb.row_ptr, nb.col, pkn, pks, nb.shear.copy(), nb.half_overlap.copy(),
                                nb.normal_force.copy(), nb.x_build, nb.chunk_rows(1),
                                np.zeros((1, s.n, 3)), np.zeros((1, s.n, 3)),
                                np.zeros((1, s.n), dtype=np.uint8))
    walls = bundles.Walls(pp, pn, pf, pa, g.plane_shear.copy(), g.plane_fn.copy(), cc, cr, cf, ca,
                          g.cyl_shear.copy(), g.cyl_fn.copy(), eng.walls.plane_pass_radius(),
                          eng._walls_near(eng.walls.kernel_arrays()))
    fluid = bundles.Fluid(g.f_ext, g.fluid_u, g.fluid_n, g.drag.copy(), g.drag_beta.copy(),
                          model.density, model.viscosity, int(eng.hold_drag))
    status = np.zeros(4, dtype=np.int64)
    par = eng._params

    def grain_pass(drag, fast=False):
        extra = {"fastmath": True} if fast else {}
        return leapfrog.specialise(leapfrog.grain_update, f"grain_update__{drag}__serial", parallel=False,
                                   drag_law=leapfrog._registered_drag_law(drag).force, **extra)

    passes = {"pair pass": lambda: leapfrog.pair_forces_serial(ctl, par, grains, contacts, status)}
    gp, g0 = grain_pass(eng.drag_law), grain_pass("none")
    passes[f"grain pass ({eng.drag_law})"] = lambda: gp(ctl, par, grains, contacts, walls, fluid, status)
    passes["grain pass (no drag)"] = lambda: g0(ctl, par, grains, contacts, walls, fluid, status)
    if hasattr(leapfrog, "_pair_forces_fastmath"):
        pf_fast, gp_fast = leapfrog._pair_forces_fastmath(False), grain_pass(eng.drag_law, True)
        passes["pair pass, fast-math"] = lambda: pf_fast(ctl, par, grains, contacts, status)
        passes[f"grain pass ({eng.drag_law}), fast-math"] = lambda: gp_fast(ctl, par, grains, contacts,
                                                                             walls, fluid, status)
    calls = max(3, 200_000 // max(s.n, 1))
    for f in passes.values():
        f()
    res = {k: [] for k in passes}
    for _ in range(args.reps):  # alternated rounds
        for k, f in passes.items():
            res[k].append(_cpu_us(f, calls, 1)[0])
    print(f"one thread, thread-CPU us a call (min / median of {args.reps} alternated rounds of {calls}):")
    for k, v in res.items():
        print(f"  {k:34s} {min(v):10.1f} / {statistics.median(v):10.1f}  ({1e3 * statistics.median(v) / s.n:.1f} ns a grain)")

    def rebuild():
        raw["rebuild"]()
        eng._stiffness(eng.state.n >= 4000)
        raw["_assess_timestep"]()

    few = max(3, 20_000 // max(s.n, 1))
    print(f"  {'rebuild (list, stiffness, bound)':34s} {_cpu_us(rebuild, few, 3)[0]:10.1f}")
    print(f"  {'exchange':34s} {_cpu_us(model.exchange, few, 3)[0]:10.1f}")
    print(f"  {'step call fixed cost (_advance(0))':34s} {_cpu_us(lambda: raw['_advance'](0), 300, 3)[0]:10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
