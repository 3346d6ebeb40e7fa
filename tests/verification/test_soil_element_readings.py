"""The soil-element study's readings (issue 23; benchmarks/soil_element.py, docs/soil-element.md).

The runs keep the columns the classifier reads in tests/data/soil-element/ (``--extract``);
these tests hold the readings of the study's "Reading" against today's classifier, as
test_seed_reproduction_readings.py does for the tube.
"""

from pathlib import Path

import numpy as np
import pytest

from erodem.io.outputs import read_series
from erodem.report.critical import BELOW_FIRST_STEP, RESOLVED, StageThresholds, conclude

DATA = Path(__file__).resolve().parents[1] / "data"
#: Terzaghi's gradient (G_s - 1)(1 - n) of the periodic-1x specimen (n = 0.3337, G_s = 2.65)
TERZAGHI_PERIODIC_1X = 1.65 * (1.0 - 0.3337)


def _conclusion(path):
    return conclude({k: np.asarray(v, float) for k, v in read_series(path).items()})


def test_the_periodic_cell_heaves_one_step_above_its_terzaghi_gradient_the_tube_at_four():
    """(a): the same settled soil heaves at 2 (bracket 1-2) in a cell of the tube's
    cross-section, around its Terzaghi gradient 1.10; in the Ø 20 mm tube at 4 (3-4)."""
    cell = _conclusion(DATA / "soil-element" / "periodic-1x.csv").skeleton_deformation
    tube = _conclusion(DATA / "seed-reproduction" / "settled-pgf.csv").skeleton_deformation
    assert (cell.status, cell.gradient, cell.last_without, cell.first_with) == (RESOLVED, 2.0, 1.0, 2.0)
    assert (tube.status, tube.gradient) == (RESOLVED, 4.0)
    assert cell.last_without < TERZAGHI_PERIODIC_1X < cell.first_with
    assert tube.last_without > 2.5 * TERZAGHI_PERIODIC_1X


#: Terzaghi's gradient of the periodic-2x specimen (n = 0.3601)
TERZAGHI_PERIODIC_2X = 1.65 * (1.0 - 0.3601)


def test_the_two_periodic_widths_agree_within_one_ramp_step():
    """The element-size check of (a): the cell twice as wide (35.45 mm, 4.7 coarse diameters)
    heaves in the same step as the cell of the tube's cross-section, the first step above
    its own Terzaghi gradient; the seed's ramp steps by 1."""
    narrow = _conclusion(DATA / "soil-element" / "periodic-1x.csv").skeleton_deformation
    wide = _conclusion(DATA / "soil-element" / "periodic-2x.csv").skeleton_deformation
    assert (wide.status, wide.gradient, wide.last_without, wide.first_with) == (RESOLVED, 2.0, 1.0, 2.0)
    assert abs(wide.gradient - narrow.gradient) <= 1.0
    assert wide.last_without < TERZAGHI_PERIODIC_2X < wide.first_with


@pytest.mark.parametrize("cell", ["periodic-1x", "periodic-2x"])
def test_the_periodic_cells_fines_move_at_the_first_step_and_none_is_lost_before_the_heave(cell):
    c = _conclusion(DATA / "soil-element" / f"{cell}.csv")
    assert c.initiation.status == BELOW_FIRST_STEP
    s = read_series(DATA / "soil-element" / f"{cell}.csv")
    t, loss = np.asarray(s["time"]), np.asarray(s["mass_loss_fine_percent"], float)
    assert np.all(loss[t <= 0.2 + 1e-9] == 0.0)


def _at_end(name):
    s = {k: np.asarray(v, float) for k, v in read_series(DATA / "soil-element" / f"{name}.csv").items()}
    return {k: (v[0], v[-1]) for k, v in s.items()}


def test_ten_times_the_gradient_is_not_ten_times_faster():
    """(c), the seed's own check of its 10x assumption: at i = 4 for 0.05 s the test model
    loses 10.9 % of its fines and loosens by 0.016; at i = 0.4 for 0.5 s (the same i x t) it
    loses 0.027 % and does not loosen. Scaled time does not map one run onto the other."""
    fast, slow = _at_end("seed-i4"), _at_end("seed-i0.4")
    assert fast["time"][1] == 0.05 and slow["time"][1] == 0.5
    assert fast["mass_loss_fine_percent"][1] > 100.0 * slow["mass_loss_fine_percent"][1]
    assert fast["porosity_mean"][1] - fast["porosity_mean"][0] > 0.01
    assert abs(slow["porosity_mean"][1] - slow["porosity_mean"][0]) < 0.002
    # the seepage velocities end more than 10 x apart: the larger gradient opened the soil
    assert fast["outlet_velocity"][1] > 12.0 * slow["outlet_velocity"][1]


def test_the_experiments_first_step_without_a_rest_reads_its_settling_not_seepage():
    """(b), the experiment element's first run (no rest, 2026-12-24; its first step, i = 0.1
    for 0.1 s): the packing's unfinished settling, not the gradient, sets the flow. Fines
    falling through the skeleton hand their submerged weight to the water (the fines that
    touch nothing alone: an equivalent gradient of 0.108 at 0.05 s, 0.090 at 0.1 s), so the
    water flows down through the whole step while the skeleton stands still. The Darcy line
    through it points the wrong way: why the run starts again with a rest at i = 0
    (docs/outputs.md, "A rest before the ramp")."""
    s = {k: np.asarray(v, float) for k, v in read_series(DATA / "soil-element" / "experiment-norest.csv").items()}
    assert np.all(s["gradient"] == 0.1) and s["time"][-1] == pytest.approx(0.1)
    flowing = s["time"] >= 0.002
    assert np.all(s["outlet_velocity"][flowing] < 0.0) and s["outlet_velocity"].min() < -1e-3
    c = conclude(s)
    th = StageThresholds()
    (step,) = c.steps
    assert step.darcy_velocity < 0.0  # a trend through this step could never be departed from
    assert step.mean_coarse_speed < 0.1 * th.coarse_speed  # the skeleton stands
    assert step.mean_fine_speed > 0.5 * th.fine_speed  # the fines rain: 4.2 mm/s
    assert np.all(s["mass_loss_fine_percent"] == 0.0)
    assert abs(s["skeleton_porosity_mean"][-1] - s["skeleton_porosity_mean"][0]) < 1e-3


#: Terzaghi's gradients of the two tubes' settled specimens: the seed study's Ø 20 mm tube
#: (n = 0.495) and the settled prototype's Ø 40 mm tube (n = 0.383); G_s = 2.65
TERZAGHI_TUBE_20 = 1.65 * (1.0 - 0.495)
TERZAGHI_TUBE_40 = 1.65 * (1.0 - 0.383)


def test_the_walls_hold_on_the_skeleton_shrinks_with_the_tubes_width():
    """Item 2, the settled prototype (Ø 40 x 80 mm, 5.33 coarse diameters wide): its skeleton
    deforms at 3 (bracket 2-3), between the Ø 20 mm tube's 4 (2.67 coarse diameters) and the
    periodic cell's 2 (no wall). What the wall adds above each specimen's own Terzaghi
    gradient, i - i_T, fits one hold going as 1 / D (a wall's share of a plug's resistance
    goes with its perimeter over its area, 4 / D): the two brackets of (i - i_T) x D overlap."""
    cell = _conclusion(DATA / "soil-element" / "periodic-1x.csv").skeleton_deformation
    wide = _conclusion(DATA / "soil-element" / "prototype-settled.csv").skeleton_deformation
    narrow = _conclusion(DATA / "seed-reproduction" / "settled-pgf.csv").skeleton_deformation
    assert (wide.status, wide.gradient, wide.last_without, wide.first_with) == (RESOLVED, 3.0, 2.0, 3.0)
    assert cell.first_with < wide.first_with < narrow.first_with
    assert wide.last_without > TERZAGHI_TUBE_40  # the wall holds it above its Terzaghi gradient
    held_narrow = ((narrow.last_without - TERZAGHI_TUBE_20) * 0.020, (narrow.first_with - TERZAGHI_TUBE_20) * 0.020)
    held_wide = ((wide.last_without - TERZAGHI_TUBE_40) * 0.040, (wide.first_with - TERZAGHI_TUBE_40) * 0.040)
    assert max(held_narrow[0], held_wide[0]) < min(held_narrow[1], held_wide[1])


def test_the_settled_prototype_loses_no_fines_before_it_heaves_and_leaves_darcys_line():
    """Item 2: through i = 2 nothing deforms and no fines leave; in i = 3 the outlet velocity
    ends 39 % above the Darcy line of the first two steps (49.9 against 35.8 mm/s) while the
    bottom region loosens and the top densifies: the bottom-up heave of the periodic cells."""
    c = _conclusion(DATA / "soil-element" / "prototype-settled.csv")
    assert c.initiation.status == BELOW_FIRST_STEP
    by_gradient = {st.gradient: st for st in c.steps}
    assert by_gradient[3.0].outlet_velocity > 1.3 * by_gradient[3.0].darcy_velocity
    assert all(abs(by_gradient[i].outlet_velocity / by_gradient[i].darcy_velocity - 1.0) < 0.2 for i in (1.0, 2.0))
    s = read_series(DATA / "soil-element" / "prototype-settled.csv")
    t, loss = np.asarray(s["time"]), np.asarray(s["mass_loss_fine_percent"], float)
    assert np.all(loss[t <= 0.3 + 1e-9] == 0.0)
    bottom = np.asarray(s["porosity_region_3"], float)
    top = np.asarray(s["porosity_region_1"], float)
    in_3 = (t > 0.2 + 1e-9) & (t <= 0.3 + 1e-9)
    assert bottom[in_3][-1] - bottom[in_3][0] > 0.01 and top[in_3][-1] < top[in_3][0]


#: the experiment element's porosity after packing (layered; summary.json's stress_partition)
EXPERIMENT_POROSITY = 0.2486
#: Terzaghi's gradient of the experiment's element (G_s = 2.65)
TERZAGHI_EXPERIMENT = 1.65 * (1.0 - EXPERIMENT_POROSITY)
#: the grains' and the water's densities [kg/m³] and gravity [m/s²] of the study's scenarios
SOLID_DENSITY, WATER_DENSITY, GRAVITY = 2650.0, 1000.0, 9.81
#: how close the lifting element's acceleration comes to a rigid plug's [-] (measured: -12 %)
PLUG_ACCELERATION_RTOL = 0.15


def test_the_experiment_at_ten_times_its_ramp_lifts_off_whole_at_its_first_step_above_terzaghi():
    """(c) on the experiment's specimen (``experiment-x10``: i = 1, 2, ... 0.1 s each after the
    0.3 s rest): at i = 1, below the element's Terzaghi gradient 1.24, the outlet surges and
    then falls as the fines move up and clog the top, nothing else moving; at i = 2 the whole
    element lifts off: the six tracked coarse grains, spread through its height, move as one,
    faster and faster, the bottom region opens behind them while the top closes, and no fine
    leaves. A heave's gradient is the soil's buoyant weight against the seepage force, so the
    x 10 ramp reads 1-2 whatever its hold."""
    s = {k: np.asarray(v, float) for k, v in read_series(DATA / "soil-element" / "experiment-x10.csv").items()}
    sk = conclude(s).skeleton_deformation
    assert (sk.status, sk.gradient, sk.last_without, sk.first_with) == (RESOLVED, 2.0, 1.0, 2.0)
    assert sk.last_without < TERZAGHI_EXPERIMENT < sk.first_with
    t = s["time"]
    at_1 = (s["gradient"] == 1.0) & (t > 0.305)
    out_1 = s["outlet_velocity"][at_1]
    assert out_1.max() > 1.5 * out_1[-1] > 0.0  # the clogging: 5.5 then 3.1 mm/s
    coarse = np.vstack([s[f"speed_C{k}"] for k in range(1, 7)])
    at_2 = s["gradient"] == 2.0
    assert np.all(coarse[:, at_1][:, -1] < 1e-3)  # i = 1: the skeleton stands
    late = coarse[:, at_2][:, -1]
    assert late.min() > 0.1 and late.max() < 1.2 * late.min()  # i = 2: one body, ~0.2 m/s
    speed = coarse[:, at_2].mean(axis=0)
    assert np.all(np.diff(speed[speed > 1e-2]) > -1e-3)  # it only gathers speed
    # at the acceleration of a rigid plug under the net seepage force, g (i - i_T) rho_w / rho_sat
    # (3.33 m/s²): measured 2.93, 12 % less (the plug sheds grains at its base and loosens)
    rho_sat = (1.0 - EXPERIMENT_POROSITY) * SOLID_DENSITY + EXPERIMENT_POROSITY * WATER_DENSITY
    plug = GRAVITY * (2.0 - TERZAGHI_EXPERIMENT) * WATER_DENSITY / rho_sat
    assert np.polyfit(t[at_2], speed, 1)[0] == pytest.approx(plug, rel=PLUG_ACCELERATION_RTOL)
    bottom, top = s["porosity_region_3"][at_2], s["porosity_region_1"][at_2]
    assert bottom[-1] - bottom[0] > 0.2 and top[-1] < top[0]
    assert np.all(s["mass_loss_fine_percent"] == 0.0)


FINE_BANDS = ("0.5-0.6mm", "0.6-0.7mm", "0.7-0.8mm", "0.8-0.9mm", "0.9-1.0mm")
#: the gradient at which a free fine of each band floats in the element (its drag and pressure
#: gradient force against its buoyant weight, erodem.coupling.flotation on the element's
#: specimen: the band headings of docs/soil-element.md's fines table)
BAND_FLOTATION = (0.48, 0.60, 0.72, 0.83, 0.92)


def _band_velocities():
    """(run, t [s]) -> (gradient, the bands' mean vertical velocities [mm/s], smallest first),
    from the experiment's snapshots (benchmarks/soil_element.py, ``record_fines_velocity``)."""
    import csv

    with open(DATA / "soil-element" / "experiment-fines-velocity.csv", newline="") as fh:
        return {(r["run"], float(r["time_s"])): (float(r["gradient"]), [float(r[f"vz_mm_s_{b}"]) for b in FINE_BANDS])
                for r in csv.DictReader(fh)}


def test_the_experiments_fines_turn_in_order_of_size_as_the_free_fines_balance_says():
    """(b), (d): per unit volume the drag on a fine goes as 1/d², so a gradient lifts the small
    fines first. Without it (the still run) the smallest settle fastest; at i = 0.2 they still
    do; by the end of i = 0.4 they settle slower than the largest, and through i = 0.5 the five
    bands stand in order of size, the smallest slowest. No band rises on average yet: the
    smallest floats at 0.48 on its own, and the packing's settling is still under it."""
    v = _band_velocities()
    still = v[("experiment-still", 0.4)][1]
    assert all(a < b for a, b in zip(still, still[1:]))  # i = 0: the smallest sink fastest
    grad, end_02 = v[("experiment", 0.5)]
    assert grad == 0.2 and end_02[0] < end_02[-1]
    grad, end_04 = v[("experiment", 0.7)]
    assert grad == 0.4 and end_04[0] > end_04[-1]
    for t in (0.75, 0.8):
        grad, bands = v[("experiment", t)]
        assert grad == 0.5
        assert all(a > b for a, b in zip(bands, bands[1:])), (t, bands)
        assert max(bands) < 0.0
    # i = 0.6 (0.85 s, mid-step), still in order of size: the band whose flotation gradient the
    # ramp passed a step ago (0.48) rises; the two it reaches only two steps on (0.83, 0.92)
    # sink; the bands in between (0.60, 0.72) are at their turn (+0.13 and -0.006 mm/s)
    grad, bands = v[("experiment", 0.85)]
    assert grad == 0.6 and all(a > b for a, b in zip(bands, bands[1:])), bands
    assert BAND_FLOTATION[0] < grad - 0.1 and bands[0] > 0.0
    assert min(BAND_FLOTATION[3:]) > grad + 0.2 and max(bands[3:]) < 0.0
