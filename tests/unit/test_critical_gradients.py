"""Critical gradients and stages from synthetic series with known answers (report/critical.py).

Each series is a sequence of gradient steps of ROWS rows; per step it sets the fine mass
lost, the tracked speeds and the porosity change, far from the thresholds either way, so
the expected step of each event is known exactly.
"""

import json

import numpy as np
import pytest

from erodem.report.critical import (
    BELOW_FIRST_STEP,
    NOT_REACHED,
    RESOLVED,
    StageThresholds,
    conclude,
    summarise_steps,
)
from erodem.report.figures import _markdown

TH = StageThresholds()
ROWS = 10
QUIET_SPEED = 1e-5  # m/s, 1/100 of the coarse threshold, 1/500 of the fine one
POROSITY = 0.30


def _series(gradients, migrating=(), skeleton=(), heave=(), coarse_moving=(), off_darcy=()):
    """Rows of steps at ``gradients``; fines migrate (loss 10 x fines_rise per step, speed 2 x
    fine_speed) in the steps ``migrating``, the coarse move (2 x coarse_speed) and the outlet
    leaves Darcy (1.5 x) in ``skeleton``, the porosity rises by 2 x heave_porosity over each
    step in ``heave`` (from the run's first row); ``coarse_moving`` and ``off_darcy``: only
    the coarse move, only the outlet leaves Darcy."""
    g, loss, fl, out, por, sc, sf = [], 0.0, [], [], [], [], []
    porosity = POROSITY
    for k, gi in enumerate(gradients):
        for _ in range(ROWS):
            g.append(float(gi))
            if k in migrating:
                loss += 10.0 * TH.fines_rise / ROWS
            fl.append(loss)
            out.append(1e-3 * gi * (1.5 if k in skeleton or k in off_darcy else 1.0))
            if k in heave:
                porosity += 2.0 * TH.heave_porosity / ROWS
            por.append(porosity)
            sc.append(2.0 * TH.coarse_speed if k in skeleton or k in coarse_moving else QUIET_SPEED)
            sf.append(2.0 * TH.fine_speed if k in migrating else QUIET_SPEED)
    return {"gradient": np.array(g), "mass_loss_fine_percent": np.array(fl),
            "outlet_velocity": np.array(out), "porosity_mean": np.array(por),
            "speed_C1": np.array(sc), "speed_F1": np.array(sf)}


RAMP = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]


def test_ramp_brackets_initiation_at_step_2_and_skeleton_at_step_4():
    c = conclude(_series(RAMP, migrating=range(1, 8), skeleton=range(3, 8)))
    assert (c.initiation.status, c.initiation.gradient) == (RESOLVED, 2.0)
    assert (c.initiation.last_without, c.initiation.first_with) == (1.0, 2.0)
    assert (c.skeleton_deformation.status, c.skeleton_deformation.gradient) == (RESOLVED, 4.0)
    assert (c.skeleton_deformation.last_without, c.skeleton_deformation.first_with) == (3.0, 4.0)
    assert c.initiation.describe() == "2 (bracket: 1 without, 2 with)"
    assert c.headline == ("initiation gradient 2 (bracket: 1 without, 2 with); "
                          "skeleton-deformation gradient 4 (bracket: 3 without, 4 with)")
    assert [s.stage for s in c.steps[:4]] == ["consolidation", "fine-particle loss", "fine-particle loss",
                                              "skeleton loosening"]
    assert summarise_steps(_series(RAMP, migrating=range(1, 8), skeleton=range(3, 8)))[1:] == (2.0, 4.0)


def test_heave_at_the_first_step_is_reported_as_such():
    c = conclude(_series([4.0], migrating=[0], skeleton=[0], heave=[0]))
    assert c.headline == "heave at the first step (i = 4); initiation not resolved"
    for crit in (c.initiation, c.skeleton_deformation):
        assert crit.status == BELOW_FIRST_STEP and crit.gradient is None and crit.first_with == 4.0
        assert crit.describe() == "not resolved: below the first step (already at i = 4)"
    # on a ramp too: the first step heaves, whatever the tracked grains show
    c = conclude(_series(RAMP[:3], heave=range(3)))
    assert c.headline.startswith("heave at the first step (i = 1)")
    assert c.steps[0].stage == "overall heave"


def test_skeleton_needs_both_coarse_motion_and_a_departure_from_darcy():
    """SPEC section 8: the skeleton deforms where the coarse grains move *and* the outlet
    velocity leaves the Darcy trend. Coarse grains rearranging at step 3 in a Darcy flow, or a
    flow that leaves the trend as fines migrate through a still skeleton (step 4), is not
    skeleton deformation; both together at step 5 are. On the two steps the trend is fitted
    on no departure can be told, and coarse motion alone counts there."""
    c = conclude(_series(RAMP, migrating=range(1, 8), coarse_moving=[2], off_darcy=[3],
                         skeleton=range(4, 8)))
    assert (c.skeleton_deformation.status, c.skeleton_deformation.gradient) == (RESOLVED, 5.0)
    assert (c.initiation.status, c.initiation.gradient) == (RESOLVED, 2.0)
    assert [s.stage for s in c.steps[:5]] == ["consolidation"] + ["fine-particle loss"] * 3 + [
        "skeleton loosening"]
    assert conclude(_series(RAMP, coarse_moving=range(2, 8))).skeleton_deformation.status == NOT_REACHED
    assert conclude(_series(RAMP, off_darcy=range(2, 8))).skeleton_deformation.status == NOT_REACHED
    assert conclude(_series(RAMP, coarse_moving=[1])).skeleton_deformation.status == RESOLVED


def test_fines_leaving_a_standing_skeleton_is_not_expansion():
    """A suffusing specimen: fines migrate and leave from step 2 on, the porosity of the
    regions rises by 2 x heave_porosity per step (their solid leaves), the skeleton's own
    porosity stays. The classifier reads the skeleton's (fine-particle loss, skeleton not
    reached); a series without that column falls back on the bulk porosity (heave)."""
    series = _series(RAMP, migrating=range(1, 8), heave=range(1, 8))
    series["skeleton_porosity_mean"] = np.full_like(series["porosity_mean"], POROSITY + 0.1)
    c = conclude(series)
    assert {s.stage for s in c.steps[1:]} == {"fine-particle loss"}
    assert c.skeleton_deformation.status == NOT_REACHED and c.initiation.gradient == 2.0
    # the skeleton expanding from step 6 on is seen on its own porosity
    series["skeleton_porosity_mean"][5 * ROWS:] += 2.0 * TH.heave_porosity
    c = conclude(series)
    assert c.skeleton_deformation.gradient == 6.0 and c.steps[5].stage == "overall heave"
    del series["skeleton_porosity_mean"]
    assert conclude(series).steps[1].stage == "overall heave"


def test_nothing_happens():
    c = conclude(_series(RAMP))
    for crit in (c.initiation, c.skeleton_deformation):
        assert crit.status == NOT_REACHED and crit.gradient is None and crit.last_without == 8.0
        assert crit.describe() == "not reached (up to i = 8)"
    assert {s.stage for s in c.steps} == {"consolidation"}


@pytest.mark.parametrize("skeleton, expected", [((0,), BELOW_FIRST_STEP), ((), NOT_REACHED)])
def test_single_gradient_run_resolves_neither(skeleton, expected):
    """One gradient: fines migrating at once are at or below it, never a number equal to the
    skeleton's; the skeleton is below it too or not reached."""
    c = conclude(_series([4.0], migrating=[0], skeleton=skeleton))
    assert c.initiation.status == BELOW_FIRST_STEP and c.initiation.gradient is None
    assert c.skeleton_deformation.status == expected and c.skeleton_deformation.gradient is None
    assert "one gradient, i = 4" in c.headline
    assert "initiation gradient not resolved: below the first step" in c.headline


def test_same_step_is_said_and_expansion_counts_as_skeleton_motion():
    c = conclude(_series(RAMP, migrating=range(2, 8), skeleton=range(2, 8)))
    assert c.initiation.gradient == c.skeleton_deformation.gradient == 3.0
    assert c.headline.endswith("both in the same step: the ramp does not separate them")
    # a bed that expands at step 5 with quiet tracked grains: the skeleton deformed there
    c = conclude(_series(RAMP, heave=range(4, 8)))
    assert c.skeleton_deformation.gradient == 5.0 and c.steps[4].stage == "overall heave"


def test_summary_fields_keep_the_old_keys_and_add_the_statuses():
    c = conclude(_series(RAMP, migrating=range(1, 8), skeleton=range(3, 8)))
    fields = json.loads(json.dumps(c.summary_fields()))  # JSON-serialisable
    assert fields["initiation_gradient"] == 2.0 and fields["skeleton_deformation_gradient"] == 4.0
    assert fields["initiation"] == {"status": "resolved", "gradient": 2.0, "last_without": 1.0,
                                    "first_with": 2.0, "text": "2 (bracket: 1 without, 2 with)"}
    assert fields["stages"][1] == {"gradient": 2.0, "stage": "fine-particle loss",
                                   "fine_loss_percent": pytest.approx(10.0 * TH.fines_rise)}
    heave = json.loads(json.dumps(conclude(_series([4.0], heave=[0])).summary_fields()))
    assert heave["initiation_gradient"] is None and heave["skeleton_deformation_gradient"] is None
    assert heave["conclusion"] == "heave at the first step (i = 4); initiation not resolved"


def test_report_markdown_reads_like_an_engineers(tmp_path):
    series = _series([4.0], migrating=[0], skeleton=[0], heave=[0])
    series.update(time=np.arange(ROWS) * 1e-3, mass_loss_percent=series["mass_loss_fine_percent"])
    md = _markdown(tmp_path, series, [])
    assert "- **initiation gradient**: not resolved: below the first step (already at i = 4)" in md
    assert "- conclusion: heave at the first step (i = 4); initiation not resolved" in md
