"""The embedded quick default of ``erodem run`` shows suffusion (issue 14 item 5).

The whole default run (packing included, about a minute on 2 cores): fines mobilised and lost
at a lower gradient than the one at which the skeleton goes, two distinct resolved gradients
in summary.json, and the skeleton's gradient bracketing Terzaghi's heave gradient of the
stress-free specimen, (G_s - 1)(1 - n).
"""

import json

import numpy as np
import pytest

from erodem.config.scenario import parse_scenario_text
from erodem.io.outputs import read_series
from erodem.simulation import DEFAULT_SCENARIO, Simulation
from erodem.units import QUARTZ_DENSITY_KG_M3, WATER_DENSITY_KG_M3

#: issue 4's heave tolerance: Terzaghi's gradient within 10 % of the skeleton's bracket
HEAVE_TOL = 0.10


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("quick")
    sim = Simulation(parse_scenario_text(DEFAULT_SCENARIO), run_dir, scenario_text=DEFAULT_SCENARIO)
    sim.run(progress=False)
    return sim, run_dir, json.loads((run_dir / "summary.json").read_text())


def test_two_distinct_resolved_gradients(quick_run):
    _, _, summary = quick_run
    ini, ske = summary["initiation"], summary["skeleton_deformation"]
    assert summary["status"] == "completed"
    assert ini["status"] == "resolved" and ske["status"] == "resolved", summary["conclusion"]
    assert summary["initiation_gradient"] < summary["skeleton_deformation_gradient"]


def test_fines_are_lost_before_the_skeleton_goes(quick_run):
    _, run_dir, summary = quick_run
    s = read_series(run_dir / "timeseries.csv")
    before = np.asarray(s["gradient"]) < summary["skeleton_deformation_gradient"]
    assert np.max(np.asarray(s["mass_loss_fine_percent"])[before]) > 1.0  # % of the fines
    assert np.max(np.asarray(s["mass_loss_coarse_percent"])[before]) == 0.0
    assert summary["eroded_by_fraction"]  # booked by fraction


def test_the_skeleton_goes_at_terzaghis_gradient(quick_run):
    """The specimen is stress-free (settled), so its skeleton heaves at (G_s - 1)(1 - n)."""
    from erodem.specimen.io import load_specimen

    _, run_dir, summary = quick_run
    n = load_specimen(run_dir / "specimen.h5").report.porosity
    i_c = (QUARTZ_DENSITY_KG_M3 / WATER_DENSITY_KG_M3 - 1.0) * (1.0 - n)
    ske = summary["skeleton_deformation"]
    assert (1.0 - HEAVE_TOL) * ske["last_without"] <= i_c <= (1.0 + HEAVE_TOL) * ske["first_with"]



def test_the_summary_says_where_the_free_fines_float(quick_run):
    """summary.json ``stress_partition.free_fines``: where the specimen's fines touching nothing
    float, as ``erodem assess`` gives it (the 0.5 mm fines at i ~ 0.1, below the run's
    initiation at 0.3: the loose fines rise before the fines as a whole migrate)."""
    from types import SimpleNamespace

    from erodem.coupling.flotation import specimen_free_fines
    from erodem.specimen.io import load_specimen

    _, run_dir, summary = quick_run
    sp = summary["stress_partition"]
    stress = SimpleNamespace(fines=sp["fines"], porosity=sp["porosity"], specific_gravity=sp["specific_gravity"])
    expected = specimen_free_fines(load_specimen(run_dir / "specimen.h5"), stress)
    assert sp["free_fines"] == expected  # the same inputs, through JSON exactly
    assert 0.0 < sp["free_fines"]["free_fine_gradient_smallest"] < summary["initiation_gradient"]


def test_the_report_gives_the_packed_specimens_own_gradients(quick_run):
    """report.md: the specimen as packed (its measured n and Terzaghi's gradient, which the
    grading assessment's target porosity does not give, and where its free fines float)."""
    from erodem.report.figures import write_report

    _, run_dir, summary = quick_run
    sp = summary["stress_partition"]
    report = write_report(run_dir).read_text()  # what erodem run writes at its end
    section = report.split("## The specimen as packed")[1].split("## ")[0]
    assert f"n = {sp['porosity']:.4f}" in section
    assert f"= {sp['terzaghi_gradient']:#.3g} (" in section
    assert f"floats at i = {sp['free_fines']['free_fine_gradient_smallest']:#.3g} (0.5 mm;" in section
