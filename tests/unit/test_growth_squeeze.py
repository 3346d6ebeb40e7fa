"""A grain that waits for its own growth and is squeezed between growing grains is shrunk
once, then moved to a free spot, not crushed (``erodem.specimen.common._relieve_squeezed``):
the experiment element's layered growth crushed a fine between two coarse grains growing in a
periodic layer (step 94,100 of its first layer), and later, when it could only shrink, a fine
halved six times to 3.4 um (step 591,151). Here one fine sits on the line between two coarse grains that grow in a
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

#: coarse radius [m] when grown; the cell is 2.04 of their diameters long in x, so the gap
#: left between them on the fine's side is 0.1 mm, narrower than the fine (0.5 mm) and than
#: the fine shrunk once (0.225 mm)
R_COARSE, R_FINE, PERIOD = 2.5e-3, 0.25e-3, 10.2e-3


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


def _overlaps_of(engine, k):
    """Overlaps [m] of grain ``k`` with every other grain (minimum image)."""
    s = engine.state
    d = engine.cell.separation(np.delete(s.x, k, axis=0) - s.x[k])
    return np.delete(s.radius, k) + s.radius[k] - np.linalg.norm(d, axis=1)


def test_a_squeezed_waiting_grain_is_shrunk_once_then_moved_and_grows_back():
    runner, r_final, growing, pk = _squeeze()
    engine = runner.engine
    common._grow(runner, r_final, growing, pk, servo=False)
    r = engine.state.radius
    np.testing.assert_allclose(r[:2], R_COARSE, rtol=1e-12)  # the skeleton at its size
    # shrunk once (0.9 -> 0.45 of its size) and no further: the floor
    assert r[2] == pytest.approx(0.9 * common.SQUEEZED_SHRINK * R_FINE, rel=1e-12)
    assert r[2] >= common.SQUEEZED_FLOOR * R_FINE
    # moved off the line between the coarse grains (the gap there is 0.2 mm, narrower than
    # even the shrunk fine), within the band of the waiting grains' centres (here one: z = 4 mm)
    # widened by its diameter
    assert np.linalg.norm(engine.state.x[2, :2] - [0.25 * PERIOD, 0.0]) > R_COARSE
    assert abs(engine.state.x[2, 2] - 4e-3) <= 2.0 * r[2]
    assert np.all(_overlaps_of(engine, 2) <= common.SQUEEZED_OVERLAP_RATIO * r[2])
    # in its own phase, the coarse grains released, it grows back to its size
    engine.state.fixed[:] = 0
    runner.choose_timestep()
    common._grow(runner, r_final, ~growing, pk, servo=False)
    assert engine.state.radius[2] == pytest.approx(R_FINE, rel=1e-12)
    assert np.all(_overlaps_of(engine, 2) <= pk.max_overlap_ratio * R_FINE * 1.5)


def test_the_move_repeats_on_the_same_state():
    """The free spot depends only on the state and the step count: a packing resumed from its
    journal moves the grain to the same place."""
    spots = []
    for _ in range(2):
        runner, r_final, growing, pk = _squeeze()
        common._grow(runner, r_final, growing, pk, servo=False)
        spots.append(runner.engine.state.x[2].copy())
    np.testing.assert_array_equal(spots[0], spots[1])


def test_a_free_spot_is_free_in_a_container():
    """In a cylinder the spot keeps clear of the wall and the plates as well as the grains."""
    rng = np.random.default_rng(5)
    n = 60
    x = np.column_stack([rng.uniform(-3e-3, 3e-3, n), rng.uniform(-3e-3, 3e-3, n), rng.uniform(1e-3, 7e-3, n)])
    state = ParticleState.from_arrays(x, np.full(n, 0.6e-3), 2650.0, friction=0.0)
    engine = DEMEngine(state, WallSet.container(10e-3, 8e-3), LinearContactModel(effective_modulus=1e8),
                       dt=2e-7, gravity=(0.0, 0.0, 0.0))
    for k in range(5):
        spot = common._free_spot(engine, k, 2e-3, 6e-3)
        assert spot is not None
        others = np.delete(np.arange(n), k)
        gap = np.linalg.norm(state.x[others] - spot, axis=1) - state.radius[others] - state.radius[k]
        assert gap.min() >= 0.0
        assert np.hypot(spot[0], spot[1]) <= 5e-3 - state.radius[k]
        assert 2e-3 <= spot[2] <= 6e-3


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
    assert common._relieve_squeezed(engine, np.zeros(3, dtype=bool), r_final, pk) == (0, 0)


def _pressed_into_the_lid():
    """A fine between a coarse grain growing (held) and the lid: the gap closes to 0.1 mm."""
    lid = 6.5e-3
    x = np.array([[0.0, 0.0, lid - R_COARSE - 0.1e-3], [0.0, 0.0, lid - 0.9 * R_FINE]])
    r_final = np.array([R_COARSE, R_FINE])
    start = np.array([0.8 * R_COARSE, 0.9 * R_FINE])
    state = ParticleState.from_arrays(x, start, 2650.0, friction=0.0, fixed=np.array([1, 0]))
    walls = WallSet.periodic_box(PERIOD, PERIOD, lid, friction=0.0)
    engine = DEMEngine(state, walls, LinearContactModel(effective_modulus=1e8), dt=2e-7,
                       gravity=(0.0, 0.0, 0.0), local_damping=0.7)
    pk = PackingParameters(stage_steps=2000, growth_overlap_ratio=0.02)
    return StageRunner(engine, 2e-7, pk, None), r_final, np.array([True, False]), pk, lid


def test_a_grain_pressed_into_a_wall_is_squeezed_too():
    """The lid counts as a neighbour: the fine is shrunk once, then moved clear of the lid
    (the experiment element's 37.5 um fine went through its lid at step 637,051)."""
    runner, r_final, growing, pk, lid = _pressed_into_the_lid()
    engine = runner.engine
    common._grow(runner, r_final, growing, pk, servo=False)
    s = engine.state
    assert s.radius[0] == pytest.approx(R_COARSE, rel=1e-12)
    assert s.radius[1] == pytest.approx(0.9 * common.SQUEEZED_SHRINK * R_FINE, rel=1e-12)
    assert s.x[1, 2] + s.radius[1] <= lid * (1 + 1e-12)  # inside, below the lid
    assert np.linalg.norm(s.x[1, :2]) > 0.5e-3  # moved off the coarse grain's top, where it sat
    d = engine.cell.separation(s.x[0:1] - s.x[1])
    assert np.linalg.norm(d) - s.radius[0] - s.radius[1] >= -common.SQUEEZED_OVERLAP_RATIO * s.radius[1]


def test_a_wall_alone_squeezes():
    """No neighbour, only the lid pressed 0.3 r into a waiting fine: shrunk once, and pressed
    again at the floor, moved below the lid."""
    lid = 6.5e-3
    r0 = 0.9 * R_FINE
    state = ParticleState.from_arrays(np.array([[0.0, 0.0, lid - 0.7 * r0]]), np.array([r0]), 2650.0, friction=0.0)
    engine = DEMEngine(state, WallSet.periodic_box(PERIOD, PERIOD, lid, friction=0.0),
                       LinearContactModel(effective_modulus=1e8), dt=2e-7, gravity=(0.0, 0.0, 0.0))
    pk = PackingParameters()
    waiting, r_final = np.array([True]), np.array([R_FINE])
    assert common._wall_overlap(engine, np.array([0]))[0] == pytest.approx(0.3 * r0, rel=1e-9)
    assert common._relieve_squeezed(engine, waiting, r_final, pk) == (1, 0)
    state.x[0, 2] = lid - 0.5 * state.radius[0]  # pressed in again, at the floor now
    assert common._relieve_squeezed(engine, waiting, r_final, pk) == (0, 1)
    assert state.x[0, 2] + state.radius[0] <= lid
    assert state.radius[0] == pytest.approx(0.5 * r0, rel=1e-12)
