"""benchmarks/keep_step_checkpoints.py keeps a run's checkpoint once per gradient step, the
steps read from the run's own resolved scenario: a plain ramp after a rest and one with a
longer hold from a step on (whose later steps start at other times than the plain ramp's)."""

import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import keep_step_checkpoints as keep  # noqa: E402  (benchmarks/keep_step_checkpoints.py)

from erodem.simulation import DEFAULT_SCENARIO  # noqa: E402

QUICK_GRADIENT = '{ kind = "steps", start = 0.1, step = 0.2, period = 0.1 }'
#: a rest of 0.3 s, then i = 0.1, 0.2, ... 0.1 s each, from i = 0.3 on 0.2 s each
HELD_GRADIENT = ('{ kind = "steps", start = 0.1, step = 0.1, period = 0.1, rest = 0.3, '
                 'hold_from = 0.3, hold_period = 0.2 }')


def _run_dir(tmp_path: Path, gradient: str) -> Path:
    assert QUICK_GRADIENT in DEFAULT_SCENARIO
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.resolved.toml").write_text(DEFAULT_SCENARIO.replace(QUICK_GRADIENT, gradient))
    return run


def _checkpoint(run: Path, t: float) -> None:
    """A stand-in checkpoint at time t [s] (its payload is t, to tell the copies apart)."""
    with h5py.File(run / "checkpoint.h5", "w") as f:
        f.attrs["time [s]"] = t
        f["payload"] = np.array([t])


def _kept(run: Path) -> dict[str, float]:
    out = {}
    for p in sorted((run / "steps").glob("*.checkpoint.h5")):
        with h5py.File(p) as f:
            out[p.name] = float(f["payload"][0])
    return out


def test_one_copy_per_step_of_a_ramp_with_a_longer_hold(tmp_path):
    run = _run_dir(tmp_path, HELD_GRADIENT)
    schedule = keep.run_schedule(run)
    # the rest, step 0 twice, step 1, step 2 (i = 0.3 from t = 0.5 s, held 0.2 s) twice, then
    # step 3 from t = 0.7 s (a plain ramp would have put t = 0.72 s in step 4)
    for t in (0.2, 0.31, 0.38, 0.45, 0.5, 0.69, 0.72):
        _checkpoint(run, t)
        keep.keep_once(run, schedule)
    assert _kept(run) == {"step-0-i0.1.checkpoint.h5": 0.31, "step-1-i0.2.checkpoint.h5": 0.45,
                          "step-2-i0.3.checkpoint.h5": 0.5, "step-3-i0.4.checkpoint.h5": 0.72}
    assert not list((run / "steps").glob("*.part"))


def test_a_load_without_steps_is_refused(tmp_path):
    run = _run_dir(tmp_path, '{ kind = "constant", value = 0.5 }')
    with pytest.raises(SystemExit, match="'constant' load has no steps"):
        keep.run_schedule(run)
