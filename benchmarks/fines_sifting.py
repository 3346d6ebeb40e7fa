"""Do the fines of a layered specimen sift through its skeleton once gravity is on? (issue 22)

The layered preparation compacts each layer with gravity off and then settles the specimen
under its submerged weight. On the 2 + 1 mm soil (size ratio 2: the skeleton's pore throats,
~0.155 D = 0.31 mm, are narrower than the 1 mm fines) it comes to rest with its fines spread
evenly. On the test model's soil (7.5 / 0.75 mm, ratio 10: throats ~1.16 mm, wider than the
0.75 mm fines) it did not come to rest in 1M-step stages. This script measures why: it packs a
small periodic element of each soil layered, with the settling cut short (``--settle-steps``),
then holds it under its submerged weight at the packing's damping and prints, every
``--every`` s of simulated time, the fines' share of the solid by quarter of the height
(bottom to top), the fines' mean drop and the coarse grains' [mm], the share of fines with no
contact, and the unbalanced-force ratio.

usage: python benchmarks/fines_sifting.py [--soil test-model|two-one] [--time 0.1] [--threads 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: soil -> (coarse d [m], fine d [m], cell width [m], height [m], porosity)
SOILS = {
    # the test model's soil in the narrowest cell the minimum image allows for 7.5 mm
    # (2 (d_max + skin) = 15.2 mm; the soil-element study's 17.72 mm), 20 mm tall (two layers)
    "test-model": (7.5e-3, 0.75e-3, 0.01772453850905516, 0.020, 0.35),
    # the layered tests' 2 + 1 mm soil in a 10 mm cell
    "two-one": (2e-3, 1e-3, 0.010, 0.008, 0.42),
    # the experiment's soil as ranges (5-10 / 0.5-1.0 mm) at its n 0.23, in the narrowest cell
    # the minimum image allows (2 (d_max + the check's skin allowance) = 22 mm: 23 mm), two 10 mm layers
    "experiment": ((5e-3, 10e-3), (0.5e-3, 1e-3), 0.023, 0.020, 0.23),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--soil", choices=sorted(SOILS), default="test-model")
    ap.add_argument("--time", type=float, default=0.1, help="simulated hold [s]")
    ap.add_argument("--every", type=float, default=0.01, help="print interval [s]")
    ap.add_argument("--settle-steps", type=int, default=20_000, help="the packing's stage budget")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--layers", type=int, default=2)
    ap.add_argument("--compaction", choices=["piston", "growth"], default=None,
                    help="how a layer reaches its height (default: sample.layered.compaction)")
    ap.add_argument("--height", type=float, default=None, help="container height [m] (default: the soil's)")
    ap.add_argument("--compaction-stress", type=float, default=None,
                    help="the piston's stress [Pa] (default: sample.layered.compaction_stress)")
    ap.add_argument("--placement-solid-fraction", type=float, default=None,
                    help="solid fraction of a layer's loose band (default: LAYER_PLACEMENT_SOLID_FRACTION)")
    ap.add_argument("--effective-modulus", type=float, default=None,
                    help="E* [Pa] of the packing and the hold (default: the run's, 1e8)")
    args = ap.parse_args(argv)

    import numpy as np

    from erodem.specimen import (
        DemSettings,
        Fraction,
        Grading,
        LayeredParameters,
        PackingParameters,
        SampleSpec,
    )
    from erodem.specimen.common import make_engine, submerged_gravity_factor
    from erodem.specimen.measure import (
        contact_free_share,
        equilibrium_ratio,
        fines_share_profile,
        sample_height,
    )
    from erodem.specimen.pack import generate
    from erodem.specimen.settling import StageRunner
    from erodem.units import GRAVITY_M_S2

    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(args.threads)
    # the settling under the submerged weight cut short (the pistons keep their budget):
    # what follows is measured here, with the engine in hand
    settle = StageRunner.settle

    def short_settle(runner, stage, *, limit, **kwargs):
        if stage in ("settling", "final"):
            limit = min(limit, args.settle_steps)
            kwargs["minimum"] = min(kwargs.get("minimum", 0), limit)
        return settle(runner, stage, limit=limit, **kwargs)

    StageRunner.settle = short_settle
    import erodem.specimen.layered as layered

    if args.placement_solid_fraction is not None:
        layered.LAYER_PLACEMENT_SOLID_FRACTION = args.placement_solid_fraction
    dc, df, width, height, porosity = SOILS[args.soil]
    height = args.height or height
    layer_keys = {k: v for k, v in (("compaction_stress", args.compaction_stress),
                                    ("compaction", args.compaction)) if v is not None}

    def fraction(d, share, name):
        if isinstance(d, tuple):
            return Fraction(diameter_min=d[0], diameter_max=d[1], mass_fraction=share, name=name)
        return Fraction.single(d, share, name)

    grading = Grading([fraction(dc, 0.8, "coarse"), fraction(df, 0.2, "fine")])
    dc = dc[1] if isinstance(dc, tuple) else dc  # the largest coarse and fine diameters below
    df = df[1] if isinstance(df, tuple) else df
    spec = SampleSpec(None, height, grading, porosity=porosity, seed=args.seed, preparation="layered",
                      container_kind="periodic", container_width=width,
                      layered=LayeredParameters(layers=args.layers, **layer_keys),
                      packing=PackingParameters(final_steps=200))
    t0 = time.perf_counter()
    dem = DemSettings() if args.effective_modulus is None else DemSettings(effective_modulus=args.effective_modulus)
    specimen = generate(spec, dem=dem, threads=args.threads)
    rep = specimen.report
    print(f"{args.soil} (seed {args.seed}, {args.layers} layers in {height * 1e3:.0f} mm, "
          f"{spec.layered.compaction}, piston "
          f"{spec.layered.compaction_stress:g} Pa, E* {dem.effective_modulus:g} Pa): {specimen.state.n} grains, n {rep.porosity:.3f}, packed in {time.perf_counter() - t0:.0f} s "
          f"(settling cut at {args.settle_steps} steps a stage; ratio {rep.unbalanced_force_ratio:.2e})", flush=True)
    engine = make_engine(specimen, dt=None, local_damping=spec.packing.local_damping)
    engine.dt = 0.9 * min(engine.critical_timestep().critical, 50 * specimen.dem.timestep)
    engine.gravity[:] = submerged_gravity_factor(spec.density) * np.asarray(GRAVITY_M_S2)
    s = engine.state
    fine = s.radius < 0.5 * (dc + df) / 2
    z0 = s.x[:, 2].copy()
    top = sample_height(s.x, s.radius)
    print(f"dt {engine.dt:.3g} s; gravity time sqrt(d_coarse / g') = "
          f"{np.sqrt(dc / (9.81 * submerged_gravity_factor(spec.density))):.3f} s", flush=True)
    print("t [s]  | fines share by quarter, bottom to top | fines' drop [mm] | coarse drop [mm] | "
          "fines without contact | ratio")
    steps = max(1, int(round(args.every / engine.dt)))
    t = 0.0
    while True:
        share = fines_share_profile(s.x, s.radius, top, 4)
        drop_f = 1e3 * float(np.mean(z0[fine] - s.x[fine, 2]))
        drop_c = 1e3 * float(np.mean(z0[~fine] - s.x[~fine, 2]))
        print(f"{t:6.3f} | {' / '.join(f'{x:.3f}' for x in share)} | {drop_f:8.3f} | {drop_c:8.3f} | "
              f"{contact_free_share(engine, np.nonzero(fine)[0]):.3f} | {equilibrium_ratio(engine):.2e}", flush=True)
        if t >= args.time - 1e-12:
            break
        engine.run(steps)
        t += steps * engine.dt
    return 0


if __name__ == "__main__":
    sys.exit(main())
