"""Where a DEM step's time goes: the passes of case (a) of ``dem_throughput.py``, timed apart.

One thread, the serial twins of the passes, called alternately as the step calls them (so
each pass finds the cache the other leaves). Printed per grain and step, the median over
``--reps`` rounds of ``--steps`` steps, in thread CPU time (less disturbed by other
processes than the wall clock; compare runs of one session, not across machines):

* pair pass: the linear law on every listed pair (``leapfrog.pair_forces``);
* grain pass: buffer reduction, walls, gravity, damping, update (``leapfrog.grain_update``);
* pair scan: the pair pass with every radius scaled by 0.9, so that no pair touches: the
  cost of visiting the list (index, partner centre and radius, distance test) alone;
* rebuild: one Verlet list build with history carry-over, and the stiffnesses of the list.

usage: python benchmarks/dem_passes.py [--steps 200] [--reps 5] [--skin 0.1]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from dem_throughput import case_a  # noqa: E402
from erodem.integrate import bundles, leapfrog  # noqa: E402

#: radius scale of the scan-only measurement: every listed pair opens (gaps in the
#: settled bed are below 0.1 r)
SCAN_RADIUS_SCALE = 0.9


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--skin", type=float, default=None,
                    help="Verlet skin / smallest diameter (default: the engine's)")
    args = ap.parse_args(argv)
    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(1)
    eng = case_a(args.skin)
    eng.run(50)
    s, nb, g = eng.state, eng.neighbors, eng.grains
    pkn, pks, wkn, wks = eng._stiffness(False)
    mass, inertia = eng._masses()
    pp, pn, pf, pa = eng.walls.plane_arrays()
    cc, cr, cf, ca = eng.walls.cylinder_arrays()
    ctl = bundles.StepControls(dt=eng.dt, gx=0.0, gy=0.0, gz=-9.81, local_damping=0.0,
                               half_skin2=1.0, max_overlap_ratio=eng.runaway_overlap_ratio)
    grains = bundles.Grains(s.x, s.v, s.omega, s.radius, mass, inertia, s.friction, s.fixed,
                            wkn, wks, s.force, s.torque)
    contacts = bundles.Contacts(nb.row_ptr, nb.col, pkn, pks, nb.shear, nb.half_overlap,
                                nb.normal_force, nb.x_build, nb.chunk_rows(1),
                                np.zeros((1, s.n, 3)), np.zeros((1, s.n, 3)),
                                np.zeros((1, s.n), dtype=np.uint8))
    walls = bundles.Walls(pp, pn, pf, pa, g.plane_shear, g.plane_fn, cc, cr, cf, ca,
                          g.cyl_shear, g.cyl_fn, eng.walls.plane_pass_radius(),
                          eng._walls_near(eng.walls.kernel_arrays()))
    fluid = bundles.Fluid(g.f_ext, g.fluid_u, g.fluid_n, g.drag, g.drag_beta, 1000.0, 1.0e-3)
    status = np.zeros(4, dtype=np.int64)
    params = eng._params
    grain_pass = leapfrog.specialise(
        leapfrog.grain_update, "grain_update__none__serial", parallel=False,
        drag_law=leapfrog._registered_drag_law("none").force)

    def pair():
        leapfrog.pair_forces_serial(ctl, params, grains, contacts, status)

    def grain():
        grain_pass(ctl, params, grains, contacts, walls, fluid, status)

    pair()
    grain()
    per_grain = 1e9 / (args.steps * s.n)
    tp, tg = [], []
    for _ in range(args.reps):
        a = b = 0.0
        for _ in range(args.steps):
            t0 = time.thread_time()
            pair()
            t1 = time.thread_time()
            grain()
            a += t1 - t0
            b += time.thread_time() - t1
        tp.append(a * per_grain)
        tg.append(b * per_grain)
    contacts_n = int(np.count_nonzero(nb.half_overlap > 0))
    print(f"case a: N = {s.n}, {nb.n_pairs / s.n:.3f} listed pairs and {contacts_n / s.n:.3f} "
          f"contacts per grain (skin {eng.skin:.3g} m), 1 thread, median of {args.reps} x "
          f"{args.steps} steps")
    print(f"pair pass:  {np.median(tp):6.1f} ns per grain-step")
    print(f"grain pass: {np.median(tg):6.1f} ns per grain-step")
    radius = s.radius.copy()
    s.radius *= SCAN_RADIUS_SCALE
    pair()
    scan = []
    for _ in range(args.reps):
        t0 = time.thread_time()
        for _ in range(args.steps):
            pair()
        scan.append((time.thread_time() - t0) * per_grain)
    s.radius[:] = radius
    print(f"pair scan:  {np.median(scan):6.1f} ns per grain-step (no pair touching)")
    t0 = time.perf_counter()
    eng.rebuild()
    t1 = time.perf_counter()
    eng._stiffness(False)
    t2 = time.perf_counter()
    print(f"rebuild:    {(t1 - t0) * 1e3:6.1f} ms, stiffnesses {(t2 - t1) * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
