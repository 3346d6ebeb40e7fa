"""sample.preparation (issue 14): the confined preparation on a small specimen against
its targets, the scenario keys' validation, the lid key honoured by the run, and the
pieces (mean stress, fines share, plateau test) against hand-computed numbers."""

import math

import numpy as np
import pytest

from erodem.config.errors import ScenarioError
from erodem.config.scenario import load_scenario, parse_scenario_text
from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.specimen import DemSettings, Fraction, Grading, PackingParameters, SampleSpec, generate
from erodem.specimen import measure
from erodem.specimen.io import load_specimen, save_specimen
from erodem.specimen.pack import PLATEAU_GAIN, ratio_plateaued
from erodem.state import ParticleState
from tests.conftest import tiny_specimen

#: SPEC section 2 / issue 14: porosity of the confined specimen within +-0.02 of the target
POROSITY_TOL = 0.02
#: SPEC section 2: the fines' share of the solid in each quarter within +-25 % of the sample's
FINES_SHARE_RTOL = 0.25
#: a target denser than this grading packs in this tube without locked-in stress (the
#: settled preparation reaches ~0.415, tests/verification/test_specimen_packing.py)
CONFINED_TARGET_POROSITY = 0.40
#: the contacts' mean stress against the walls' virial (equilibrium at ratio < 1e-4,
#: measured 3e-4 on this specimen; overlaps of a few % shift the contact points)
STRESS_BALANCE_RTOL = 0.01
#: per-stage budget that keeps the test to a few seconds (the confined stage of this
#: specimen reaches the force criterion within ~20k steps)
SMALL_MAX_STEPS = 40_000


def _small_confined(**packing):
    packing.setdefault("max_steps", SMALL_MAX_STEPS)
    packing.setdefault("final_steps", 500)
    g = Grading([Fraction.single(2e-3, 0.8, "coarse"), Fraction.single(1e-3, 0.2, "fine")])
    return SampleSpec(0.010, 0.010, g, porosity=CONFINED_TARGET_POROSITY, seed=3,
                      packing=PackingParameters(**packing), name="small-confined",
                      preparation="confined")


@pytest.fixture(scope="module")
def confined():
    return generate(_small_confined(), dem=DemSettings())


def test_confined_reaches_target_porosity_homogeneously(confined):
    r = confined.report
    assert r.preparation == "confined"
    assert r.porosity == pytest.approx(CONFINED_TARGET_POROSITY, abs=POROSITY_TOL)
    # the lid stayed at the container height (fixed, no servo)
    assert confined.walls["lid"].point[2] == pytest.approx(0.010, rel=1e-15)
    s = confined.state
    fine = s.radius == s.radius.min()
    whole = float((s.radius[fine] ** 3).sum() / (s.radius**3).sum())
    assert len(r.fines_share_by_band) == 4
    for share in r.fines_share_by_band:
        assert share == pytest.approx(whole, rel=FINES_SHARE_RTOL)
    # the reported share is the exact sphere-slab volume of the fines in the band
    edges = np.linspace(0.0, r.sample_height, 5)
    v = measure.sphere_slab_volume(s.x[:, 2], s.radius, edges[0], edges[1])
    assert r.fines_share_by_band[0] == pytest.approx(v[fine].sum() / v.sum(), rel=1e-12)


def test_confined_locks_stress_in_and_reports_it(confined):
    r = confined.report
    assert r.converged, r.note
    pk = confined.spec.packing
    assert r.unbalanced_force_ratio < pk.unbalanced_force_tol
    assert r.max_overlap_ratio < pk.confined_max_overlap_ratio
    assert r.final_timestep == confined.dem.timestep
    weight = float(confined.state.mass.sum()) * 9.81
    # stress locked in: the lid and the cylinder are loaded, the lid by more than the
    # sample weight (a settled sample's lid carries < 1e-3 x the weight)
    assert r.wall_normal_forces["lid"] > weight
    assert r.wall_normal_forces["cylinder"] > 0.0
    assert r.locked_in_stress > 0.0
    # in equilibrium the contacts' mean stress equals the walls' virial over the volume:
    # p = (F_lid H + F_cyl R) / (3 pi R^2 H) (the bottom plane at z = 0 adds nothing; the
    # weight's term, ~W H / 2, and the wall shear are < 1e-3 of it here)
    R, H = 0.005, r.sample_height
    boundary = (r.wall_normal_forces["lid"] * confined.walls["lid"].point[2]
                + r.wall_normal_forces["cylinder"] * R) / (3.0 * math.pi * R**2 * H)
    assert r.locked_in_stress == pytest.approx(boundary, rel=STRESS_BALANCE_RTOL)
    assert "locked-in stress" in r.table() and "fines share" in r.table()
    # skeleton growth, fines growth, relax, confined, final
    assert [st["name"] for st in r.stages] == ["growth", "growth", "relax", "confined", "final"]


def test_confined_report_survives_the_sample_file(confined, tmp_path):
    back = load_specimen(save_specimen(confined, tmp_path / "c.h5"))
    assert back.spec.preparation == "confined"
    assert back.report == confined.report


def test_settled_is_the_default_preparation():
    assert SampleSpec(0.01, 0.01, Grading([Fraction.single(1e-3, 1.0)])).preparation == "settled"
    sc = load_scenario({"seed": 1, "sample": {"container": {"diameter": 0.01, "height": 0.01},
                                              "grading": [{"diameter": 1e-3, "mass_fraction": 1.0}],
                                              "porosity": 0.4}}, purpose="pack")
    assert sc.sample.preparation == "settled"
    assert sc.sample.lid_at_seepage == "removed"


@pytest.mark.parametrize("key, value, allowed", [
    ("preparation", "tamped", ["'settled'", "'confined'"]),
    ("lid_at_seepage", "open", ["'removed'", "'fixed'"]),
])
def test_scenario_keys_refused_naming_field_value_and_allowed_set(key, value, allowed):
    doc = {"seed": 1, "sample": {"container": {"diameter": 0.01, "height": 0.01},
                                 "grading": [{"diameter": 1e-3, "mass_fraction": 1.0}],
                                 "porosity": 0.4, key: value}}
    with pytest.raises(ScenarioError) as err:
        load_scenario(doc, purpose="pack")
    msg = str(err.value)
    for word in [f"sample.{key}", repr(value)] + allowed:
        assert word in msg, msg



@pytest.mark.parametrize("lid, kept", [("removed", False), ("fixed", True)])
def test_lid_key_honoured_by_the_run(lid, kept, tmp_path):
    from erodem.simulation import DEFAULT_SCENARIO, Simulation

    text = DEFAULT_SCENARIO.replace('lid_at_seepage = "removed"\n', f'lid_at_seepage = "{lid}"\n')
    assert f'lid_at_seepage = "{lid}"' in text
    specimen = tiny_specimen()
    assert "lid" in specimen.walls.names and specimen.walls["lid"].active
    sim = Simulation(parse_scenario_text(text), tmp_path / "run", specimen=specimen)
    model = sim.build()
    walls = model.engine.walls
    assert ("lid" in walls.names and walls["lid"].active) is kept


def test_mean_stress_of_one_grain_pressed_between_bottom_and_lid():
    """One grain of radius r pressed by overlap d against the bottom and the lid (no
    gravity): F = k_w d on each, k_w = E* pi r (deformability, grain-wall), and
    p = 2 F (r - d) / (3 pi R^2 H)."""
    r, d, R = 1e-3, 1e-5, 3e-3
    H = 2.0 * r - 2.0 * d
    s = ParticleState.from_arrays(np.array([[0.0, 0.0, r - d]]), np.array([r]), 2650.0)
    model = LinearContactModel(effective_modulus=1e8)
    e = DEMEngine(s, WallSet.container(2 * R, H), model, dt=1e-8, gravity=(0.0, 0.0, 0.0))
    e.run(1)
    kw = model.effective_modulus * math.pi * r
    f = kw * d
    assert e.wall_normal_force("bottom") == pytest.approx(f, rel=1e-6)
    expected = 2.0 * f * (r - d) / (3.0 * math.pi * R**2 * H)
    assert measure.mean_stress(e, R, H) == pytest.approx(expected, rel=1e-5)


def test_fines_share_profile_counts_exact_slab_volumes():
    # a coarse grain (r = 2 mm) in the lower half, two fines (r = 0.5 mm) in the upper
    x = np.array([[0.0, 0.0, 2e-3], [0.0, 0.0, 6e-3], [2e-3, 0.0, 6e-3]])
    radius = np.array([2e-3, 0.5e-3, 0.5e-3])
    share = measure.fines_share_profile(x, radius, 8e-3, 2)
    assert share[0] == pytest.approx(0.0, abs=1e-15)
    assert share[1] == pytest.approx(1.0, rel=1e-12)
    mixed = measure.fines_share_profile(x, radius, 8e-3, 1)
    assert mixed[0] == pytest.approx(2 * 0.5**3 / (2**3 + 2 * 0.5**3), rel=1e-12)


def test_ratio_plateau_needs_a_new_low_within_the_window():
    falling = [(k * 500, 1e-2 * 0.95 ** k) for k in range(100)]  # -5 % per 500 steps
    assert not ratio_plateaued(falling, 20_000)
    flat = [(k * 500, 1e-3 * (1.0 + 0.05 * (-1) ** k)) for k in range(100)]  # sloshing
    assert ratio_plateaued(flat, 20_000)
    # shorter than the window: never
    assert not ratio_plateaued(flat[:40], 20_000)
    # a new low just above the gain is not enough, just below it is
    edge = [(0, 1.0), (20_000, 1.0), (20_500, PLATEAU_GAIN * 1.0001)]
    assert ratio_plateaued(edge, 20_000)
    edge[-1] = (20_500, PLATEAU_GAIN * 0.9999)
    assert not ratio_plateaued(edge, 20_000)



def test_plateau_window_is_a_physical_time_of_the_largest_grain():
    """The stall window is PLATEAU_GRAVITY_TIMES x sqrt(d / (f g)) at the stage's step, or
    plateau_steps if longer: the same time at any step, shorter under raised gravity."""
    import math

    from erodem.specimen.settling import PLATEAU_GRAVITY_TIMES, plateau_window

    d, dt = 2e-3, 3.75e-7
    t_g = math.sqrt(d / 9.81)
    assert plateau_window(50_000, dt, d, 1.0) == math.ceil(PLATEAU_GRAVITY_TIMES * t_g / dt)
    # the final stage at the run's step (here 0.53 x) waits as long in time, so longer in steps
    assert plateau_window(50_000, 2e-7, d, 1.0) * 2e-7 == pytest.approx(PLATEAU_GRAVITY_TIMES * t_g, rel=1e-5)
    # 10 g: sqrt(10) x shorter
    assert plateau_window(50_000, dt, d, 10.0) == pytest.approx(plateau_window(50_000, dt, d, 1.0) / math.sqrt(10), rel=1e-5)
    # a longer plateau_steps wins; gravity off keeps plateau_steps
    assert plateau_window(10**7, dt, d, 1.0) == 10**7
    assert plateau_window(50_000, dt, d, 0.0) == 50_000


def test_plateau_window_is_capped_at_half_the_settling_budget():
    """A window longer than the stage's budget could never end it: the gravity-time window
    is capped at half of max_steps (the experiment's element: 10 mm grains under g' at a
    2e-7 s step, 4.0M steps of window against a 2M budget), never below plateau_steps."""
    import math

    from erodem.specimen.settling import PLATEAU_GRAVITY_TIMES, plateau_window

    d, dt, f = 10e-3, 2e-7, 0.6226
    uncapped = plateau_window(50_000, dt, d, f)
    assert uncapped == math.ceil(PLATEAU_GRAVITY_TIMES * math.sqrt(d / (f * 9.81)) / dt)
    assert 4.0e6 < uncapped < 4.1e6
    assert plateau_window(50_000, dt, d, f, budget=2_000_000) == 1_000_000
    # a window inside half the budget is left as it is (the settled test model's stages)
    assert plateau_window(50_000, 1e-6, 7.5e-3, 1.0, budget=2_000_000) == plateau_window(50_000, 1e-6, 7.5e-3, 1.0)
    # plateau_steps is the floor, however small the budget
    assert plateau_window(50_000, dt, d, f, budget=20_000) == 50_000
