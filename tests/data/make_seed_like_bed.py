"""Regenerate tests/data/seed-like-bed.h5 (the coupling-robustness fixture of issue 12).

1. ``erodem pack tests/data/seed-like-bed.toml -o /tmp/seed-like-packed.h5``
2. ``python tests/data/make_seed_like_bed.py /tmp/seed-like-packed.h5 tests/data/seed-like-bed.h5``

Step 2 takes the lid off and settles the packed bed, with local damping, under its submerged
weight ``(1 - rho_f / rho_s) g``, so that the coupled run (lid off, buoyancy on) starts in
equilibrium: a bed that should stay at rest really is at rest. Without it the lid's load
(0.046 N on a 5 mm grain that weighs 1.7 mN) and the buoyancy unloading make the bed
rebound at cm/s as the run starts (docs/fluid.md section 8).
"""

import dataclasses
import sys

import numpy as np

from erodem.contact.linear import LinearContactModel
from erodem.engine import DEMEngine
from erodem.specimen.io import load_specimen, save_specimen
from erodem.specimen.pack import ContactHistory
from erodem.units import GRAVITY_M_S2, WATER_DENSITY_KG_M3

#: Cundall local damping of the settling stage [-] (removed afterwards).
SETTLE_DAMPING = 0.7
#: Stop when the mean unbalanced-force ratio is below this [-] ...
RATIO_TOL = 5e-5
#: ... and no grain moves faster than this [m s-1].
SPEED_TOL = 1e-4
CHUNK_STEPS = 2000
MAX_CHUNKS = 200


def main(src: str, dst: str) -> None:
    sp = load_specimen(src)
    st, walls = sp.state, sp.walls
    walls.remove("lid")
    dem = sp.dem
    model = LinearContactModel(effective_modulus=dem.effective_modulus, stiffness_ratio=dem.stiffness_ratio)
    submerged = 1.0 - WATER_DENSITY_KG_M3 / float(np.mean(st.density))
    eng = DEMEngine(st, walls, model, dt=dem.timestep, local_damping=SETTLE_DAMPING,
                    gravity=submerged * np.asarray(GRAVITY_M_S2))
    sp.contacts.apply(eng)
    for k in range(MAX_CHUNKS):
        eng.run(CHUNK_STEPS)
        ratio, speed = eng.unbalanced_force_ratio(), float(np.linalg.norm(st.v, axis=1).max())
        if ratio < RATIO_TOL and speed < SPEED_TOL:
            break
    else:
        raise SystemExit(f"not settled after {MAX_CHUNKS * CHUNK_STEPS} steps: ratio {ratio:.2e} "
                         f"(tol {RATIO_TOL}), max speed {speed:.2e} m/s (tol {SPEED_TOL}); nothing written")
    assert ratio < RATIO_TOL and speed < SPEED_TOL  # the loop's criterion: at rest under damping
    print(f"settled under {submerged:.3f} g in {(k + 1) * CHUNK_STEPS} steps: ratio {ratio:.2e}, max speed {speed:.2e} m/s")
    st.v[:] = 0.0
    st.omega[:] = 0.0
    save_specimen(dataclasses.replace(sp, contacts=ContactHistory.capture(eng)), dst)
    _check_at_rest(dst, model, dem.timestep, submerged)


def _check_at_rest(path, model, dt, submerged) -> None:
    """Reload the written fixture and check that it is at rest without damping: undamped,
    the settled bed rings a little (ratio ~1.5e-4 after 2,000 steps), but no grain moves
    faster than 1e-3 m/s, 30 x below the tests' speed bound."""
    sp = load_specimen(path)
    eng = DEMEngine(sp.state, sp.walls, model, dt=dt, gravity=submerged * np.asarray(GRAVITY_M_S2))
    sp.contacts.apply(eng)
    eng.run(CHUNK_STEPS)
    ratio, speed = eng.unbalanced_force_ratio(), float(np.linalg.norm(sp.state.v, axis=1).max())
    assert ratio < 10 * RATIO_TOL and speed < 10 * SPEED_TOL, (
        f"{path}: reloaded, not at rest after {CHUNK_STEPS} undamped steps "
        f"(ratio {ratio:.2e}, max speed {speed:.2e} m/s)")
    print(f"{path}: reloaded at rest (ratio {ratio:.2e}, max speed {speed:.2e} m/s after {CHUNK_STEPS} steps)")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
