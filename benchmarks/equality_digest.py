"""Bitwise equality of the DEM across code versions: SHA-256 digests of the state after N steps.

Runs three beds and prints one digest line per bed and thread count, of ``x, v, omega,
force, torque`` and the pair shear history (``neighbors.shear``) after the steps:

* ``cylinder``: the cylinder bed of ``periodic_dem.py`` (37,122 grains, live: gravity and
  local damping, so grains move, contacts open and the list is rebuilt);
* ``periodic``: the periodic bed of ``periodic_dem.py`` (40,000 grains, live);
* ``coupled``: the quick default's coupled model (932 grains: DEM, exchanges, mapping,
  fluid) for ``--exchanges`` exchanges from a specimen file (``--specimen``; skipped
  without one).

Run it at two commits (or with and without a lever) and compare the lines: equal digests
mean bitwise equal results. Threads 1 run the serial kernels, 2 the parallel ones (above
``PARALLEL_MIN_GRAINS``).

usage: python benchmarks/equality_digest.py [--steps 300] [--threads 1 2] [--specimen FILE]
       [--exchanges 200] [--fast-math]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from periodic_dem import cylinder_bed, periodic_bed  # noqa: E402


def digest(engine) -> str:
    """SHA-256 (first 16 hex digits) of the grains' state and the pairs' shear history."""
    h = hashlib.sha256()
    s = engine.state
    for a in (s.x, s.v, s.omega, s.force, s.torque, engine.neighbors.shear):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--specimen", help="the quick default's specimen.h5 (for the coupled bed)")
    ap.add_argument("--exchanges", type=int, default=200)
    ap.add_argument("--fast-math", action="store_true", help="engine.fast_math = True")
    ap.add_argument("--only", choices=("cylinder", "periodic", "coupled"))
    args = ap.parse_args(argv)
    for threads in args.threads:
        from erodem.threads import use_threads  # OpenMP first, then the thread count
        use_threads(threads)
        for name, make in (("cylinder", cylinder_bed), ("periodic", periodic_bed)):
            if args.only not in (None, name):
                continue
            eng = make()
            eng.fast_math = args.fast_math
            eng.run(args.steps)
            print(f"{name:9s} threads {threads}: {digest(eng)}  ({eng.state.n} grains, {args.steps} steps, "
                  f"{eng.n_rebuilds} builds)", flush=True)
        if args.specimen and args.only in (None, "coupled"):
            from erodem.config.scenario import parse_scenario_text
            from erodem.simulation import DEFAULT_SCENARIO
            from erodem.simulation.build import build_model
            from erodem.specimen.io import load_specimen

            model, _ = build_model(parse_scenario_text(DEFAULT_SCENARIO), load_specimen(args.specimen))
            model.engine.fast_math = args.fast_math
            model.engine.threads = threads
            model.advance(n_exchanges=args.exchanges)
            eng = model.engine
            print(f"coupled   threads {threads}: {digest(eng)}  ({eng.state.n} grains, {eng.steps} steps, "
                  f"{args.exchanges} exchanges, {eng.n_rebuilds} builds)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
