"""A speed lever on a real coupled workload, measured against the exact kernels back to back.

Builds the coupled model of a scenario twice from one specimen file (the quick default by
default; ``--scenario`` e.g. examples/prototype-ramp.toml), one with the exact kernels and
one with the lever (``--lever fast_math``: ``DEMEngine.fast_math = True``; ``--lever
drag_update``: ``coupling.drag_update = "exchange"``, the drag coefficient held over each
exchange), warms both up,
then runs ``--exchanges`` exchanges on each, alternately, ``--rounds`` times. Printed per
round: wall and process-CPU milliseconds per exchange of each, and the ratio exact / lever
(> 1: the lever is faster); then the medians. The CPU ratio is the steadier one on a shared
machine (the 2-thread prototype's CPU time counts both threads).

usage: python benchmarks/speed_levers.py SPECIMEN.h5 [--scenario TOML] [--threads 1]
       [--exchanges 100] [--rounds 4] [--gradient I] [--lever fast_math|drag_update]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


LEVERS = ("fast_math", "drag_update")


def _model(sc, specimen_file: str, threads: int, gradient: float | None, lever: str | None):
    from erodem.simulation.build import build_model
    from erodem.specimen.io import load_specimen

    model, _ = build_model(sc, load_specimen(specimen_file))
    model.engine.threads = threads
    if gradient is not None:
        model.gradient = gradient
    if lever == "fast_math":
        model.engine.fast_math = True
    elif lever == "drag_update":
        model.drag_update = "exchange"
    return model


def main(argv=None) -> int:
    from erodem.config.scenario import load_scenario, parse_scenario_text
    from erodem.simulation import DEFAULT_SCENARIO

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("specimen")
    ap.add_argument("--scenario", help="scenario TOML (default: the embedded quick one)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--exchanges", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--gradient", type=float, help="a constant gradient instead of the ramp")
    ap.add_argument("--lever", choices=LEVERS, default="fast_math")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario) if args.scenario else parse_scenario_text(DEFAULT_SCENARIO)
    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(args.threads)
    models = {"exact": _model(sc, args.specimen, args.threads, args.gradient, None),
              args.lever: _model(sc, args.specimen, args.threads, args.gradient, args.lever)}
    for m in models.values():
        m.advance(n_exchanges=args.warmup)
    ratios_wall, ratios_cpu = [], []
    for r in range(args.rounds):
        res = {}
        for name, m in models.items():
            t0, c0 = time.perf_counter(), time.process_time()
            m.advance(n_exchanges=args.exchanges)
            res[name] = ((time.perf_counter() - t0) * 1e3 / args.exchanges,
                         (time.process_time() - c0) * 1e3 / args.exchanges)
        (we, ce), (wl, cl) = res["exact"], res[args.lever]
        ratios_wall.append(we / wl)
        ratios_cpu.append(ce / cl)
        print(f"round {r + 1}: exact {we:.2f} ms wall / {ce:.2f} ms CPU per exchange; {args.lever} "
              f"{wl:.2f} / {cl:.2f}; exact / {args.lever}: wall {we / wl:.3f}, CPU {ce / cl:.3f}",
              flush=True)
    n = models["exact"].engine.state.n
    print(f"{n} grains, {args.threads} thread(s), {args.rounds} x {args.exchanges} exchanges each, "
          f"alternated: exact / {args.lever} median wall {statistics.median(ratios_wall):.3f}, "
          f"CPU {statistics.median(ratios_cpu):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
