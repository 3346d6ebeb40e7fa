"""loading.gradient.rest: a hold at i = 0 before the first gradient step, in which a specimen
packed not at rest settles under water (docs/outputs.md, "A rest before the ramp").

The schedule gives 0 in the rest and the ramp after it; the classifier reads no stage and no
critical gradient in the rest, and measures the steps from its end. The synthetic rest is the
experiment element's first step as it ran without one (2026-12-24): fines settling at up to 14 mm/s
drag the water down (outlet -1 mm/s) and the skeleton's porosity moves by 0.002.
"""

import numpy as np
import pytest

from erodem.config.scenario import ScenarioError, parse_scenario_text
from erodem.report.critical import NOT_REACHED, RESOLVED, StageThresholds, conclude
from erodem.schedules import GradientSchedule
from erodem.simulation import DEFAULT_SCENARIO

TH = StageThresholds()
ROWS = 10
RAIN_SPEED = 14e-3  # m/s: the element's tracked fines at 0.03 s (13.6 mm/s, docs/soil-element.md)
RAIN_OUTLET = -1e-3  # m/s: the water they drag down
RAIN_POROSITY = 0.002  # the skeleton porosity's drift in the rest
PERMEABILITY = 0.01  # m/s per unit gradient: the synthetic bed's Darcy line


def test_the_schedule_holds_zero_then_runs_the_ramp_from_the_rests_end():
    g = GradientSchedule("steps", (0.1, 0.1, 0.1, 0.25))
    assert [g(t) for t in (0.0, 0.1, 0.2, 0.2499)] == [0.0] * 4
    assert [g(t) for t in (0.25, 0.3, 0.35, 0.45, 0.55)] == [0.1, 0.1, 0.2, 0.3, 0.4]
    assert g.step_index(0.0) < 0 and g.step_index(0.25) == 0 and g.step_index(0.55) == 3
    # t = rest + k period accumulated in floating point stays in step k
    t = 0.25
    for _ in range(3):
        t += 0.1
    assert g(t) == 0.4
    # no rest: the schedule as before
    assert GradientSchedule("steps", (0.1, 0.1, 0.1, 0.0))(0.0) == 0.1


def _with(loading: str) -> str:
    return DEFAULT_SCENARIO.split("[loading]")[0] + "[loading]\n" + loading + "\n[output]\n" + \
        DEFAULT_SCENARIO.split("[output]")[1]


def test_the_scenario_takes_a_rest_and_refuses_one_that_outlasts_the_run():
    sc = parse_scenario_text(_with('gradient = { kind = "steps", start = 0.1, step = 0.1, period = 0.1, '
                                   'rest = 0.1 }\nduration = 0.5'))
    assert sc.loading.gradient.rest == 0.1
    with pytest.raises(ScenarioError, match=r"rest = 0.5 s.*loading.duration = 0.5 s"):
        parse_scenario_text(_with('gradient = { kind = "steps", start = 0.1, step = 0.1, period = 0.1, '
                                  'rest = 0.5 }\nduration = 0.5'))
    with pytest.raises(ScenarioError, match="rest"):
        parse_scenario_text(_with('gradient = { kind = "steps", start = 0.1, step = 0.1, period = 0.1, '
                                  'rest = -0.1 }\nduration = 0.5'))


def _series(gradients, migrating_from=None, failing_from=None, rest_rows=ROWS):
    """A rest of ``rest_rows`` rows in which fines rain (RAIN_*), then steps at ``gradients``:
    Darcy flow, quiet fines until the step ``migrating_from`` (speed 2 x fine_speed), and the
    skeleton moving and leaving Darcy from ``failing_from`` (coarse 2 x coarse_speed, outlet
    1.5 x, porosity up 2 x expansion_porosity)."""
    rows = {k: [] for k in ("time", "gradient", "mass_loss_fine_percent", "outlet_velocity",
                            "skeleton_porosity_mean", "speed_C1", "speed_F1")}
    t, por = 0.0, 0.30

    def add(g, v, p, c, f):
        nonlocal t
        t += 1e-2
        for key, val in zip(rows, (t, g, 0.0, v, p, c, f)):
            rows[key].append(val)

    for r in range(rest_rows):
        add(0.0, RAIN_OUTLET, por + RAIN_POROSITY * r / (rest_rows - 1), 1e-5, RAIN_SPEED)
    por += RAIN_POROSITY
    for k, g in enumerate(gradients):
        fails = failing_from is not None and k >= failing_from
        for r in range(ROWS):
            add(g, RAIN_OUTLET + PERMEABILITY * g * (1.5 if fails else 1.0),
                por + (2 * TH.expansion_porosity * (r + 1) / ROWS if fails else 0.0),
                2 * TH.coarse_speed if fails else 1e-5,
                2 * TH.fine_speed if migrating_from is not None and k >= migrating_from else 1e-5)
        if fails:
            por += 2 * TH.expansion_porosity
    return {k: np.array(v) for k, v in rows.items()}


RAMP = [0.1, 0.2, 0.3, 0.4, 0.5]


def test_the_rain_in_the_rest_is_not_initiation_and_the_steps_are_read_from_its_end():
    c = conclude(_series(RAMP, migrating_from=2, failing_from=3))
    assert [st.gradient for st in c.steps] == RAMP  # the rest is not a step
    assert (c.initiation.status, c.initiation.gradient, c.initiation.last_without) == (RESOLVED, 0.3, 0.2)
    assert (c.skeleton_deformation.status, c.skeleton_deformation.gradient) == (RESOLVED, 0.4)
    # the porosity change is measured from the rest's end: the quiet steps read none of the rest's drift
    assert c.steps[0].porosity_change == pytest.approx(0.0, abs=1e-12)
    # the Darcy line: the settling's flow as its offset, the gradient's permeability as its slope
    assert c.steps[1].darcy_velocity == pytest.approx(RAIN_OUTLET + PERMEABILITY * 0.2)
    rest = c.rest
    assert rest.duration_s == pytest.approx(0.09)
    assert rest.outlet_velocity == RAIN_OUTLET and rest.end_fine_speed == RAIN_SPEED
    assert rest.porosity_change == pytest.approx(RAIN_POROSITY)
    fields = c.summary_fields()
    assert fields["rest"]["outlet_velocity"] == RAIN_OUTLET and len(fields["stages"]) == len(RAMP)


def test_the_darcy_line_through_the_rests_end_has_the_gradients_slope():
    """The experiment element's numbers: the settling's flow at i = 0, −1.9 mm/s, and its
    permeability, 4.2 mm/s per unit gradient (docs/soil-element.md)."""
    from erodem.report.critical import darcy_line_with_offset

    settling, k_element = -1.9e-3, 4.2e-3
    g = np.array([0.1, 0.2])
    v = settling + k_element * g
    k, a = darcy_line_with_offset(g, v, settling)
    assert k == pytest.approx(k_element) and a == pytest.approx(settling)
    # forced through the origin, the same two steps read a line of the wrong sign
    assert np.sum(g * v) / np.sum(g * g) < 0.0


def test_without_the_rest_the_same_rain_reads_as_initiation_below_the_first_step():
    """What the rest is for: the same rain held at the first gradient is that step's."""
    series = _series(RAMP, migrating_from=2, failing_from=3)
    series["gradient"] = np.where(series["gradient"] == 0.0, RAMP[0], series["gradient"])
    c = conclude(series)
    assert c.rest is None and c.initiation.first_with == RAMP[0] and c.initiation.status != RESOLVED


def test_a_series_that_is_all_rest_concludes_nothing():
    c = conclude(_series([]))
    assert c.steps == [] and c.initiation.status == NOT_REACHED and c.rest is not None
    assert "no gradient step" in c.headline


def test_the_not_at_rest_warning_names_the_rest_that_settles_it(caplog):
    from types import SimpleNamespace

    from erodem.simulation.build import warn_if_not_at_rest

    unrested = SimpleNamespace(report=SimpleNamespace(converged=False, unbalanced_force_ratio=7.9e-3,
                                                      max_overlap_ratio=9.5e-3, note="the fines' rain"))
    with caplog.at_level("WARNING", logger="erodem"):
        warn_if_not_at_rest(unrested)
        warn_if_not_at_rest(unrested, 0.2)
    without, with_rest = [r.getMessage() for r in caplog.records]
    assert "loading.gradient.rest" in without and "first gradient step reads the settling" in without
    assert "settles under water in the rest of 0.2 s at i = 0" in with_rest


def test_the_checkpoint_schedule_says_whether_the_rest_ends_at_one_of_its_firings():
    from erodem.schedules import TimeInterval

    every = TimeInterval(0.01, 2e-5)  # the experiment's checkpoints: every 500 exchanges
    assert every.fires_at(10_000) and every.fires_at(0) and not every.fires_at(10_001)
    assert not TimeInterval(0.03, 2e-5).fires_at(10_000)  # 0.2 s is no multiple of 0.03 s


def test_a_ramp_from_zero_reads_as_a_rest_of_one_period_then_the_steps():
    """docs/outputs.md: a "steps" ramp with start = 0 and no rest gives the same gradients as a
    rest of one period before the ramp from i = step, so its conclusion reads the first step as
    the rest (its leading rows at i = 0)."""
    from_zero = GradientSchedule("steps", (0.0, 0.1, 0.1, 0.0))
    rested = GradientSchedule("steps", (0.1, 0.1, 0.1, 0.1))
    times = np.round(np.arange(0, 600) * 1e-3, 9)
    assert [from_zero(t) for t in times] == pytest.approx([rested(t) for t in times], abs=1e-12)
    assert from_zero(0.05) == 0.0 and from_zero(0.15) == pytest.approx(0.1)
