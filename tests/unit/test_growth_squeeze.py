"""A grain that waits for its own growth and is squeezed between growing grains is shrunk,
not crushed (``erodem.specimen.common._shrink_squeezed``): the experiment element's layered
growth crushed a fine between two coarse grains growing in a periodic layer (step 94,100 of
its first layer). Here one fine sits on the line between two coarse grains that grow in a
periodic cell until their gap is narrower than the fine, held in place as the layer's other
coarse grains hold them: it cannot get out of the way."""

import numpy as np
import pytest

from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet
from erodem.engine import BlowUpError, DEMEngine
from erodem.specimen import PackingParameters, common
from erodem.specimen.settling import StageRunner
from erodem.state import ParticleState

#: coarse radius [m] when grown; the cell is 2.08 of their diameters long in x, so the gap
#: left between them on the fine's side is 0.2 mm, narrower than the fine (0.5 mm)
R_COARSE, R_FINE, PERIOD = 2.5e-3, 0.25e-3, 10.4e-3


def _squeeze():
    x = np.array([[0.0, 0.0, 4e-3], [0.5 * PERIOD, 0.0, 4e-3], [0.25 * PERIOD, 0.0, 4e-3]])
    r_final = np.array([R_COARSE, R_COARSE, R_FINE])
    start = np.array([0.9 * R_COARSE, 0.9 * R_COARSE, 0.9 * R_FINE])  # the fine waits for its phase
    # the coarse grains held (jammed by the layer's others), the fine free
    state = ParticleState.from_arrays(x, start, 2650.0, friction=0.0, fixed=np.array([1, 1, 0]))
    walls = WallSet.periodic_box(PERIOD, PERIOD, 8e-3, friction=0.0)
    engine = DEMEngine(state, walls, LinearContactModel(effective_modulus=1e8), dt=2e-7,
                       gravity=(0.0, 0.0, 0.0), local_damping=0.7)
    pk = PackingParameters(stage_steps=2000, growth_overlap_ratio=0.02)
    runner = StageRunner(engine, 2e-7, pk, None)
    growing = np.array([True, True, False])
    return runner, r_final, growing, pk


def test_a_squeezed_waiting_grain_is_shrunk_and_grows_back():
    runner, r_final, growing, pk = _squeeze()
    engine = runner.engine
    common._grow(runner, r_final, growing, pk, servo=False)
    r = engine.state.radius
    np.testing.assert_allclose(r[:2], R_COARSE, rtol=1e-12)  # the skeleton at its size
    assert r[2] <= 0.45 * R_FINE * (1 + 1e-12)  # the fine shrunk (at least once), not crushed
    # every overlap of the fine within the bound the squeeze check keeps
    d = engine.cell.separation(engine.state.x[:2] - engine.state.x[2])
    gaps = np.linalg.norm(d, axis=1) - r[:2] - r[2]
    assert np.all(-gaps <= common.SQUEEZED_OVERLAP_RATIO * r[2] * 1.5)
    # in its own phase, the coarse grains released, it grows back to its size (they give way:
    # its overlaps settle at ~0.18 r, the stiffer coarse-coarse contact across the cell's
    # face taking the rest)
    engine.state.fixed[:] = 0
    runner.choose_timestep()
    common._grow(runner, r_final, ~growing, pk, servo=False)
    assert engine.state.radius[2] == pytest.approx(R_FINE, rel=1e-12)


def test_without_the_shrink_the_fine_is_crushed(monkeypatch):
    """The check is what saves it: with the squeeze threshold above the engine's runaway
    overlap the same growth stops with a blow-up naming the fine."""
    monkeypatch.setattr(common, "SQUEEZED_OVERLAP_RATIO", 10.0)
    runner, r_final, growing, pk = _squeeze()
    with pytest.raises(BlowUpError, match="runaway overlap"):
        common._grow(runner, r_final, growing, pk, servo=False)


def test_nothing_waits_nothing_changes():
    """Without waiting grains (the settled and confined preparations) the check reads nothing."""
    runner, r_final, growing, pk = _squeeze()
    engine = runner.engine
    assert common._shrink_squeezed(engine, np.zeros(3, dtype=bool), pk) == 0
