"""Packing wall time of the reference specimens (issue 3).

Packs the test model (Ø 20 x 40 mm, n0 = 0.35, 7.5 + 0.75 mm 4:1 by mass) and, with
``--prototype``, the prototype (Ø 40 x 80 mm, n0 = 0.30), with the run's DEM settings
(dt = 2e-7 s, E* = 1e8 Pa, kappa* = 1.25, mu = 0.5), and prints wall time, grain
counts, porosity and the equilibrium figures. Timing includes placement and all
cycling, not the first Numba compilation (a tiny specimen is packed first).

Each gravity stage gets ``--max-steps`` (default 150k, as examples/test-model.toml).

usage: python benchmarks/pack_time.py [--prototype] [--threads 2] [--seed 1]
                                      [--max-steps 150000] [-o DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numba  # noqa: E402

from erodem.specimen import DemSettings, Fraction, Grading, SampleSpec, generate  # noqa: E402
from erodem.specimen.benchmark import prototype_spec, test_model_spec  # noqa: E402
from erodem.specimen.io import save_specimen  # noqa: E402


def warm_up() -> None:
    """Compile the kernels on a tiny specimen (serial and parallel paths)."""
    g = Grading([Fraction.single(2e-3, 0.8), Fraction.single(1e-3, 0.2)])
    generate(SampleSpec(0.01, 0.01, g, porosity=0.5, seed=0))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--prototype", action="store_true", help="also pack the prototype")
    ap.add_argument("--only-prototype", action="store_true")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-steps", type=int, default=150_000, help="budget per settling stage")
    ap.add_argument("-o", "--out", type=Path, default=None, help="write the specimens here")
    args = ap.parse_args(argv)
    numba.set_num_threads(args.threads)
    print(f"erodem pack_time: numba {numba.__version__}, {os.cpu_count()} CPUs, "
          f"{args.threads} threads", flush=True)
    warm_up()
    cases = [] if args.only_prototype else [("test model", test_model_spec)]
    if args.prototype or args.only_prototype:
        cases.append(("prototype", prototype_spec))
    for label, make in cases:
        spec = make(seed=args.seed, max_steps=args.max_steps)
        t0 = time.perf_counter()
        sp = generate(spec, dem=DemSettings())
        wall = time.perf_counter() - t0
        r = sp.report
        print(f"\n== {label}: {sum(r.counts.values()):,} grains, wall time {wall:.1f} s "
              f"({wall / 60:.1f} min) ==", flush=True)
        print(r.table(), flush=True)
        if args.out:
            save_specimen(sp, args.out / f"{spec.name}.specimen.h5")
    return 0


if __name__ == "__main__":
    sys.exit(main())
