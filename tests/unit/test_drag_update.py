"""``coupling.drag_update``: each grain's drag coefficient from the exchange's first step,
held with its current velocity ("exchange", the default), or the drag law every DEM step
("step"). The held drag is beta (u - v) to round-off, the law is evaluated afresh after
each exchange, a settling grain's velocity history follows the every-step law's closely,
and a run checkpointed mid-way resumes to the same bits."""

import numpy as np
import pytest

from erodem.contact.linear import LinearContactModel
from erodem.coupling.cfddem import CoupledModel
from erodem.coupling.drag import di_felice_drag
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.fluid.grid import FluidGrid
from erodem.state import ParticleState
from tests.verification.test_coupling import settling_model

RHO_S, RHO_F, MU_F = 2650.0, 1000.0, 1e-3
#: round-off bound of the held drag against numpy's beta (u - v) [-]
ROUND_OFF = 1e-15


def _grain_in_flow(seed):
    """Three grains apart in a uniform upward flow of 5 cm/s at n = 0.4, released from rest
    (no walls, soft contacts: they never touch)."""
    rng = np.random.default_rng(seed)
    x = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]]) + rng.uniform(-1e-4, 1e-4, (3, 3))
    r = rng.uniform(0.25e-3, 0.5e-3, 3)
    state = ParticleState.from_arrays(x, r, RHO_S)
    engine = DEMEngine(state, WallSet(), LinearContactModel(effective_modulus=1e6), dt=1e-5,
                       force_timestep=True)
    engine.hold_drag = True
    u = np.tile([0.0, 0.01, 0.05], (3, 1))
    engine.set_fluid(u, np.full(3, 0.4), np.zeros((3, 3)), density=RHO_F, viscosity=MU_F)
    return engine


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_held_coefficient_is_the_laws_at_the_first_step_then_kept(seed):
    engine = _grain_in_flow(seed)
    s = engine.state
    v0 = s.v.copy()
    engine.run(1)
    beta0 = engine.drag_beta.copy()
    for i in range(3):  # the first step: the law itself
        fx, fy, fz, beta = di_felice_drag(*(engine.fluid_u[i] - v0[i]), 0.4, s.radius[i], RHO_F, MU_F)
        assert beta0[i] == beta and np.array_equal(engine.drag[i], [fx, fy, fz])
    for _ in range(20):  # then beta held, the slip today's
        v_before = s.v.copy()
        engine.run(1)
        np.testing.assert_array_equal(engine.drag_beta, beta0)
        np.testing.assert_allclose(engine.drag, beta0[:, None] * (engine.fluid_u - v_before),
                                   rtol=ROUND_OFF, atol=0.0)
    # the grains accelerated: the law at their velocity now is another coefficient
    law_now = np.array([di_felice_drag(*(engine.fluid_u[i] - s.v[i]), 0.4, s.radius[i], RHO_F, MU_F)[3]
                        for i in range(3)])
    assert np.all(np.abs(law_now / beta0 - 1.0) > 1e-6)
    # a new exchange: the law afresh at the next step
    engine.set_fluid(engine.fluid_u, np.full(3, 0.4), np.zeros((3, 3)), density=RHO_F, viscosity=MU_F)
    v_before = s.v.copy()
    engine.run(1)
    fresh = np.array([di_felice_drag(*(engine.fluid_u[i] - v_before[i]), 0.4, s.radius[i], RHO_F, MU_F)[3]
                      for i in range(3)])
    np.testing.assert_array_equal(engine.drag_beta, fresh)


def test_step_mode_evaluates_the_law_every_step():
    engine = _grain_in_flow(1)
    engine.hold_drag = False
    s = engine.state
    engine.run(1)
    for _ in range(3):
        v_before = s.v.copy()
        engine.run(1)
        law = np.array([di_felice_drag(*(engine.fluid_u[i] - v_before[i]), 0.4, s.radius[i], RHO_F, MU_F)[3]
                        for i in range(3)])
        np.testing.assert_array_equal(engine.drag_beta, law)


def _settling_model(drag_update, d=0.75e-3, cell=0.01):
    """A quartz grain released from rest in a water column (the terminal-velocity test's)."""
    return settling_model(d, cell, 2e-6, 10, drag_update)


def test_held_coefficient_follows_the_every_step_law_while_the_grain_accelerates():
    """Over the acceleration to terminal velocity (response time ~0.03 s, exchanges of
    2e-5 s) the two velocity histories stay within 1e-3 of the terminal velocity."""
    step, held = _settling_model("step"), _settling_model("exchange")
    v_terminal = 0.1098  # m/s, the law's at n = 1 (tests/verification/test_coupling.py)
    for t in (0.002, 0.01, 0.03, 0.06):
        step.advance(t - step.engine.time)
        held.advance(t - held.engine.time)
        gap = abs(held.engine.state.v[0, 2] - step.engine.state.v[0, 2])
        assert gap < 1e-3 * v_terminal, (t, gap)
    assert held.engine.state.v[0, 2] < -0.5 * v_terminal  # it did accelerate


def test_checkpointed_run_resumes_to_the_same_bits_with_held_drag():
    cut = _settling_model("exchange")
    cut.advance(n_exchanges=13)
    cut.engine.run(4)  # mid-exchange: the held coefficients are this exchange's
    saved = cut.checkpoint_state()
    resumed = _settling_model("exchange")
    resumed.restore_state(saved)
    resumed.engine.run(6)
    resumed.advance(n_exchanges=17)
    cut.engine.run(6)
    cut.advance(n_exchanges=17)
    np.testing.assert_array_equal(resumed.engine.state.v, cut.engine.state.v)
    np.testing.assert_array_equal(resumed.engine.state.x, cut.engine.state.x)
    assert resumed.engine.state.v[0, 2] != 0.0


def test_held_coefficient_is_the_coupled_default():
    assert _settling_model("exchange").engine.hold_drag
    assert not _settling_model("step").engine.hold_drag
    grid = FluidGrid(radius=0.005, sample_height=0.04, cell_size=0.01, headroom=0.0, n_lateral=1)
    state = ParticleState.from_arrays([[0.0, 0.0, 0.02]], 0.3e-3, RHO_S)
    model = CoupledModel(DEMEngine(state, WallSet(), dt=1e-6), grid)
    assert model.drag_update == "exchange" and model.engine.hold_drag


def test_scenario_keys_reach_the_run(tmp_path):
    """coupling.drag_update and dem.fast_math from a scenario to the built model's engine."""
    from pathlib import Path

    from erodem.config.scenario import load_scenario
    from erodem.simulation.build import build_model
    from erodem.specimen.io import load_specimen

    fixture = Path(__file__).resolve().parents[1] / "data" / "seed-like-bed.h5"
    text = (fixture.with_suffix(".toml")).read_text()
    for update, fast in (("step", False), ("exchange", True)):
        doc = load_scenario(fixture.with_suffix(".toml"), purpose="pack").to_toml_dict()
        doc["coupling"] = {**doc.get("coupling", {}), "drag_update": update}
        doc["dem"] = {**doc["dem"], "fast_math": fast}
        doc["sample"] = {"file": str(fixture)}
        doc["loading"] = {"gradient": {"kind": "constant", "value": 0.1}, "duration": 1e-3}
        model, _ = build_model(load_scenario(doc), load_specimen(fixture))
        assert model.drag_update == update and model.engine.hold_drag == (update == "exchange")
        assert model.engine.fast_math is fast
    assert "drag_update" not in text  # the fixture's scenario leaves both to their defaults
