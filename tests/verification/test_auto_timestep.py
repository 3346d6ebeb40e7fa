"""The automatic DEM time step (issue 13 item 3, docs/dem.md "Automatic time step").

``dem.timestep = "auto"`` keeps the step at or under ``timestep_safety`` x the critical step of
the current contacts (at the start and at every list rebuild); with a fluid the step is
``dt_f / k`` for the smallest whole ``k`` under that bound, so exchanges stay on the fluid step.
Checked here: the arithmetic of k; the bound at every exchange of a pile whose contacts stiffen
as it forms; exact time on the exchange grid; a binary collision's restitution at the default
safety; and a coupled bidisperse bed in the seed's regime (size ratio 10, grains larger than the
cells) that heaves: its bulk series with "auto" against a fixed 1e-7 s step.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from erodem.config.scenario import DEFAULT_RUN_TIMESTEP_SAFETY, ScenarioError, parse_scenario_text
from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet
from erodem.engine import AutoTimestep, DEMEngine, steps_per_period
from erodem.simulation import Simulation
from erodem.state import ParticleState

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "seed-like-bed.h5"
#: relative rounding allowed on "at or under the bound" and on exact exchange times
ROUNDING = 1e-12
#: an elastic collision's restitution at the default safety: within 2.5 % of 1 (the leapfrog's
#: entry/exit error at 6 steps per contact; measured 1.0197)
ELASTIC_RESTITUTION_TOL = 0.025


@pytest.mark.parametrize("period, bound", [(2e-5, 7.9e-7), (2e-5, 2e-5), (2e-5, 3e-5), (1e-5, 3.3333333e-6),
                                           (2e-5, 1e-7), (1.0, 0.1)])
def test_steps_per_period_is_the_fewest_whole_steps_under_the_bound(period, bound):
    k = steps_per_period(period, bound)
    assert period / k <= bound
    assert k == 1 or period / (k - 1) > bound


def test_auto_timestep_refuses_a_safety_outside_0_1():
    for bad in (0.0, 1.5, -0.2):
        with pytest.raises(ValueError, match=r"timestep_safety .* \(0, 1\]"):
            AutoTimestep(bad)


def _pile(n_side=4, seed=3):
    """64 grains of 1 mm dropped into a 6 mm box: contacts form as the pile builds (a free
    grain is assessed against one wall contact, one in the pile against several), so the
    critical step falls while it runs."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*(np.arange(n_side),) * 3, indexing="ij"), -1).reshape(-1, 3)
    x = 1.0e-3 + 1.3e-3 * g + rng.uniform(-5e-5, 5e-5, g.shape)
    state = ParticleState.from_arrays(x, np.full(len(x), 0.5e-3), 2650.0, friction=0.5)
    walls = WallSet.box((0, 0, 0), (6e-3, 6e-3, 12e-3), top=False, friction=0.5)
    # 20 g: the pile forms within a few hundred exchanges
    return DEMEngine(state, walls, LinearContactModel(effective_modulus=1e8), dt=1e-8, local_damping=0.3,
                     gravity=(0.0, 0.0, -20.0 * 9.81))


def test_step_stays_under_the_bound_and_exchanges_stay_whole_while_a_pile_forms():
    eng = _pile()
    quantum = 2e-5
    eng.set_auto_timestep(DEFAULT_RUN_TIMESTEP_SAFETY, quantum=quantum)
    worst = 0.0
    for k in range(1, 501):
        eng.run_for(quantum)
        assert eng.time == pytest.approx(k * quantum, rel=ROUNDING)
        assert quantum / eng.dt == pytest.approx(round(quantum / eng.dt), rel=ROUNDING)
        worst = max(worst, eng.dt / (eng.auto_timestep.safety * eng.critical_timestep().critical))
    assert worst <= 1.0 + ROUNDING
    rec = eng.timestep_record
    # the pile stiffened while it ran: the step was changed, within the exchange too
    assert rec.changes > 0 and rec.smallest < rec.largest
    assert eng.steps > 500  # several steps per exchange, not one


def test_step_follows_the_bound_without_a_quantum():
    eng = _pile()
    dt = eng.set_auto_timestep(0.4)
    assert dt == pytest.approx(0.4 * eng.critical_timestep(possible=True).critical, rel=ROUNDING)
    eng.run(3000)
    assert eng.dt == pytest.approx(0.4 * eng.critical_timestep(possible=True).critical, rel=ROUNDING)
    with pytest.raises(ValueError, match="not a whole number"):
        eng.run_for(eng.dt * 2.5)


def test_elastic_collision_at_the_default_safety_keeps_its_energy():
    """Two equal 1 mm grains, head-on, no damping: with the step at the default safety (0.8)
    of the critical step of the possible contacts (6 steps per contact), the restitution stays
    within 2.5 % of 1. Measured 1.0197 (0.5: 1.0044; 0.3: 1.0014; 10:1 sizes at 0.8: 1.0017)."""
    r = 1.0e-3
    state = ParticleState.from_arrays([[0, 0, 0], [2 * r + 1e-9, 0, 0]], [r, r], 2650.0,
                                      v=[[0.05, 0, 0], [-0.05, 0, 0]], friction=0.5)
    eng = DEMEngine(state, WallSet(), LinearContactModel(effective_modulus=1e9), dt=1e-9, gravity=(0, 0, 0))
    eng.set_auto_timestep(DEFAULT_RUN_TIMESTEP_SAFETY)
    started = False
    for _ in range(100_000):
        eng.run(1)
        touching = bool(np.any(eng.neighbors.half_overlap > 0))
        started |= touching
        if started and not touching:
            break
    assert started
    restitution = -(state.v[0, 0] - state.v[1, 0]) / 0.1
    assert abs(restitution - 1.0) < ELASTIC_RESTITUTION_TOL


SCENARIO = """
name = "seed-like bed heaving"
seed = 1
[sample]
file = "{specimen}"
[dem]
{step}
effective_modulus = 1e8
stiffness_ratio = 1.25
friction = 0.5
wall_friction = 0.5
[fluid]
cell_size = 4e-3
headroom = 0.008
timestep = 2e-5
{coupling}
[loading]
gradient = {{ kind = "constant", value = {gradient} }}
duration = {duration}
"""
#: 4.4 x Terzaghi's gradient of the fixture, (G_s - 1)(1 - n) = 0.675 at n = 0.591: the bed heaves
HEAVE_GRADIENT = 3.0
DURATION_S = 2e-3
#: bulk agreement, "auto" against 1e-7 s: grain paths are chaotic and bulk series are not; the
#: tolerance is 2 % of the change over the run, the size of the scatter of two runs 1e-7 apart
#: on the test model (outlet velocity 1.4 %, benchmarks/RESULTS.md). Measured here at 4 ms:
#: rise of the mean grain height 0.04 % (safety 0.5: 0.02 %; 1.0: 0.3 %), outlet velocity 0.02 %.
BULK_TOL = 0.02


def _heave(tmp_path, step, coupling):
    text = SCENARIO.format(specimen=FIXTURE, step=step, coupling=coupling, gradient=HEAVE_GRADIENT,
                           duration=DURATION_S)
    model = Simulation(parse_scenario_text(text), run_dir=tmp_path, scenario_text=text).build()
    eng, s = model.engine, model.engine.state
    z0 = float(s.x[:, 2].mean())
    n_ex = round(DURATION_S / model.fluid_dt)
    worst = 0.0
    for _ in range(n_ex):
        model.advance(n_exchanges=1)
        if eng.auto_timestep is not None:
            worst = max(worst, eng.dt / (eng.auto_timestep.safety * eng.critical_timestep().critical))
    assert eng.time == pytest.approx(DURATION_S, rel=ROUNDING)
    return float(s.x[:, 2].mean()) - z0, float(model.outlet_velocity), eng.steps, worst


def test_auto_step_on_a_heaving_bidisperse_bed_agrees_with_a_fixed_step(tmp_path):
    rise_f, u_f, steps_f, _ = _heave(tmp_path / "fixed", "timestep = 1e-7", "[coupling]\ninterval = 200")
    rise_a, u_a, steps_a, worst = _heave(tmp_path / "auto", 'timestep = "auto"', "")
    print(f"DEM steps fixed / auto = {steps_f} / {steps_a} = {steps_f / steps_a:.2f}")
    assert rise_f > 0 and u_f > 0  # it does heave
    assert rise_a == pytest.approx(rise_f, rel=BULK_TOL)
    assert u_a == pytest.approx(u_f, rel=BULK_TOL)
    assert worst <= 1.0 + ROUNDING
    assert steps_f / steps_a > 2.5  # the point of it: measured 3.3


def test_scenario_auto_step_rules():
    base = 'name = "x"\n[sample]\nfile = "a.h5"\n[dem]\ntimestep = {step}\n{more}\n[loading]\n' \
           'gradient = {{ kind = "constant", value = 1.0 }}\nduration = 0.01\n'
    sc = parse_scenario_text(base.format(step='"auto"', more=""))
    assert sc.auto_timestep and sc.exchange_interval is None
    assert sc.fluid_timestep == pytest.approx(2e-5)
    assert sc.dem.timestep_safety == DEFAULT_RUN_TIMESTEP_SAFETY
    sc = parse_scenario_text(base.format(step='"auto"', more="timestep_safety = 0.3\n[fluid]\ntimestep = 1e-5"))
    assert sc.fluid_timestep == pytest.approx(1e-5) and sc.dem.timestep_safety == 0.3
    with pytest.raises(ScenarioError, match=r"coupling.interval = 50: with dem.timestep = \"auto\""):
        parse_scenario_text(base.format(step='"auto"', more="[coupling]\ninterval = 50"))
    with pytest.raises(ScenarioError, match=r"dem.timestep = 'fast'.*\"auto\""):
        parse_scenario_text(base.format(step='"fast"', more=""))
    with pytest.raises(ScenarioError, match=r"dem.timestep_safety = 1.5"):
        parse_scenario_text(base.format(step='"auto"', more="timestep_safety = 1.5"))
    fixed = parse_scenario_text(base.format(step="2e-7", more=""))
    assert fixed.exchange_interval == 100 and not math.isclose(fixed.fluid_timestep, 0.0)
