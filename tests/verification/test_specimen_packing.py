"""Specimen packing on a small specimen (Ø 10 mm x 10 mm, 2 mm + 1 mm grains, 4:1 by
mass, ~250 grains): equilibrium, porosity, containment, determinism, sample-file round
trip, and a reloaded specimen staying at rest."""

import numpy as np
import pytest

from erodem.specimen import (
    DemSettings,
    Fraction,
    Grading,
    PackingParameters,
    SampleSpec,
    SpecimenError,
    generate,
    make_engine,
)
from erodem.specimen import measure
from erodem.specimen.io import load_specimen, read_grain_csv, save_specimen, write_grain_csv

#: a re-settled packing keeps its porosity within this (issue 3's +-0.02)
POROSITY_TOL = 0.02
#: the target that sets the grain count, V_solid = (1 - n0) A H (the settled preparation
#: settles to the porosity gravity deposition gives, not to n0)
SMALL_TARGET_POROSITY = 0.42
#: the settled porosity of this specimen over seeds 3-6 at the default damping 0.7
#: (benchmarks/RESULTS.md, "The packing's local damping as a lever": 0.4235, 0.4528, 0.4754,
#: 0.4417): mean and standard deviation. 250 grains, 5 coarse diameters across: the seed
#: scatter (0.022) is wider than issue 3's +-0.02, which this test once held at seed 3 alone
#: (0.4235; seeds 4 and 5 miss it). The +-0.02 target is held where the preparation controls
#: the porosity: the layered one (tests/verification/test_layered_preparation.py)
SETTLED_POROSITY_MEAN, SETTLED_POROSITY_SD = 0.448, 0.022
#: the band asserted: the seeds' mean +- this many standard deviations
SETTLED_POROSITY_SDS = 3.0
#: settling budget per stage: the gravity stages of this specimen take 0.5M-1.75M steps in
#: all to reach the criterion (seeds 3-8, measured 2026-12-20, docs/specimen.md "Stage-end
#: rule"); 200k a stage left four of six seeds unconverged, and seed 3 (this file's) met
#: the mean criterion at 9.1e-5 against 1e-4, by a hair
FAST_MAX_STEPS = 1_000_000
#: a budget that only has to tell two seeds apart (the placement differs at once)
SHORT_MAX_STEPS = 20_000
#: the lid is set on the settled surface: it may carry at most this x the sample weight
LID_LOAD_TOL = 1e-3


def _small_spec(seed=3, **packing):
    packing.setdefault("max_steps", FAST_MAX_STEPS)
    packing.setdefault("final_steps", 500)
    g = Grading([Fraction.single(2e-3, 0.8, "coarse"), Fraction.single(1e-3, 0.2, "fine")])
    return SampleSpec(0.010, 0.010, g, porosity=SMALL_TARGET_POROSITY, seed=seed,
                      packing=PackingParameters(**packing), name="small")


@pytest.fixture(scope="module")
def small():
    return generate(_small_spec(), dem=DemSettings())


def test_porosity_within_the_seed_scatter_of_the_settled_porosity(small):
    r = small.report
    assert r.porosity == pytest.approx(SETTLED_POROSITY_MEAN, abs=SETTLED_POROSITY_SDS * SETTLED_POROSITY_SD)
    # the reported porosity is 1 - V_solid / (pi R^2 H_sample), H_sample = max(z + r)
    s = small.state
    h = measure.sample_height(s.x, s.radius)
    assert r.sample_height == h
    assert r.porosity == pytest.approx(
        1 - (4 / 3 * np.pi * (s.radius**3).sum()) / (np.pi * 0.005**2 * h), rel=1e-12)


def test_counts_and_mass_fractions_honoured(small):
    r = small.report
    assert r.mass_fractions["coarse"] == pytest.approx(0.8, abs=0.01)
    assert sum(r.counts.values()) == small.state.n
    assert set(np.unique(small.state.radius)) == {1e-3, 0.5e-3}


def test_no_grain_outside_container(small):
    s = small.state
    bound = small.spec.packing.max_overlap_ratio
    lid = small.walls["lid"].point[2]
    assert measure.grains_outside(s.x, s.radius, 0.005, lid, overlap_ratio=bound) == 0
    assert small.report.max_overlap_ratio < bound


def test_same_seed_bit_identical_other_seed_differs(small):
    again = generate(_small_spec(), dem=DemSettings())
    np.testing.assert_array_equal(again.state.x, small.state.x)
    np.testing.assert_array_equal(again.state.radius, small.state.radius)
    other = generate(_small_spec(seed=4, max_steps=SHORT_MAX_STEPS, deposition_steps=SHORT_MAX_STEPS),
                     dem=DemSettings())
    assert other.state.n != small.state.n or not np.array_equal(other.state.x, small.state.x)


def test_sample_file_round_trip(small, tmp_path):
    path = save_specimen(small, tmp_path / "small.h5")
    back = load_specimen(path)
    for name in ("x", "v", "omega", "radius", "density", "friction", "fraction", "ids"):
        np.testing.assert_array_equal(getattr(back.state, name), getattr(small.state, name))
    assert back.spec == small.spec
    assert back.report == small.report
    assert back.walls["lid"].point == small.walls["lid"].point
    assert back.walls["lid"].active


def test_packing_from_grain_csv(small, tmp_path):
    """Bring-your-own grains: the CSV of a packed specimen settles again in place."""
    s = small.state
    p = write_grain_csv(tmp_path / "g.csv", s.x, s.radius, s.fraction)
    grains = read_grain_csv(p)
    again = generate(small.spec, grains=grains)
    assert again.state.n == s.n
    assert again.report.porosity == pytest.approx(small.report.porosity, abs=POROSITY_TOL)


def test_equilibrium_criterion(small):
    """Issue 3's criterion (the default measure): mean |sum f| / mean contact force
    below the tolerance, the largest overlap below its bound, at the run's step."""
    r = small.report
    assert r.converged, r.note
    assert small.spec.packing.unbalanced_force_measure == "mean"
    assert r.unbalanced_force_ratio < small.spec.packing.unbalanced_force_tol
    assert r.max_overlap_ratio < small.spec.packing.max_overlap_ratio
    assert r.final_timestep == small.dem.timestep


def test_equilibrium_criterion_by_fraction():
    """The stricter measure: the ratio within every fraction below the tolerance."""
    sp = generate(_small_spec(unbalanced_force_measure="by-fraction"), dem=DemSettings())
    r = sp.report
    assert r.converged, r.note
    tol = sp.spec.packing.unbalanced_force_tol
    assert max(r.unbalanced_force_ratio_by_fraction.values()) < tol
    assert r.unbalanced_force_ratio < tol
    assert r.max_overlap_ratio < sp.spec.packing.max_overlap_ratio


def _at_rest(specimen, steps):
    """Run ``steps`` at the run's step, no damping; (ratio, lid load / weight, max |v|)."""
    e = make_engine(specimen, local_damping=0.0)
    e.run(steps)
    weight = float(e.state.mass.sum()) * 9.81
    ratio = measure.equilibrium_ratio(e, specimen.spec.packing.unbalanced_force_measure)
    return ratio, e.wall_normal_force("lid") / weight, float(np.abs(e.state.v).max())


def test_reloaded_specimen_stays_at_rest(small, tmp_path):
    """The sample file keeps the contact histories: a new engine on the reloaded
    specimen, at the run's step and without damping, stays in equilibrium; the lid
    touches the settled surface without load."""
    back = load_specimen(save_specimen(small, tmp_path / "small.h5"))
    np.testing.assert_array_equal(back.contacts.pair_shear, small.contacts.pair_shear)
    ratio, lid_load, _ = _at_rest(back, small.spec.packing.final_steps)
    assert ratio < small.spec.packing.unbalanced_force_tol
    assert lid_load < LID_LOAD_TOL
    # without the histories every contact restarts without friction force: the sample moves
    back.contacts = None
    ratio_without, _, _ = _at_rest(back, small.spec.packing.final_steps)
    assert ratio_without > 10 * ratio


def test_target_denser_than_the_grading_packs_is_refused_without_the_servo():
    """lid_servo = false keeps the container height: a deposited skeleton taller than
    the container (target porosity 0.25 for grains that pack at ~0.41) is refused with
    a message naming the field."""
    with pytest.raises(SpecimenError, match=r"sample\.porosity = 0\.25.*lid_servo"):
        generate(SampleSpec(0.010, 0.010, Grading([Fraction.single(2e-3, 0.8, "coarse"),
                                                   Fraction.single(1e-3, 0.2, "fine")]),
                            porosity=0.25, seed=3,
                            packing=PackingParameters(lid_servo=False, max_steps=1000)))
