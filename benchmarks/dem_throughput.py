"""DEM throughput in particle-steps per second (N x steps / wall seconds).

Case (a): the peers' reference case - 40,000 equal 2 mm grains of a settled bed in
an 80 mm square box, from exactly ``shared/peers/packings/settled_40k.data``;
k_n = 1.5708e6 N/m for grain-grain and grain-wall (as LAMMPS's
gran/hooke/history there: springs in series, 2 x 1.5708e6 per grain and wall),
k_s = k_n / 1.25, mu = 0.5, no damping, dt = 2e-7 s.

Case (b): a dense bidisperse 7.5 mm / 0.75 mm packing, 4:1 by mass, in a 40 mm
cylinder, E* = 1e9 Pa deformability stiffness (made by ``erodem.specimen`` and
cached under ``benchmarks/.cache``).

Timing starts after JIT warm-up and setup; it includes Verlet rebuilds. ``--skin`` sets the
Verlet skin as a fraction of the smallest grain diameter (default: the engine's, 0.1, as the
peers' scripts).

usage: python benchmarks/dem_throughput.py [--case a|b|both] [--threads 1 2] [--steps 10000]
       [--skin 0.1]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numba  # noqa: E402
import numpy as np  # noqa: E402

from erodem.contact.linear import LinearContactModel  # noqa: E402
from erodem.domain.walls import WallSet  # noqa: E402
from erodem.engine import DEMEngine  # noqa: E402
from erodem.io.lammps import read_lammps_sphere_data  # noqa: E402
from erodem.state import ParticleState  # noqa: E402

HERE = Path(__file__).resolve().parent
PEERS = Path(os.environ.get("ERODEM_PEERS", HERE.parent.parent / "shared" / "peers"))
#: LAMMPS reference stiffness of case (a): E* pi r / 2 with E* = 1e9 Pa, r = 1 mm
CASE_A_KN = 1.0e9 * np.pi * 0.001 / 2.0
CASE_A_KAPPA = 1.25
DT = 2.0e-7


def case_a(skin_fraction: float | None = None) -> DEMEngine:
    data = read_lammps_sphere_data(PEERS / "packings" / "settled_40k.data")
    state = ParticleState.from_arrays(data.x, 0.5 * data.diameter, data.density, friction=0.5)
    # springs in series reproduce LAMMPS's single kn for grain-grain and grain-wall
    kg = 2.0 * CASE_A_KN
    model = LinearContactModel(
        stiffness_method="series",
        grain_normal_stiffness=kg, grain_shear_stiffness=kg / CASE_A_KAPPA,
        wall_normal_stiffness=kg, wall_shear_stiffness=kg / CASE_A_KAPPA,
    )
    walls = WallSet.box(data.box_lo, data.box_hi, top=False, friction=0.5)
    return DEMEngine(state, walls, model, dt=DT, skin=_skin(state, skin_fraction))


def _skin(state: ParticleState, fraction: float | None) -> float | None:
    """The skin [m] of ``fraction`` x the smallest diameter (None: the engine's default)."""
    return None if fraction is None else fraction * 2.0 * float(state.radius.min())


def case_b(skin_fraction: float | None = None) -> DEMEngine:
    from erodem.specimen import benchmark_bidisperse_packing

    state, walls = benchmark_bidisperse_packing(HERE / ".cache")
    model = LinearContactModel(effective_modulus=1.0e9, stiffness_ratio=1.25)
    return DEMEngine(state, walls, model, dt=DT, skin=_skin(state, skin_fraction))


def measure(make, threads: int, steps: int, warm: int,
            skin_fraction: float | None = None) -> tuple[float, int, int]:
    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(threads)
    engine = make(skin_fraction)
    engine.run(warm)
    r0 = engine.n_rebuilds
    t0 = time.perf_counter()
    engine.run(steps)
    wall = time.perf_counter() - t0
    return engine.state.n * steps / wall, engine.state.n, engine.n_rebuilds - r0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=["a", "b", "both"], default="both")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--warm", type=int, default=200)
    ap.add_argument("--skin", type=float, default=None,
                    help="Verlet skin / smallest diameter (default: the engine's)")
    args = ap.parse_args(argv)
    cases = {"a": case_a, "b": case_b}
    names = ["a", "b"] if args.case == "both" else [args.case]
    print(f"erodem DEM throughput, numba {numba.__version__}, {os.cpu_count()} CPUs, "
          f"{args.steps} timed steps after {args.warm} warm-up steps")
    for name in names:
        for t in args.threads:
            rate, n, rebuilds = measure(cases[name], t, args.steps, args.warm, args.skin)
            print(f"case {name}: N = {n}, threads = {t}: {rate:.3e} particle-steps/s "
                  f"({rebuilds} list rebuilds)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
