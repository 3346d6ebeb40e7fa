"""coupling.pressure_gradient_force: the schema key, its way into CoupledModel, the resolved
scenario and the checkpoint (issue 14 item 2; the physics is in
tests/verification/test_coupling.py)."""

import tomllib

import numpy as np
import pytest

from erodem.config.scenario import ScenarioError, parse_scenario_text
from erodem.coupling.cfddem import CoupledModel
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.fluid import FluidGrid
from erodem.state import ParticleState

from tests.unit.test_scenario import GOOD


def _with(value: str) -> str:
    return GOOD.replace("[coupling]\ninterval = 100", f"[coupling]\ninterval = 100\npressure_gradient_force = {value}")


def test_default_is_on_and_false_is_kept_in_the_resolved_scenario():
    assert parse_scenario_text(GOOD).coupling.pressure_gradient_force is True
    sc = parse_scenario_text(_with("false"))
    assert sc.coupling.pressure_gradient_force is False
    assert tomllib.loads(sc.to_toml())["coupling"]["pressure_gradient_force"] is False
    assert tomllib.loads(parse_scenario_text(GOOD).to_toml())["coupling"]["pressure_gradient_force"] is True


def test_a_non_boolean_is_refused_naming_the_key():
    with pytest.raises(ScenarioError, match=r"coupling.pressure_gradient_force = 'no'.*true or false"):
        parse_scenario_text(_with('"no"'))
    with pytest.raises(ValueError, match="pressure_gradient_force = 1; must be True or False"):
        _model(1)


def _model(flag):
    grid = FluidGrid(radius=0.01, sample_height=0.02, cell_size=0.02, headroom=0.0, n_lateral=1)
    state = ParticleState.from_arrays(np.array([[0.0, 0.0, 0.01]]), 1e-3, 2650.0, fixed=1)
    engine = DEMEngine(state, WallSet(), dt=2e-5, force_timestep=True)
    return CoupledModel(engine, grid, interval=1, gradient=1.0, pressure_gradient_force=flag)


def test_grain_static_force_is_buoyancy_alone_without_it():
    """One exchange at i = 1: the static force is -V grad p' - rho_f V g with it, and the
    buoyancy -rho_f V g alone without it (SPEC section 4)."""
    on, off = _model(True), _model(False)
    on.exchange(), off.exchange()
    volume = on.state.volume[0]
    buoyancy = -1000.0 * volume * on.engine.gravity
    gradp = on.fields.pressure_gradient[0, 0, 0]
    assert gradp[2] < 0.0
    np.testing.assert_allclose(on.engine.f_ext[0], buoyancy - volume * gradp, rtol=1e-12)
    np.testing.assert_array_equal(off.engine.f_ext[0], buoyancy)


def test_checkpoint_keeps_the_setting_and_refuses_the_other():
    off = _model(False)
    off.advance(n_exchanges=2)
    saved = off.checkpoint_state()
    assert saved["coupling"]["pressure_gradient_force"] is False
    again = _model(False)
    again.restore_state(saved)
    assert again.n_exchanges == 2
    with pytest.raises(ValueError, match="written with coupling.pressure_gradient_force = false, this run has true"):
        _model(True).restore_state(saved)
    del saved["coupling"]["pressure_gradient_force"]  # a checkpoint from before the key
    _model(True).restore_state(saved)
