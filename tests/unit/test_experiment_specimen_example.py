"""The experiment's element shipped in examples/ (issue 23: "put the experiment's specimen in
examples/"): examples/experiment-element-packed.toml runs it with no packing. Checked from the
grains themselves, not from the report the packer wrote: the grading as ranges, 4:1 by mass,
the porosity within the experiment's 0.23 ± 0.02 (issue 22's target), and that it is the very
file the soil-element study runs (so the two cannot drift apart)."""

import filecmp
from pathlib import Path

import numpy as np
import pytest

from erodem.config.scenario import load_scenario
from erodem.specimen.io import load_specimen

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "experiment-element.specimen.h5"
STUDY = ROOT / "benchmarks" / "soil_element" / "state" / "specimens" / "experiment" / "specimen.h5"
CELL_M = 0.030  # the element's periodic width and depth (examples/experiment-element.toml)
EXPERIMENT_POROSITY, POROSITY_TOLERANCE = 0.23, 0.02


@pytest.fixture(scope="module")
def element():
    return load_specimen(EXAMPLE)


def test_the_example_is_the_studys_specimen():
    if STUDY.exists():  # the study keeps it until its runs have finished
        assert filecmp.cmp(EXAMPLE, STUDY, shallow=False)
    sc = load_scenario(ROOT / "examples" / "experiment-element-packed.toml")
    assert sc.sample.resolved_file(EXAMPLE.parent) == EXAMPLE


def test_the_element_has_the_experiments_grading_and_porosity(element):
    st = element.state
    d, frac = 2.0 * st.radius, st.fraction
    volume = 4.0 / 3.0 * np.pi * st.radius ** 3
    coarse, fine = frac == 0, frac == 1
    assert (coarse.sum(), fine.sum()) == (212, 53_463)
    # 5-10 mm and 0.5-1.0 mm as ranges (to the growth's last 0.05 %)
    assert 5e-3 * 0.9995 <= d[coarse].min() and d[coarse].max() <= 10e-3
    assert 0.5e-3 * 0.9995 <= d[fine].min() and d[fine].max() <= 1.0e-3
    assert volume[fine].sum() / volume.sum() == pytest.approx(0.2, abs=0.002)  # 4:1 by mass
    n = 1.0 - volume.sum() / (CELL_M * CELL_M * element.report.sample_height)
    assert abs(n - EXPERIMENT_POROSITY) <= POROSITY_TOLERANCE
    assert n == pytest.approx(element.report.porosity, abs=1e-12)
    assert element.report.converged is False  # it says so: the run's rest settles it
