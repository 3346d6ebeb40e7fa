"""The packing step's bound (``sample.packing.timestep_bound``): "contacts" takes
``timestep_safety`` x the critical step of the contacts touching at a stage's start, within
[run step, factor x run step]; "list" takes it over every contact the Verlet list allows (the
run's automatic step), re-chosen at every rebuild, at most factor x the run's step."""

import numpy as np
import pytest

from erodem.config.errors import ScenarioError
from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.specimen import PackingParameters
from erodem.specimen.settling import StageRunner
from erodem.state import ParticleState

RUN_DT = 2e-7


def _runner(**packing):
    """A column of 1 mm grains resting on each other on the bottom plate, 0.1 % overlap,
    with one more grain above, within the skin but not touching: the list bound counts it."""
    r = 0.5e-3
    z = np.array([r, 3 * r - 1e-6, 5 * r - 2e-6, 7 * r + 2e-5])
    x = np.column_stack([np.zeros(4), np.zeros(4), z])
    state = ParticleState.from_arrays(x, np.full(4, r), 2650.0, friction=0.5)
    walls = WallSet.periodic_box(4e-3, 4e-3, 10e-3, friction=0.5)
    engine = DEMEngine(state, walls, LinearContactModel(effective_modulus=1e8), dt=RUN_DT,
                       local_damping=0.7, skin=0.1e-3)
    return StageRunner(engine, RUN_DT, PackingParameters(**packing), None)


def test_contacts_bound_is_the_safety_times_the_touching_contacts_step():
    runner = _runner(timestep_safety=0.3)
    e = runner.engine
    runner.choose_timestep()
    expected = max(RUN_DT, min(50.0 * RUN_DT, 0.3 * e.critical_timestep().critical))
    assert e.dt == pytest.approx(expected, rel=1e-12)
    assert e.auto_timestep is None


def test_list_bound_is_the_safety_times_the_possible_contacts_step_and_follows_rebuilds():
    runner = _runner(timestep_bound="list", timestep_safety=0.8)
    e = runner.engine
    runner.choose_timestep()
    possible = e.critical_timestep(possible=True).critical
    touching = e.critical_timestep().critical
    assert possible < touching  # the listed, untouching pair counts
    assert e.dt == pytest.approx(min(0.8 * possible, 50.0 * RUN_DT), rel=1e-12)
    assert e.auto_timestep.largest == pytest.approx(50.0 * RUN_DT)
    # the top grain falls onto the column: the step is re-chosen at the rebuilds
    runner.run(20_000)
    assert e.n_rebuilds > 0
    assert e.dt == pytest.approx(min(0.8 * e.critical_timestep(possible=True).critical, 50.0 * RUN_DT),
                                 rel=1e-12)
    runner.use_run_timestep()
    assert e.auto_timestep is None and e.dt == RUN_DT


def test_list_bound_caps_the_step_at_the_factor():
    runner = _runner(timestep_bound="list", timestep_safety=0.8, timestep_factor=1.5)
    runner.choose_timestep()
    assert runner.engine.dt == pytest.approx(1.5 * RUN_DT, rel=1e-12)


def test_an_unknown_bound_is_refused_by_name():
    with pytest.raises(ScenarioError, match="timestep_bound"):
        PackingParameters(timestep_bound="possible").validate()
