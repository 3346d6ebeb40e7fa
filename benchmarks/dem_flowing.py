"""DEM throughput of a flowing, rebuild-heavy case (the opposite of case a's settled bed).

4 393 grains (10 % of radius 0.5 mm, the rest 0.3 mm) on a jittered lattice, thrown with random
velocities (|v_k| < 0.5 m/s) and spins into a 20 mm container with a lid; E* = 1e7 Pa,
beta_n = 0.3, beta_s = 0.2, local damping 0.3, dt = 1e-6 s. After 500 warm-up steps, 4 000
timed steps (about 105 list rebuilds at the default skin). One thread; prints the rate in
process CPU time and wall time.

usage: python benchmarks/dem_flowing.py [--skin 0.1]   (skin / smallest diameter)
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from erodem.contact.linear import LinearContactModel  # noqa: E402
from erodem.domain.walls import WallSet  # noqa: E402
from erodem.engine import DEMEngine  # noqa: E402
from erodem.state import ParticleState  # noqa: E402

LATTICE_PITCH = 1.05e-3  # m
R_COARSE, R_FINE = 0.5e-3, 0.3e-3  # m
CONTAINER_DIAMETER, CONTAINER_HEIGHT = 0.02, 0.022  # m
WARM_STEPS, TIMED_STEPS = 500, 4000


def flowing_engine(skin_fraction: float | None = None) -> DEMEngine:
    rng = np.random.default_rng(3)
    g = np.arange(-0.0085, 0.0086, LATTICE_PITCH)
    gz = np.arange(0.0006, 0.02, LATTICE_PITCH)
    x = np.array(np.meshgrid(g, g, gz, indexing="ij")).reshape(3, -1).T
    x += rng.uniform(-5e-5, 5e-5, x.shape)
    r = np.where(rng.random(len(x)) < 0.1, R_COARSE, R_FINE)
    keep = np.hypot(x[:, 0], x[:, 1]) < 0.009
    n = int(keep.sum())
    state = ParticleState.from_arrays(x[keep], r[keep], 2650.0, friction=0.5,
                                      v=rng.uniform(-0.5, 0.5, (n, 3)),
                                      omega=rng.uniform(-50, 50, (n, 3)))
    skin = None if skin_fraction is None else skin_fraction * 2.0 * R_FINE
    return DEMEngine(state, WallSet.container(diameter=CONTAINER_DIAMETER, height=CONTAINER_HEIGHT),
                     LinearContactModel(effective_modulus=1e7, stiffness_ratio=1.25,
                                        normal_damping=0.3, shear_damping=0.2),
                     dt=1e-6, local_damping=0.3, force_timestep=True, skin=skin)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skin", type=float, default=None,
                    help="Verlet skin / smallest diameter (default: the engine's)")
    args = ap.parse_args(argv)
    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(1)
    eng = flowing_engine(args.skin)
    eng.run(WARM_STEPS)
    r0 = eng.n_rebuilds
    t0, c0 = time.perf_counter(), time.process_time()
    eng.run(TIMED_STEPS)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = eng.state.n
    print(f"flowing: N = {n}, skin {eng.skin:.2g} m, 1 thread: {n * TIMED_STEPS / cpu:.3e} "
          f"particle-steps/s (CPU), {n * TIMED_STEPS / wall:.3e} (wall), "
          f"{eng.n_rebuilds - r0} rebuilds in {TIMED_STEPS} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
