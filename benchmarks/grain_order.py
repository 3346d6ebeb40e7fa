"""The grains' order in memory as a speed lever (dem.grain_order, erodem.specimen.order).

Builds a scenario's coupled model on a packed specimen twice, in the specimen's order
("packed") and sorted by cell ("spatial"), and times the same window of exchanges at one
gradient in each, alternated over rounds (these VMs drift within minutes: a ratio is read
within a round). Prints, per round and order, ms per DEM step (the exchange's mapping and
fluid step included), grain-steps per second, and the median slot distance of the listed
pairs (the locality the sort buys), then the ratio packed / spatial per round.

usage: python benchmarks/grain_order.py [SCENARIO] --specimen FILE [--threads 2]
                                        [--gradient 1] [--exchanges 40] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

HERE = Path(__file__).resolve().parent
DEFAULT_SCENARIO = HERE.parent / "examples" / "prototype-ramp.toml"
#: exchanges run before the clock starts (compilation, the first mapping)
WARMUP_EXCHANGES = 5


def window(scenario, specimen: str, order: str, gradient: float, exchanges: int) -> tuple[float, int, float]:
    """(seconds per DEM step, grains, median slot distance of the listed pairs)."""
    from erodem.config.scenario import load_scenario
    from erodem.simulation import Simulation
    from erodem.specimen.order import index_spread

    doc = scenario.to_toml_dict()
    doc["sample"] = {"file": specimen}
    doc["dem"]["grain_order"] = order
    doc["loading"] = {"gradient": {"kind": "constant", "value": gradient}, "duration": 1.0}
    with tempfile.TemporaryDirectory() as folder:
        sim = Simulation(load_scenario(doc), Path(folder))
        model = sim.build()
        model.advance(n_exchanges=WARMUP_EXCHANGES)
        eng = model.engine
        steps0, t0 = eng.steps, time.perf_counter()
        model.advance(n_exchanges=exchanges)
        per_step = (time.perf_counter() - t0) / (eng.steps - steps0)
        nb = eng.neighbors
        return per_step, eng.state.n, index_spread(nb.first, nb.col)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", type=Path, default=DEFAULT_SCENARIO)
    ap.add_argument("--specimen", required=True, help="a packed specimen (HDF5) for the scenario's container")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--gradient", type=float, default=1.0)
    ap.add_argument("--exchanges", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)

    import numba

    from erodem.config.scenario import load_scenario

    numba.set_num_threads(args.threads)
    scenario = load_scenario(args.scenario)
    print(f"{args.scenario.name} on {args.specimen}, {args.threads} thread(s), i = {args.gradient:g}, "
          f"{args.exchanges} exchanges a window", flush=True)
    for r in range(args.rounds):
        per = {}
        for order in ("packed", "spatial") if r % 2 == 0 else ("spatial", "packed"):
            per[order], n, spread = window(scenario, args.specimen, order, args.gradient, args.exchanges)
            print(f"round {r} {order:8s}: {per[order] * 1e3:.3f} ms a step, {n / per[order]:.3g} grain-steps/s, "
                  f"median slot distance of the listed pairs {spread:.0f}", flush=True)
        print(f"round {r}: packed / spatial = {per['packed'] / per['spatial']:.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
