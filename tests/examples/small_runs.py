"""Small runs the run-folder, signal, checkpoint and picture tests share (seconds each).

- :func:`lattice_specimen`: a loose lattice of fines around three coarse grains in a
  16 mm tube, built from arrays (no packing);
- :func:`quick_text`: the embedded quick scenario with another load, duration and output
  intervals (its automatic DEM step);
- :func:`specimen_file` + :data:`FILE_SCENARIO`: a packed specimen file (tests/conftest.py's
  tiny specimen) and a scenario that runs on it through the command line;
- :func:`same_series`: two runs' time series, asserted equal bit for bit (a branched run
  against the run from t = 0).
"""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np

from erodem.domain.walls import WallSet
from erodem.io.outputs import read_series
from erodem.simulation import DEFAULT_SCENARIO
from erodem.state import ParticleState

QUICK_GRADIENT = '{ kind = "steps", start = 0.1, step = 0.2, period = 0.1 }'


def lattice_specimen():
    """0.75 mm fines on a loose lattice and three 3 mm grains in a Ø 16 mm x 20 mm tube
    (sample height 10 mm), about 500 grains."""
    R, rf, rc, H = 0.008, 0.375e-3, 1.5e-3, 0.010
    g = np.arange(-R + rf, R - rf + 1e-12, 2.04 * rf)
    gz = np.arange(rf, H - rf, 2.0 * rf)
    X, Y, Z = np.meshgrid(g, g, gz, indexing="ij")
    p = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
    p = p[np.hypot(p[:, 0], p[:, 1]) <= R - rf]
    coarse = np.array([[0.0, 0.0, 0.004], [0.004, 0.0, 0.007], [-0.003, -0.003, 0.002]])
    far = np.min(np.linalg.norm(p[:, None, :] - coarse[None], axis=2), axis=1) > rc + rf
    p = p[far][np.random.default_rng(0).random(far.sum()) < 0.6]
    x = np.vstack([coarse, p])
    r = np.concatenate([np.full(3, rc), np.full(len(p), rf)])
    frac = np.concatenate([np.zeros(3, np.int32), np.ones(len(p), np.int32)])
    state = ParticleState.from_arrays(x, r, 2650.0, fraction=frac)
    return types.SimpleNamespace(state=state, walls=WallSet.container(2 * R, 0.02),
                                 report=types.SimpleNamespace(sample_height=H))


def quick_text(gradient: str = QUICK_GRADIENT, duration: float = 2e-3, interval: float = 2e-4,
               snapshot: float = 1e-3, checkpoint: float = 1e-3) -> str:
    """The quick default scenario with the load, duration and output intervals replaced."""
    text = DEFAULT_SCENARIO
    for old, new in ((QUICK_GRADIENT, gradient), ("duration = 0.5", f"duration = {duration}"),
                     ("\ninterval = 1e-3", f"\ninterval = {interval}"),
                     ("snapshot_interval = 2e-2", f"snapshot_interval = {snapshot}"),
                     ("checkpoint_interval = 2e-2", f"checkpoint_interval = {checkpoint}")):
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


#: a scenario on the specimen file ``tiny.h5`` beside it (36 grains of 2 mm, fixed DEM step
#: 2e-7 s, fluid step 2e-5 s: ~30 ms of wall time per exchange on the 2-core machine)
FILE_SCENARIO = """
name = "tiny file run"
seed = 1

[sample]
file = "tiny.h5"

[dem]
timestep = 2e-7
effective_modulus = 1e8
stiffness_ratio = 1.25
friction = 0.5
wall_friction = 0.5
threads = 1

[fluid]
cell_size = 4e-3
headroom = 0.004

[coupling]
interval = 100

[loading]
gradient = { kind = "steps", start = 0.1, step = 0.1, period = 1e-3 }
duration = DURATION

[output]
interval = 1e-4
snapshot_interval = 1e-3
checkpoint_interval = 1e-3
"""


def specimen_file(folder: Path) -> Path:
    """tests/conftest.py's tiny settled specimen, saved as ``folder/tiny.h5``."""
    from erodem.specimen.io import save_specimen
    from tests.conftest import tiny_specimen

    path = Path(folder) / "tiny.h5"
    save_specimen(tiny_specimen(), path)
    return path


def file_scenario(folder: Path, duration: float) -> Path:
    """``folder/scenario.toml``: :data:`FILE_SCENARIO` of ``duration`` [s] (``tiny.h5`` beside it)."""
    path = Path(folder) / f"scenario-{duration:g}.toml"
    path.write_text(FILE_SCENARIO.replace("DURATION", repr(duration)))
    return path


def same_series(run_a: Path, run_b: Path) -> dict:
    """Assert that two run folders' ``timeseries.csv`` have the same columns and the same
    values bit for bit (NaN equal to NaN); returns the second run's series."""
    a, b = (read_series(Path(r) / "timeseries.csv") for r in (run_a, run_b))
    assert list(a) == list(b)
    for column in a:
        assert np.array_equal(np.asarray(a[column]), np.asarray(b[column]), equal_nan=True), column
    return b
