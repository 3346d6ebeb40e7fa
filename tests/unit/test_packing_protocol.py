"""Pieces of the packing protocol: gravity stages, growth step, growth phases, and the
contact-history transfer between engines (docs/specimen.md)."""

import dataclasses
import math

import numpy as np
import pytest

from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.specimen.pack import (
    ContactHistory,
    fines_sifted,
    growth_phases,
    growth_step,
    settling_gravity_factors,
    stiffening_factors,
)
from erodem.specimen.placement import (
    SIFTED_SITE_FILL,
    TIGHTEST_CONSTRICTION_RATIO,
    fines_pass_skeleton,
    place,
    place_among,
)
from erodem.specimen.grading import SpecimenError
from erodem.specimen.spec import PackingParameters
from erodem.state import ParticleState


def test_settling_gravity_factors_are_geometric_down_to_one():
    f = settling_gravity_factors(10.0, 2)
    assert f == pytest.approx([10.0, math.sqrt(10.0), 1.0], rel=1e-15)
    assert settling_gravity_factors(1.0, 4) == [1.0]


def test_stiffening_factors_are_geometric_up_to_one():
    assert stiffening_factors(0.01, 2) == pytest.approx([0.1, 1.0], rel=1e-14)
    assert stiffening_factors(0.001, 3) == pytest.approx([0.01, 0.1, 1.0], rel=1e-14)
    assert stiffening_factors(1.0, 2) == [1.0]


def test_softer_contact_model_lengthens_the_critical_step():
    # deformability method: k_n = E* pi r^2 / L, so the critical step sqrt(m / k)
    # scales with 1 / sqrt(E*): a hundredth of the stiffness, ten times the step
    engine = _pressed_engine()
    stiff = engine.critical_timestep().critical
    model = engine.model
    engine.set_contact_model(dataclasses.replace(model, effective_modulus=0.01 * model.effective_modulus))
    assert engine.critical_timestep().critical == pytest.approx(10.0 * stiff, rel=1e-12)
    engine.set_contact_model(model)
    assert engine.critical_timestep().critical == pytest.approx(stiff, rel=1e-15)


def test_growth_step_bounds_the_created_overlap():
    r = np.array([3.75e-3, 3.75e-3, 0.375e-3, 0.375e-3])
    both = np.ones(4, dtype=bool)
    # two growing grains: overlap eps (r_i + r_j) / min(r_i, r_j) <= 0.05 -> eps = 0.05 / 11
    assert growth_step(r, both, 0.05) == pytest.approx(0.05 / 11.0, rel=1e-15)
    fines = np.array([False, False, True, True])
    # only the fines grow: fine-fine 2 eps, fine-coarse eps r_f / r_c < eps
    assert growth_step(r, fines, 0.05) == pytest.approx(0.025, rel=1e-15)


def test_growth_phases_skeleton_then_finest_group():
    r = np.array([3.75e-3, 0.375e-3, 3.75e-3, 0.375e-3])
    skeleton, fines = growth_phases(r)
    np.testing.assert_array_equal(skeleton, [True, False, True, False])
    np.testing.assert_array_equal(fines, ~skeleton)
    (one,) = growth_phases(np.full(5, 1e-3))
    assert one.all()


def test_place_among_keeps_clear_of_fixed_grains():
    rng = np.random.default_rng(0)
    rc = np.full(6, 2e-3)
    xc = place(rc, 5e-3, 10e-3, rng)
    rf = np.full(40, 0.4e-3)
    xf = place_among(rf, xc, rc, 5e-3, 10e-3, rng)
    d = np.linalg.norm(xf[:, None, :] - xc[None, :, :], axis=2)
    assert np.all(d >= rf[:, None] + rc[None, :])
    assert np.all(np.hypot(xf[:, 0], xf[:, 1]) + rf <= 5e-3)


def test_tightest_constriction_of_three_touching_spheres():
    # the circle inscribed between three touching spheres of diameter D: its centre is
    # D / sqrt(3) from each sphere centre, so its diameter is 2 (D / sqrt(3) - D / 2)
    D = 7.5e-3
    assert TIGHTEST_CONSTRICTION_RATIO * D == pytest.approx(2.0 * (D / math.sqrt(3.0) - D / 2.0),
                                                            rel=1e-14)
    assert TIGHTEST_CONSTRICTION_RATIO == pytest.approx(0.1547, abs=1e-4)
    assert fines_pass_skeleton(0.75e-3, 7.5e-3)  # the reference soil: d / D = 0.1
    assert not fines_pass_skeleton(1.0e-3, 2.0e-3)  # d / D = 0.5: the skeleton holds them
    assert not fines_pass_skeleton(0.16 * D, D)
    assert fines_sifted("auto", np.array([0.375e-3]), np.array([3.75e-3]))
    assert not fines_sifted("auto", np.array([0.5e-3]), np.array([1.0e-3]))
    assert fines_sifted("sifted", np.array([0.5e-3]), np.array([1.0e-3]))
    assert not fines_sifted("uniform", np.array([0.375e-3]), np.array([3.75e-3]))


def test_sifted_placement_fills_the_voids_from_the_bottom_up():
    R, H = 5e-3, 10e-3
    rc = np.full(6, 2e-3)
    xc = place(rc, R, H, np.random.default_rng(0))
    rf = np.full(300, 0.2e-3)  # below RSA_MAX_GRAINS: sifted placement still uses the lattice
    uniform = place_among(rf, xc, rc, R, H, np.random.default_rng(1))
    sifted = place_among(rf, xc, rc, R, H, np.random.default_rng(1), sifted=True)
    for xf in (uniform, sifted):  # both clear of the skeleton and inside the wall
        d = np.linalg.norm(xf[:, None, :] - xc[None, :, :], axis=2)
        assert np.all(d >= rf[:, None] + rc[None, :])
        assert np.all(np.hypot(xf[:, 0], xf[:, 1]) + rf <= R)
        assert np.all(np.linalg.norm(xf[:, None, :] - xf[None, :, :], axis=2)[np.triu_indices(300, 1)]
                      >= 2 * rf[0])
    # sifted: the fines take SIFTED_SITE_FILL of the lowest free sites, so they stand
    # in the lower part of the container, well below the uniform spread
    assert np.median(sifted[:, 2]) < 0.5 * np.median(uniform[:, 2])
    assert sifted[:, 2].max() < 0.6 * H
    assert 0.0 < SIFTED_SITE_FILL < 1.0


def _pressed_engine():
    """A few grains pressed together under gravity in a small box, sheared a little."""
    rng = np.random.default_rng(1)
    r = np.full(12, 1e-3)
    x = place(r, 3e-3, 8e-3, rng)
    s = ParticleState.from_arrays(x, r, 2650.0, friction=0.5)
    e = DEMEngine(s, WallSet.container(6e-3, 8e-3), LinearContactModel(effective_modulus=1e8),
                  dt=1e-6, local_damping=0.7)
    e.run(40000)  # 0.04 s: the grains fall ~8 mm and come to rest on each other
    return e


def test_contact_history_transfers_to_a_new_engine():
    e = _pressed_engine()
    assert np.any(e.neighbors.shear != 0.0)
    h = ContactHistory.capture(e)
    s = e.state.copy()
    fresh = DEMEngine(s, WallSet.container(6e-3, 8e-3), LinearContactModel(effective_modulus=1e8),
                      dt=2e-7)
    h.apply(fresh)
    # same grains, same order: the rebuilt list holds every saved pair with its force
    got = {(int(a), int(b)): fresh.neighbors.shear[k]
           for k, (a, b) in enumerate(zip(fresh.neighbors.first, fresh.neighbors.col))}
    for a, b, f in zip(h.pair_first, h.pair_second, h.pair_shear):
        np.testing.assert_array_equal(got[(int(a), int(b))], f)
    np.testing.assert_array_equal(fresh.cyl_shear[0], e.cyl_shear[0])
    # a pair saved the other way round gets the opposite force
    flipped = ContactHistory(h.pair_second, h.pair_first, -h.pair_shear, h.wall_shear)
    again = DEMEngine(e.state.copy(), WallSet.container(6e-3, 8e-3),
                      LinearContactModel(effective_modulus=1e8), dt=2e-7)
    flipped.apply(again)
    np.testing.assert_array_equal(again.neighbors.shear, fresh.neighbors.shear)


@pytest.mark.parametrize("table, words", [
    ({"fines_placement": "layered"}, ["sample.packing.fines_placement", "'layered'", "'sifted'"]),
    ({"fines_placement": 1}, ["sample.packing.fines_placement", "string"]),
    ({"packing_stiffness_factor": 0.0}, ["sample.packing.packing_stiffness_factor", "(0, 1]"]),
    ({"packing_stiffness_factor": 2.0}, ["sample.packing.packing_stiffness_factor", "(0, 1]"]),
    ({"compaction_steps": 0}, ["sample.packing.compaction_steps", "greater than or equal to 1"]),
    ({"compaction_steps": 1.5}, ["sample.packing.compaction_steps", "valid integer"]),
    ({"lid_servo": 1}, ["sample.packing.lid_servo", "valid boolean"]),
    ({"max_step": 10}, ["sample.packing.max_step", "unknown key", "did you mean 'max_steps'"]),
    ({"unbalanced_force_measure": "max"},
     ["sample.packing.unbalanced_force_measure", "'max'", "'mean'", "'by-fraction'"]),
])
def test_bad_packing_parameters_name_the_field(table, words):
    with pytest.raises(SpecimenError) as err:
        PackingParameters.from_dict(table).validate()
    for w in words:
        assert w in str(err.value)


def test_uniform_density_scaling_is_a_change_of_time_unit():
    """Density x f, gravity / f (the true weight m g) and the step x sqrt(f) (the critical
    step grows so): with Cundall local damping, which does not depend on the mass, every
    step moves the grains exactly as before - the same number of steps for the same
    rearrangement (docs/specimen.md, "What each lever saved"). Uniform density scaling
    therefore saves no step in a quasi-static stage."""
    f = 100.0
    base = _pressed_engine()
    x0 = base.state.x.copy()
    runs, critical = [], []
    for scale in (1.0, f):
        s = base.state.copy()
        s.density[:] *= scale
        s.v[:] /= math.sqrt(scale)  # the same displacement per step
        s.omega[:] /= math.sqrt(scale)
        e = DEMEngine(s, WallSet.container(6e-3, 8e-3), LinearContactModel(effective_modulus=1e8),
                      dt=1e-6 * math.sqrt(scale), local_damping=0.7,
                      gravity=(0.0, 0.0, -9.81 / scale))
        ContactHistory.capture(base).apply(e)
        critical.append(e.critical_timestep().critical)
        e.state.x[:, 2] += 1e-4  # a 0.1 mm drop: the grains fall and rearrange
        e.run(3000)
        runs.append(e.state.x.copy())
    assert critical[1] == pytest.approx(math.sqrt(f) * critical[0], rel=1e-12)
    moved = np.abs(runs[0] - x0).max()
    assert moved > 1e-5
    np.testing.assert_allclose(runs[1], runs[0], rtol=0.0, atol=1e-9 * moved)


def _settling_checks(raised_gravity_tol=None, max_steps=20_000, settling_timestep_safety=None, dt=False):
    """The equilibrium checks (stage, gravity factor, steps, ratio, and with ``dt`` the step)
    of a few dozen 2 mm grains settled in a Ø 8 x 6 mm tube (10, 3.16, 1 g), each stage's
    budget ``max_steps``."""
    from erodem.specimen import DemSettings, Fraction, Grading, SampleSpec, generate

    checks = []
    spec = SampleSpec(0.008, 0.006, Grading([Fraction.single(2e-3, 1.0, "grain")]), porosity=0.5, seed=1,
                      packing=PackingParameters(max_steps=max_steps, deposition_steps=2000, final_steps=100,
                                                check_interval=100, raised_gravity_tol=raised_gravity_tol,
                                                settling_timestep_safety=settling_timestep_safety))
    generate(spec, dem=DemSettings(), progress=lambda ev: checks.append(
        (ev.stage, ev.gravity_factor, ev.steps, ev.unbalanced_force_ratio) + ((ev.dt,) if dt else ())))
    stages: dict[tuple, list] = {}
    for stage, gravity, *rest in checks:
        stages.setdefault((stage, gravity), []).append(tuple(rest))
    return stages


def test_the_raised_gravity_stages_end_at_their_own_tolerance_the_last_at_equilibrium():
    """``raised_gravity_tol`` ends each settling stage under raised gravity at the first check
    below it; the stage under g still needs ``unbalanced_force_tol`` (1e-4), and without the key
    the raised stages do too (issue 24 item 2: the 10 g stage's budget is 31 % of the settled
    test model's packing steps)."""
    tol, budget = 1e-2, 20_000
    loose, strict = _settling_checks(tol), _settling_checks(None)
    raised = [key for key in loose if key[0] == "settling" and key[1] > 1.0]
    assert len(raised) == 2  # 10 and 3.16 g
    for key in raised:
        ratios = [r for _, r in loose[key]]
        assert ratios[-1] < tol <= min(ratios[:-1])  # ended at its first check below tol
        assert loose[key][-1][0] - loose[key][0][0] < budget
    # the same packing without the key went on past that check, to its budget
    first = raised[0]
    assert strict[first][:len(loose[first])] == loose[first]
    assert strict[first][-1][0] - strict[first][0][0] > loose[first][-1][0] - loose[first][0][0]
    # under g the stage ends only at 1e-4 (this bed never gets there: at its budget, 5e-3 to
    # 2e-2), whatever the raised stages' tolerance
    under_g = loose[("settling", 1.0)]
    assert min(r for _, r in under_g) >= PackingParameters().unbalanced_force_tol
    assert under_g[-1][0] - under_g[0][0] == budget - 100  # the first check is 100 steps in


def _chosen_steps(monkeypatch, **kwargs):
    """:func:`_settling_checks` (with the step), and each step the packing chose
    (``StageRunner.choose_timestep``): (safety, the current contacts' critical step [s], the
    step chosen [s], the run's step [s], the largest allowed [s])."""
    from erodem.specimen.settling import StageRunner

    chosen, choose = [], StageRunner.choose_timestep

    def spy(self, safety=None):
        choose(self, safety)
        chosen.append((self.safety, self.engine.critical_timestep().critical, self.engine.dt,
                       self.run_dt, self.pk.timestep_factor * self.run_dt))

    with monkeypatch.context() as patch:
        patch.setattr(StageRunner, "choose_timestep", spy)
        return _settling_checks(dt=True, **kwargs), chosen


def test_the_settling_stages_take_their_own_step_safety_the_other_stages_the_default(monkeypatch):
    """``settling_timestep_safety`` sets each settling stage's step to that fraction of the
    critical step of the contacts at the stage's start (here 0.6 against the default 0.3), and
    leaves every stage before them bit for bit as it was (issue 24 item 2: the settling is 59 %
    of the settled test model's packing steps, all at 0.3 x critical)."""
    base, base_chosen = _chosen_steps(monkeypatch, max_steps=2000)
    fast, fast_chosen = _chosen_steps(monkeypatch, max_steps=2000, settling_timestep_safety=0.6)
    keys = list(base)
    settling = [key for key in keys if key[0] == "settling"]
    before = keys[:keys.index(settling[0])]
    assert before and all(fast[key] == base[key] for key in before)  # deposition, growth: the same
    assert len(settling) == 3  # 10, 3.16, 1 g
    # the steps chosen with the key set: the stages before the settling at the default, then
    # one a settling stage at 0.6, none of them held by the run's step or the largest allowed
    default = PackingParameters().timestep_safety
    for chosen, safety in ((base_chosen, default), (fast_chosen, 0.6)):
        at_settling = chosen[-len(settling):]
        assert all(s == default for s, *_ in chosen[:-len(settling)])
        for (s, critical, dt, run_dt, largest), key in zip(at_settling, settling):
            assert s == safety and run_dt < dt < largest
            assert dt == pytest.approx(safety * critical, rel=1e-12)  # Δt / Δt_critical = safety
    # and the stages run at it: each settling stage's first check reads the step chosen for it
    for checks, chosen in ((base, base_chosen), (fast, fast_chosen)):
        assert [checks[key][0][-1] for key in settling] == [dt for _, _, dt, *_ in chosen[-len(settling):]]
    # the same bed at the first settling stage's start: exactly twice the step
    assert fast[settling[0]][0][-1] == pytest.approx(2.0 * base[settling[0]][0][-1], rel=1e-12)


@pytest.mark.parametrize("key, value", [("raised_gravity_tol", 1e-3), ("settling_timestep_safety", 0.6)])
@pytest.mark.parametrize("preparation", ["confined", "layered"])
def test_settling_keys_outside_the_settled_preparation_are_refused(preparation, key, value):
    """Only the settled preparation has the settling stages (under raised gravity): the key
    elsewhere would be silently ignored, so it is refused naming the key, its value and the
    preparation."""
    from erodem.config.errors import ScenarioError
    from erodem.config.scenario import load_scenario

    doc = {"seed": 1, "sample": {"container": {"diameter": 0.02, "height": 0.02},
                                 "grading": [{"diameter": 2e-3, "mass_fraction": 1.0}], "porosity": 0.45,
                                 "preparation": preparation, "packing": {key: value}}}
    with pytest.raises(ScenarioError, match=rf"sample.packing.{key} = {value:g}.*'{preparation}'"):
        load_scenario(doc, purpose="pack")
    doc["sample"]["preparation"] = "settled"
    assert getattr(load_scenario(doc, purpose="pack").sample.packing, key) == value
