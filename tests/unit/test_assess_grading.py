"""Grading curves: reading, conventions (log-linear D-values, mass spread) and errors."""

import math
from pathlib import Path

import numpy as np
import pytest

from erodem.assess import GradingCurve, GradingError, read_scenario_sample
from erodem.assess.grading import M_PER_MM, SINGLE_DIAMETER_SPREAD
from erodem.config.grading import Fraction

DATA = Path(__file__).resolve().parents[1] / "data" / "gradings"
MM = M_PER_MM

BINARY = [
    {"diameter": 7.5e-3, "mass_fraction": 0.8},
    {"diameter": 0.75e-3, "mass_fraction": 0.2},
]


def test_single_diameter_is_plus_minus_ten_percent_log_uniform():
    curve = GradingCurve.from_fractions(BINARY)
    assert SINGLE_DIAMETER_SPREAD == 0.10
    np.testing.assert_allclose(curve.size_m / MM, [0.675, 0.825, 6.75, 8.25], rtol=1e-12)
    np.testing.assert_allclose(curve.percent_passing, [0.0, 20.0, 20.0, 100.0], atol=1e-12)
    # log-uniform: the geometric mean of a range passes half of its mass
    assert curve.percent_finer(math.sqrt(6.75 * 8.25) * MM) == pytest.approx(60.0, abs=1e-12)
    assert curve.size_at(10.0) / MM == pytest.approx(math.sqrt(0.675 * 0.825), rel=1e-12)


def test_csv_in_any_order_equals_fraction_grading():
    from_csv = GradingCurve.from_csv(DATA / "binary_reference.csv")
    from_fr = GradingCurve.from_fractions(BINARY)
    np.testing.assert_allclose(from_csv.size_m, from_fr.size_m, rtol=1e-12)
    np.testing.assert_allclose(from_csv.percent_passing, from_fr.percent_passing, atol=1e-12)


def test_mass_fractions_are_weights():
    halves = GradingCurve.from_fractions(
        [{"diameter": 7.5e-3, "mass_fraction": 0.4}, {"diameter": 0.75e-3, "mass_fraction": 0.1}]
    )
    np.testing.assert_allclose(halves.percent_passing, [0.0, 20.0, 20.0, 100.0], atol=1e-12)


def test_log_linear_d_values_and_inverse():
    curve = GradingCurve.from_csv(DATA / "silty_sandy_gravel.csv")
    # between 0.6 mm (25 %) and 1.18 mm (33 %): D30 = 0.6 * (1.18/0.6)^(5/8)
    assert curve.size_at(30.0) / MM == pytest.approx(0.6 * (1.18 / 0.6) ** (5 / 8), rel=1e-12)
    sizes = np.geomspace(0.075, 37.5, 23) * MM
    np.testing.assert_allclose(curve.size_at(curve.percent_finer(sizes)), sizes, rtol=1e-10)


def test_flat_part_d_value_is_smallest_size():
    curve = GradingCurve.from_csv(DATA / "gap_graded.csv")
    assert curve.size_at(45.0) / MM == pytest.approx(0.6, rel=1e-12)
    assert curve.percent_finer(2.0 * MM) == pytest.approx(45.0, abs=1e-12)


def test_uniform_range_is_linear_in_size():
    curve = GradingCurve.from_fractions(
        [
            {"diameter_min": 1e-3, "diameter_max": 10e-3, "mass_fraction": 0.1,
             "distribution": "uniform"},
            {"diameter_min": 20e-3, "diameter_max": 40e-3, "mass_fraction": 0.9},
        ]
    )
    d_mm = np.array([1.0, 1.01, 1.5, 2.0, 5.0, 7.3, 9.99, 10.0])
    exact = 10.0 * (d_mm - 1.0) / 9.0
    np.testing.assert_allclose(curve.percent_finer(d_mm * MM), exact, atol=1e-3)


def test_components_accept_the_one_grading_type():
    """The scenario's own fractions (the packer's too) give the same curve as their keys."""
    comp = Fraction.range(1e-3, 2e-3, 1.0, "log-uniform")
    curve = GradingCurve.from_fractions([comp])
    assert curve.size_at(50.0) / MM == pytest.approx(math.sqrt(2.0), rel=1e-12)
    single = GradingCurve.from_fractions([Fraction.single(7.5e-3, 0.8), Fraction.single(0.75e-3, 0.2)])
    np.testing.assert_allclose(single.size_m, GradingCurve.from_fractions(BINARY).size_m, rtol=1e-15)


# ------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("name", "fragment"),
    [
        ("non_monotone.csv", "non-monotone curve: percent_passing falls from 45 % at 1.18 mm"),
        ("out_of_range.csv", "percent_passing = 104 is out of range"),
        ("nonpositive_size.csv", "size_mm = 0: sizes must be finite and > 0"),
        ("short_of_100.csv", "curve never reaches 100 % passing"),
    ],
)
def test_bad_sieve_tables_are_named(name, fragment):
    with pytest.raises(GradingError, match="line") as info:
        GradingCurve.from_csv(DATA / name)
    assert fragment in str(info.value)


def test_csv_errors_name_the_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("size_mm,percent_passing\n1.0,50\n2.0,abc\n")
    with pytest.raises(GradingError, match=r"line 3: percent_passing = 'abc' is not a number"):
        GradingCurve.from_csv(bad)
    bad.write_text("diameter,passing\n1,0\n2,100\n")
    with pytest.raises(GradingError, match="lacks column"):
        GradingCurve.from_csv(bad)
    bad.write_text("size_mm,percent_passing\n1.0,10\n1.0,20\n2.0,100\n")
    with pytest.raises(GradingError, match="appears twice"):
        GradingCurve.from_csv(bad)


@pytest.mark.parametrize(
    ("component", "fragment"),
    [
        ({"diameter": -1e-3, "mass_fraction": 1.0}, "grading[0].diameter = -0.001: Input should be greater than 0 m"),
        ({"diameter_min": 2e-3, "diameter_max": 1e-3, "mass_fraction": 1.0},
         "grading[0]: diameter_min = 0.002 m must be < diameter_max = 0.001 m"),
        ({"diameter": 1e-3, "mass_fraction": 0.0}, "grading[0].mass_fraction = 0.0: Input should be greater than 0; allowed range is (0, 1]"),
        ({"diameter": 1e-3}, "grading[0].mass_fraction: required key is missing"),
        ({"diameter_min": 1e-3, "mass_fraction": 1.0}, "a range needs both diameter_min and diameter_max"),
        ({"diameter": 1e-3, "diameter_min": 1e-3, "mass_fraction": 1.0}, "not both"),
        ({"diameter": 1e-3, "mass_fraction": 1.0, "distribution": "normal"},
         "grading[0].distribution = 'normal': Input should be 'log-uniform' or 'uniform'"),
        ({"diameter": 1e-3, "mass_fraction": 1.0, "size": 2}, "grading[0].size = 2: unknown key"),
    ],
)
def test_bad_fraction_gradings_are_named(component, fragment):
    with pytest.raises(GradingError) as info:
        GradingCurve.from_fractions([component])
    assert fragment in str(info.value)


def test_percent_below_the_curve_is_an_error():
    curve = GradingCurve.from_csv(DATA / "silty_sandy_gravel.csv")
    with pytest.raises(GradingError, match="D10 is outside the curve"):
        curve.size_at(10.0)
    with pytest.raises(GradingError, match="unknown"):
        curve.percent_finer(0.05 * MM)


# ----------------------------------------------------------------- scenario
SCENARIO = """
name = "prototype"
seed = 7
[sample]
container = { diameter = 0.04, height = 0.08 }
density = 2650.0
porosity = 0.3
grading = [
  { diameter = 7.5e-3, mass_fraction = 0.8 },
  { diameter_min = 0.675e-3, diameter_max = 0.825e-3, mass_fraction = 0.2, distribution = "log-uniform" },
]
[loading]
gradient = { kind = "steps", start = 1.0, step = 1.0, period = 0.1 }
duration = 0.8
"""


def test_scenario_sample(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(SCENARIO)
    sample = read_scenario_sample(path)
    assert sample.porosity == 0.3
    assert sample.specific_gravity == pytest.approx(2.65, rel=1e-12)
    np.testing.assert_allclose(sample.curve.percent_passing, [0.0, 20.0, 20.0, 100.0], atol=1e-12)


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("[container]\nx = 1\n", "sample: required key is missing"),
        ("[container]\nx = 1\n", "container = {'x': 1}: unknown key"),
        ("[sample]\nporosity = 0.3\n", "sample.grading: required by `erodem assess`"),
        ("[sample]\ngrading = [{ diameter = 1e-3, mass_fraction = 1.0 }]\ndensity = 900.0\n",
         "sample.density = 900: must exceed the water density"),
        # the one schema: a key assess does not read is still checked
        ("[sample]\ngrading = [{ diameter = 1e-3, mass_fraction = 1.0 }]\n[dem]\nfriction = -1.0\n",
         "dem.friction = -1.0: Input should be greater than or equal to 0"),
        ("[sample]\ngrading = [{ diameter = 1e-3, mass_fraction = 1.0 }]\nporosity = 1.5\n",
         "sample.porosity = 1.5"),
        ("[sample]\ngrading = [{ diameter = 'big', mass_fraction = 1.0 }]\n",
         "sample.grading[0].diameter = 'big': Input should be a valid number"),
        ("[sample\n", "not valid TOML"),
    ],
)
def test_bad_scenarios_are_named(tmp_path, text, fragment):
    path = tmp_path / "case.toml"
    path.write_text(text)
    with pytest.raises(GradingError) as info:
        read_scenario_sample(path)
    assert fragment in str(info.value)
