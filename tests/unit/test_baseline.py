"""A still run taken out of a run's outlet velocity (erodem.report.critical.subtract_baseline,
``erodem report --baseline``): the classifier reads the gradient's own flow.

Synthetic series of the experiment element's shape (docs/soil-element.md): a rest of 0.3 s,
then i = 0.1, 0.2, ... 0.1 s each, and a settling flow the rest left behind of
-0.58 mm/s - 1.71 mm/s exp(-t / 0.070 s) (the fit to the experiment's rest, READING.md),
under a Darcy flow k i with k = 4.2 mm/s. The classifier's offset line through the rest's
end and the first two steps cannot follow the drift; with the still run taken out it reads
k and an offset of zero.
"""

import numpy as np
import pytest

from erodem.report.critical import MEASURED_OUTLET, BaselineError, conclude, subtract_baseline

DT, REST, PERIOD = 1e-3, 0.3, 0.1
K = 4.2e-3  # m/s per unit gradient: the experiment element's (READING.md, the first step's superposition)


def _settling(t):
    return -0.58e-3 - 1.71e-3 * np.exp(-t / 0.070)


def _series(t, g, outlet):
    n = t.size
    s = {"time": t, "gradient": g, "outlet_velocity": outlet, "mass_loss_fine_percent": np.zeros(n),
         "skeleton_porosity_mean": np.full(n, 0.399)}
    for lab in ("C1", "C2", "F1", "F2"):
        s[f"speed_{lab}"] = np.full(n, 1e-5)
    return s


def _runs(end=0.8, still_end=0.8):
    t = np.round(np.arange(0, int(round(end / DT)) + 1) * DT, 9)
    g = np.where(t <= REST + 1e-12, 0.0, np.round(0.1 * np.ceil(np.round((t - REST) / PERIOD, 9)), 9))
    # the flow follows the gradient within the row (the water's response is ~1 ms)
    run = _series(t, g, _settling(t) + K * g)
    z = t <= still_end + 1e-12
    still = _series(t[z], 0.0 * t[z], _settling(t[z]))
    return run, still


def test_the_drifting_settling_flow_bends_the_offset_line_and_the_baseline_takes_it_out():
    run, still = _runs()
    raw = conclude(run)
    # the offset line through the rest's end (-0.58 - 0.023 mm/s) and the first two steps:
    # the settling has decayed further by then, so the slope is off by more than 1 %
    k_raw = (raw.steps[1].darcy_velocity - raw.steps[0].darcy_velocity) / 0.1
    assert abs(k_raw - K) > 0.01 * K
    clean = conclude(subtract_baseline(run, still))
    for step in clean.steps:
        assert step.outlet_velocity == pytest.approx(K * step.gradient, rel=1e-9)
        assert step.darcy_velocity == pytest.approx(K * step.gradient, rel=1e-6)
    assert clean.rest.outlet_velocity == pytest.approx(0.0, abs=1e-15)


def test_the_report_keeps_the_rows_the_baseline_covers_and_the_measured_flow():
    run, still = _runs(still_end=0.55)
    out = subtract_baseline(run, still)
    assert out["time"][-1] == pytest.approx(0.55)
    assert all(len(col) == out["time"].size for col in out.values())
    assert np.array_equal(out[MEASURED_OUTLET], run["outlet_velocity"][: out["time"].size])
    assert [st.gradient for st in conclude(out).steps] == [0.1, 0.2, 0.3]  # 0.3 only begun


def test_a_baseline_that_is_not_still_or_not_in_time_is_refused():
    run, still = _runs()
    moving = dict(still, gradient=np.where(still["time"] > 0.4, 0.1, 0.0))
    with pytest.raises(BaselineError, match=r"applies i = 0.1 at t = 0.401 s: a baseline holds i = 0"):
        subtract_baseline(run, moving)
    later = dict(still, time=still["time"] + 2.0)
    with pytest.raises(BaselineError, match="no time in common"):
        subtract_baseline(run, later)
