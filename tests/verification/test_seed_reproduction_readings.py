"""The critical gradients of the seed-reproduction study's runs (issue 14 items 3 and 4).

The study (benchmarks/seed_reproduction.py, an hour of computing per variant) keeps the columns
the classifier reads of each finished run in tests/data/seed-reproduction/ (``--extract``).
These tests hold the readings docs/seed-reproduction.md gives (its "Reading" section) against
today's classifier, so a change to the stage rules shows what it does to the study.
"""

from pathlib import Path

import numpy as np
import pytest

from erodem.io.outputs import read_series
from erodem.report.critical import BELOW_FIRST_STEP, NOT_REACHED, RESOLVED, conclude

DATA = Path(__file__).resolve().parents[1] / "data" / "seed-reproduction"


def _conclusion(name):
    return conclude({k: np.asarray(v, float) for k, v in read_series(DATA / f"{name}.csv").items()})


def _fine_loss_at_step_ends(name):
    s = read_series(DATA / f"{name}.csv")
    t, loss = np.asarray(s["time"]), np.asarray(s["mass_loss_fine_percent"])
    return [float(loss[t <= k * 0.1 + 1e-9][-1]) for k in range(1, 9)]


# variant -> (initiation status, gradient, skeleton status, gradient, bracket of the skeleton)
READINGS = {
    # stress-free, heaves at 4 with the SPEC's force model: wall friction holds it (reading 1)
    "settled-pgf": (BELOW_FIRST_STEP, None, RESOLVED, 4.0, (3.0, 4.0)),
    # the force-model variant moves heave one step (reading 2); fines migrate from 2 (reading 4)
    "settled-drag-only": (RESOLVED, 2.0, RESOLVED, 5.0, (4.0, 5.0)),
    # the screen holds the skeleton; coarse motion and Darcy departure at 5 (reading 5)
    "confined-pgf": (BELOW_FIRST_STEP, None, RESOLVED, 5.0, (4.0, 5.0)),
    "confined-drag-only": (BELOW_FIRST_STEP, None, NOT_REACHED, None, (8.0, None)),
    # frictionless walls: the same settled specimen moves at the first step (reading 1)
    "settled-pgf-frictionless-walls": (BELOW_FIRST_STEP, None, BELOW_FIRST_STEP, None, (None, 1.0)),
}


@pytest.mark.parametrize("name", sorted(READINGS))
def test_the_studys_critical_gradients(name):
    ini_status, ini_g, ske_status, ske_g, bracket = READINGS[name]
    c = _conclusion(name)
    assert (c.initiation.status, c.initiation.gradient) == (ini_status, ini_g)
    assert (c.skeleton_deformation.status, c.skeleton_deformation.gradient) == (ske_status, ske_g)
    assert (c.skeleton_deformation.last_without, c.skeleton_deformation.first_with) == bracket


def test_settled_heave_is_far_above_terzaghi_only_with_wall_friction():
    """Terzaghi's gradient of the settled specimen (n = 0.495) is 0.83: with wall friction the
    bed stands through i = 3 (3.6 x it); without, it is already moving at i = 1."""
    i_c = 1.65 * (1.0 - 0.4946)
    rough = _conclusion("settled-pgf").skeleton_deformation
    smooth = _conclusion("settled-pgf-frictionless-walls").skeleton_deformation
    assert rough.last_without > 3.5 * i_c
    assert smooth.first_with < 1.25 * i_c


def test_the_confined_specimens_lose_the_seeds_mass():
    """The seed: under 1 % of the mass lost at i = 1, ~4 % by i = 2-3 (fines are 20 % of the
    mass: under 5 % of the fines at i = 1, ~20 % by i = 3). The settled ones lose no fines
    before they heave."""
    for name in ("confined-pgf", "confined-drag-only"):
        loss = _fine_loss_at_step_ends(name)
        assert 0.0 < loss[0] < 5.0, (name, loss)
        assert 5.0 < loss[2] < 30.0, (name, loss)
        assert all(b >= a for a, b in zip(loss, loss[1:]))  # lost fines do not come back
    assert _fine_loss_at_step_ends("settled-pgf")[:3] == [0.0, 0.0, 0.0]
    assert _fine_loss_at_step_ends("settled-drag-only")[:4] == [0.0, 0.0, 0.0, 0.0]
