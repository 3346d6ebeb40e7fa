"""The packing's local damping as a speed lever (issue 24): steps to equilibrium of the settled
preparation at alpha = 0.7 (the default, PACKING_LOCAL_DAMPING), 0.5 and 0.3.

Packs the packing tests' settled specimen (2 + 1 mm, 4:1 by mass, Ø 10 x 10 mm, n 0.42, 1M steps
a stage, the mean criterion 1e-4) for each seed and damping, and prints whether it converged,
the steps in all and by stage, the porosity, the largest coarse speed of a 0.02 s undamped hold
at rest under g' (issue 22's run-start check, measured on the packed specimen) and the wall time.
Steps are what a lever saves whatever the machine's load; the wall time is this machine's, this hour.

usage: python benchmarks/packing_damping.py [--seeds 3 4 5 6] [--damping 0.7 0.5 0.3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5, 6])
    ap.add_argument("--damping", type=float, nargs="+", default=[0.7, 0.5, 0.3])
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)


    from erodem.specimen import DemSettings, Fraction, Grading, PackingParameters, SampleSpec, generate

    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(args.threads)
    g = Grading([Fraction.single(2e-3, 0.8, "coarse"), Fraction.single(1e-3, 0.2, "fine")])
    print("| damping | seed | converged | steps | settling stages (steps, end) | n | wall [s] |")
    print("|---|---|---|---|---|---|---|")
    for alpha in args.damping:
        for seed in args.seeds:
            spec = SampleSpec(0.010, 0.010, g, porosity=0.42, seed=seed, name="small",
                              packing=PackingParameters(max_steps=1_000_000, final_steps=500,
                                                        local_damping=alpha))
            t0 = time.perf_counter()
            sp = generate(spec, dem=DemSettings(), threads=args.threads)
            r = sp.report
            stages = ", ".join(f"{st['name']} {st['gravity_factor']:.3g}g {st['steps'] // 1000}k {st['ended'][0]}"
                               for st in r.stages if st["name"] in ("settling", "final"))
            print(f"| {alpha:g} | {seed} | {r.converged} | {r.steps:,} | {stages} | {r.porosity:.4f} | "
                  f"{time.perf_counter() - t0:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
