"""Share of a coupled CFD-DEM run's wall time spent outside the DEM kernels.

A bed of equal grains in vertical columns of touching spheres (simple cubic, every grain with
up to 6 contacts) fills the prototype container (40 mm x 80 mm) on the 6 x 6 x 15 grid of
8 mm cells; the coupled model runs at the default exchange interval (100 DEM steps of 2e-7 s,
fluid step 2e-5 s) under a constant gradient. Printed: grains, the wall time inside
``engine.run`` (contact pass, grain pass, Verlet rebuilds) and in the exchanges (mapping,
fluid step, interpolation, ``set_fluid``), and the exchange share (target <= 10 %).

Usage::

    python benchmarks/coupled_overhead.py [--diameter 2e-3] [--exchanges 20] [--method exact|polyhedron|centroid]

``--diameter 2e-3`` gives ~11k grains, ``1.2e-3`` ~52k.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numba
import numpy as np

from erodem.contact.linear import LinearContactModel
from erodem.coupling.cfddem import CoupledModel
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.fluid import FluidGrid, PorousFlowSolver
from erodem.state import ParticleState
from erodem.units import QUARTZ_DENSITY_KG_M3

#: prototype container and grid (research note): R = 20 mm, H = 80 mm, 8 mm cells, 6 x 6
RADIUS_M = 0.02
HEIGHT_M = 0.08
CELL_M = 0.008
HEADROOM_M = 0.04
N_LATERAL = 6
DEM_DT_S = 2e-7
GRADIENT = 0.3
WARMUP_EXCHANGES = 3


def column_bed(radius: float, height: float, d: float) -> np.ndarray:
    """Centres (n, 3) [m] of touching grains of diameter ``d`` in vertical columns on a
    square lattice of spacing ``d``, inside a cylinder of ``radius``, up to ``height``."""
    m = int(radius / d) + 1
    a = (np.arange(-m, m + 1) + 0.5) * d
    x, y = np.meshgrid(a, a, indexing="ij")
    keep = np.hypot(x, y) <= radius - 0.5 * d * 1.001
    z = 0.5 * d + d * np.arange(int(height / d))
    xy = np.stack([x[keep], y[keep]], axis=1)
    return np.concatenate([np.column_stack([xy, np.full(len(xy), zk)]) for zk in z])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--diameter", type=float, default=2e-3, help="grain diameter [m]")
    ap.add_argument("--exchanges", type=int, default=20, help="timed exchange cycles")
    ap.add_argument("--method", default="exact", choices=("exact", "polyhedron", "centroid"))
    args = ap.parse_args()

    x = column_bed(RADIUS_M, HEIGHT_M, args.diameter)
    state = ParticleState.from_arrays(x, 0.5 * args.diameter, QUARTZ_DENSITY_KG_M3, friction=0.5)
    engine = DEMEngine(state, WallSet.container(2 * RADIUS_M), LinearContactModel(), dt=DEM_DT_S)
    grid = FluidGrid(radius=RADIUS_M, sample_height=HEIGHT_M, cell_size=CELL_M,
                     headroom=HEADROOM_M, n_lateral=N_LATERAL)  # fmt: skip
    model = CoupledModel(engine, grid, PorousFlowSolver(grid), gradient=GRADIENT, method=args.method)

    print(f"python {platform.python_version()}, numba {numba.__version__}, "
          f"{numba.get_num_threads()} numba threads, {os.cpu_count()} cpus, "
          f"load {os.getloadavg()[0]:.2f}")  # fmt: skip
    print(f"grains {state.n}, d = {args.diameter * 1e3:g} mm, grid {grid.nx}x{grid.ny}x{grid.nz} "
          f"({grid.n_active} active), method {args.method}, interval {model.interval}")  # fmt: skip
    model.advance(n_exchanges=WARMUP_EXCHANGES)  # compile and settle the caches
    model.timers.__init__()
    wall0 = time.perf_counter()
    model.advance(n_exchanges=args.exchanges)
    wall = time.perf_counter() - wall0
    t = model.timers
    steps = args.exchanges * model.interval
    print(f"exchanges {args.exchanges} ({steps} DEM steps), wall {wall:.3f} s")
    print(f"dem (engine.run) {t.dem:.3f} s = {1e3 * t.dem / steps:.3f} ms/step")
    print(f"exchange {t.exchange:.4f} s = {1e3 * t.exchange / args.exchanges:.3f} ms/exchange "
          f"(mapping {1e3 * t.mapping / args.exchanges:.3f} ms, fluid {1e3 * t.fluid / args.exchanges:.3f} ms)")  # fmt: skip
    other = wall - t.dem - t.exchange
    print(f"loop overhead {other:.4f} s")
    print(f"coupling share {100 * (wall - t.dem) / wall:.2f} % (target <= 10 %)")
    print(f"mean grain speed {np.linalg.norm(state.v, axis=1).mean():.3g} m/s, "
          f"outlet velocity {model.outlet_velocity:.3g} m/s, clamps {model.clamp_count}")  # fmt: skip
    assert math.isfinite(model.outlet_velocity)


if __name__ == "__main__":
    main()
