"""DEM throughput of the periodic cell against the cylinder (issue 21: the periodic bed may
cost at most 10 % more per grain-step).

The same dense bed in both containers: a face-centred cubic stack of ~2 mm grains (radii
uniform in 0.97-1.03 mm, centres 2 mm apart, jittered by 20 um: 12 neighbours a grain
within the skin, about 3 of the 6 listed pairs touching) on a bottom plate, 25 lattice
cells high. The periodic cell is 20 lattice cells square (56.6 mm, commensurate with the
lattice: 40,000 grains); the cylinder has the same cross-section (diameter 2 W / sqrt(pi)
= 63.8 mm), the lattice cropped to it (37,122 grains).

Two modes:

* ``frozen`` (default, the comparison of the issue's target): every grain fixed, so both
  beds keep the same contact state (2.95 and 2.82 touching pairs a grain), the list
  rebuilt every ``--rebuild-every`` steps (about the cadence of the live runs, and a
  wrap of every grain in the periodic cell each time): the cost of the code paths on
  the same work, as in a settled bed;
* ``live``: the grains move under gravity with local damping. The beds then differ in
  physics, not only in code: the cylinder's bed, compressed at the start, relaxes
  towards the wall gap and loses a third of its contacts within a few hundred steps,
  the periodic one (an infinite layer) cannot; its cost per grain-step is higher by
  that much more work.

Each bed is warmed up (JIT, ``--warm`` steps, untimed), then both run ``--steps`` steps,
alternately, ``--reps`` times. Printed: grains x steps per wall second and per CPU second
of the process (steadier on a shared machine), per run, and the medians.

usage: python benchmarks/periodic_dem.py [--mode frozen|live] [--threads 1] [--steps 200]
       [--reps 5] [--warm 100] [--rebuild-every 40] [--only periodic|cylinder]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from erodem.contact.linear import LinearContactModel  # noqa: E402
from erodem.domain.walls import WallSet  # noqa: E402
from erodem.engine import DEMEngine  # noqa: E402
from erodem.state import ParticleState  # noqa: E402

#: nearest-neighbour distance of the lattice [m], radii range [m], jitter [m]
SPACING_M = 2.0e-3
RADIUS_RANGE_M = (0.97e-3, 1.03e-3)
JITTER_M = 20e-6
#: lattice cells across the periodic cell and up the bed
CELLS_ACROSS = 20
CELLS_UP = 25
DENSITY_KG_M3 = 2650.0
EFFECTIVE_MODULUS_PA = 1.0e8
LOCAL_DAMPING = 0.3
FRICTION = 0.5
#: step / critical step of the packed bed
STEP_SAFETY = 0.3


def fcc(n_across: int, n_up: int, rng) -> np.ndarray:
    """FCC sites [m] over ``n_across`` cubic cells square (centred on the z axis) and
    ``n_up`` high, above z = 0, jittered."""
    c = SPACING_M * np.sqrt(2.0)  # cube edge
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    g = np.stack(np.meshgrid(np.arange(n_across), np.arange(n_across), np.arange(n_up),
                             indexing="ij"), -1).reshape(-1, 1, 3)
    x = ((g + basis[None]) * c).reshape(-1, 3)
    x[:, :2] -= 0.5 * n_across * c
    x[:, 2] += RADIUS_RANGE_M[1] + JITTER_M
    return x + rng.uniform(-JITTER_M, JITTER_M, x.shape)


def _engine(x, walls, rng) -> DEMEngine:
    r = rng.uniform(*RADIUS_RANGE_M, len(x))
    state = ParticleState.from_arrays(x, r, DENSITY_KG_M3, friction=FRICTION)
    model = LinearContactModel(effective_modulus=EFFECTIVE_MODULUS_PA)
    engine = DEMEngine(state, walls, model, dt=1e-9, local_damping=LOCAL_DAMPING,
                       force_timestep=True)
    engine.dt = STEP_SAFETY * engine.critical_timestep(possible=True).critical
    return engine


def periodic_bed(seed: int = 1) -> DEMEngine:
    rng = np.random.default_rng(seed)
    width = CELLS_ACROSS * SPACING_M * np.sqrt(2.0)
    return _engine(fcc(CELLS_ACROSS, CELLS_UP, rng), WallSet.periodic_box(width, width,
                                                                           friction=FRICTION), rng)


def cylinder_bed(seed: int = 1) -> DEMEngine:
    rng = np.random.default_rng(seed)
    width = CELLS_ACROSS * SPACING_M * np.sqrt(2.0)
    diameter = 2.0 * width / np.sqrt(np.pi)  # the periodic cell's cross-section
    x = fcc(int(np.ceil(diameter / (SPACING_M * np.sqrt(2.0)))) + 1, CELLS_UP, rng)
    x = x[np.hypot(x[:, 0], x[:, 1]) + RADIUS_RANGE_M[1] < 0.5 * diameter]
    return _engine(x, WallSet.container(diameter, friction=FRICTION), rng)


def timed(engine: DEMEngine, steps: int, rebuild_every: int | None) -> tuple[float, float, int]:
    """(grain-steps per wall second, per CPU second of the process, rebuilds) of ``steps``
    steps, with a rebuild forced every ``rebuild_every`` (None: when due). The CPU-time
    rate is less disturbed by other processes on a shared machine."""
    r0 = engine.n_rebuilds
    t0, c0 = time.perf_counter(), time.process_time()
    if rebuild_every is None:
        engine.run(steps)
    else:
        for _ in range(steps // rebuild_every):
            engine.rebuild()
            engine.run(rebuild_every)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    work = engine.state.n * steps
    return work / wall, work / cpu, engine.n_rebuilds - r0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--warm", type=int, default=100)
    ap.add_argument("--mode", choices=("frozen", "live"), default="frozen")
    ap.add_argument("--rebuild-every", type=int, default=40)
    ap.add_argument("--only", choices=("periodic", "cylinder"), default=None)
    args = ap.parse_args(argv)
    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(args.threads)
    makers = {"periodic": periodic_bed, "cylinder": cylinder_bed}
    if args.only:
        makers = {args.only: makers[args.only]}
    engines = {}
    for name, make in makers.items():
        engines[name] = e = make()
        if args.mode == "frozen":
            e.state.fixed[:] = 1
        e.run(args.warm)
        print(f"{name:9s}: {e.state.n} grains, dt = {e.dt:.3g} s, "
              f"{e.neighbors.n_pairs / e.state.n:.2f} listed pairs per grain", flush=True)
    every = args.rebuild_every if args.mode == "frozen" else None
    rates = {name: ([], []) for name in engines}
    for rep in range(args.reps):
        for name, e in engines.items():
            wall, cpu, rebuilds = timed(e, args.steps, every)
            rates[name][0].append(wall)
            rates[name][1].append(cpu)
            touching = np.count_nonzero(e.neighbors.half_overlap > 0) / e.state.n
            print(f"rep {rep} {name:9s}: {wall / 1e6:7.3f} M grain-steps/s wall, "
                  f"{cpu / 1e6:7.3f} per CPU s ({rebuilds} rebuilds, {touching:.2f} touching "
                  f"pairs a grain)", flush=True)
    med = {name: (statistics.median(w), statistics.median(c)) for name, (w, c) in rates.items()}
    for name, (w, c) in med.items():
        print(f"median {name:9s}: {w / 1e6:7.3f} M grain-steps/s wall, {c / 1e6:7.3f} per CPU s "
              f"(threads {args.threads}, {args.mode})")
    if len(med) == 2:
        print(f"periodic cost per grain-step / cylinder's: "
              f"{med['cylinder'][0] / med['periodic'][0]:.3f} (wall), "
              f"{med['cylinder'][1] / med['periodic'][1]:.3f} (CPU)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
