"""Specimen inputs: grading sampling, validation messages, estimate/refusal, CSV and
scenario parsing (no DEM cycling here)."""

import math

import numpy as np
import pytest

from erodem.specimen import (
    Fraction,
    Grading,
    PackingParameters,
    SampleSpec,
    SpecimenError,
    check_resources,
    estimate,
)
from erodem.specimen.benchmark import reference_grading, test_model_spec
from erodem.specimen.cli import load_scenario
from erodem.specimen.grading import grading_from_grains
from erodem.specimen.io import read_grain_csv, write_grain_csv
from erodem.specimen.placement import place

#: issue 3: mass fractions of the binary soil within 1 % (absolute share)
MASS_FRACTION_TOL = 0.01


def _spec(**kw):
    args = dict(container_diameter=0.02, container_height=0.04, grading=reference_grading(),
                porosity=0.35, seed=1)
    args.update(kw)
    return SampleSpec(**args)


# ------------------------------------------------------------------ grading
def test_binary_soil_mass_fractions_within_one_percent():
    spec = test_model_spec()
    d, frac = spec.grading.draw(spec.solid_volume, np.random.default_rng(0))
    vol = d**3
    coarse = vol[frac == 0].sum() / vol.sum()
    assert coarse == pytest.approx(0.8, abs=MASS_FRACTION_TOL)
    assert set(np.unique(d)) == {7.5e-3, 0.75e-3}
    # counts are the rounded expected counts
    np.testing.assert_array_equal(np.bincount(frac), np.round(spec.grading.expected_counts(spec.solid_volume)))


@pytest.mark.parametrize("distribution", ["uniform", "log-uniform"])
def test_range_fraction_respects_bounds_and_mass_distribution(distribution):
    """Sizes stay in [d_min, d_max]; the mass is spread uniformly in d (or log d), so half
    the mass lies below the mid-point (resp. the geometric mean)."""
    f = Fraction.range(0.5e-3, 2.0e-3, 1.0, distribution)
    d = f.sample_diameters(200_000, np.random.default_rng(3))
    assert d.min() >= 0.5e-3 and d.max() <= 2.0e-3
    mid = 1.25e-3 if distribution == "uniform" else 1.0e-3
    below = (d[d < mid] ** 3).sum() / (d**3).sum()
    assert below == pytest.approx(0.5, abs=0.01)
    # analytic mean volume
    assert (math.pi / 6 * d**3).mean() == pytest.approx(f.mean_volume(), rel=0.01)


def test_range_grading_volume_filled_closely():
    g = Grading([Fraction.range(1e-3, 2e-3, 0.6, "uniform"), Fraction.single(0.5e-3, 0.4)])
    volume = 2e-6
    d, frac = g.draw(volume, np.random.default_rng(5))
    vol = math.pi / 6 * d**3
    assert vol.sum() == pytest.approx(volume, rel=0.01)
    assert vol[frac == 0].sum() / vol.sum() == pytest.approx(0.6, abs=MASS_FRACTION_TOL)


def test_grading_from_grains():
    r = np.array([1e-3, 1e-3, 0.5e-3, 0.4e-3])
    g = grading_from_grains(r, np.array([0, 0, 1, 1]))
    assert [f.d_min for f in g.fractions] == [2e-3, 0.8e-3]
    assert g.fractions[0].is_single and not g.fractions[1].is_single
    assert sum(f.mass_fraction for f in g.fractions) == pytest.approx(1.0, abs=1e-15)


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize("kw, words", [
    (dict(porosity=1.2), ["sample.porosity", "1.2", "(0, 1)"]),
    (dict(porosity=0.0), ["sample.porosity", "(0, 1)"]),
    (dict(container_diameter=-0.01), ["sample.container.diameter", "-0.01", "greater than 0 m"]),
    (dict(density=0.0), ["sample.density", "greater than 0 kg m-3"]),
    (dict(seed=-1), ["seed = -1", "greater than or equal to 0"]),
    (dict(grading=Grading([Fraction.single(-1e-3, 1.0)])), ["sample.grading[0].diameter", "greater than 0"]),
    (dict(grading=Grading([Fraction.range(2e-3, 1e-3, 1.0)])), ["diameter_max", "diameter_min"]),
    (dict(grading=Grading([Fraction.single(1e-3, 0.5), Fraction.single(2e-3, 0.4)])),
     ["sample.grading", "sum to 0.9", "sum to 1"]),
    (dict(grading=Grading([Fraction.single(0.03, 1.0)])),
     ["sample.grading[0].diameter", "smaller than the container", "< 0.02"]),
    (dict(grading=Grading([Fraction.range(1e-3, 2e-3, 1.0, "normal")])),
     ["sample.grading[0].distribution", "uniform"]),
    (dict(packing=PackingParameters(max_overlap_ratio=2.0)),
     ["sample.packing.max_overlap_ratio", "(0, 1)"]),
])
def test_impossible_requests_name_field_and_range(kw, words):
    with pytest.raises(SpecimenError) as info:
        _spec(**kw).validate()
    for w in words:
        assert w in str(info.value)


def test_estimate_counts_and_refusal():
    est = estimate(test_model_spec(), threads=2)
    assert est.counts == (30, 7396)
    assert est.memory_bytes > 0 and est.packing_time_s > 0
    check_resources(est)  # fits
    # a 1:1 experiment-scale request with 0.75 mm fines in a 1 m drum does not fit
    big = estimate(_spec(container_diameter=1.0, container_height=1.0), threads=2)
    assert not big.fits
    with pytest.raises(SpecimenError, match="too large.*GiB.*--force"):
        check_resources(big)
    check_resources(big, force=True)  # forced: no refusal


# ------------------------------------------------------------------ placement
def test_placement_is_inside_and_non_overlapping():
    rng = np.random.default_rng(2)
    r = np.concatenate([np.full(10, 1.5e-3), np.full(3000, 0.2e-3)])
    x = place(r, 0.005, 0.01, rng)
    assert x is not None
    rho = np.hypot(x[:, 0], x[:, 1])
    assert np.all(rho + r <= 0.005) and np.all(x[:, 2] - r >= 0) and np.all(x[:, 2] + r <= 0.01)
    from scipy.spatial import cKDTree

    pairs = cKDTree(x).query_pairs(2 * r.max(), output_type="ndarray")
    d = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    assert np.all(d >= r[pairs[:, 0]] + r[pairs[:, 1]])


# ------------------------------------------------------------------ CSV
def test_grain_csv_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(4)
    x = rng.normal(size=(50, 3)) * 1e-2
    r = rng.uniform(1e-4, 1e-3, 50)
    frac = rng.integers(0, 3, 50)
    p = write_grain_csv(tmp_path / "g.csv", x, r, frac)
    assert p.read_text().splitlines()[0] == "x,y,z,radius,fraction"
    x2, r2, f2 = read_grain_csv(p)
    np.testing.assert_array_equal(x2, x)
    np.testing.assert_array_equal(r2, r)
    np.testing.assert_array_equal(f2, frac)
    # without the fraction column
    x3, r3, f3 = read_grain_csv(write_grain_csv(tmp_path / "h.csv", x, r))
    np.testing.assert_array_equal(x3, x)
    assert np.all(f3 == 0)


def test_grain_csv_errors_name_row(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("x,y,z,radius\n0,0,0,1e-3\n0,0,0,-1e-3\n")
    with pytest.raises(SpecimenError, match="row 3.*radius"):
        read_grain_csv(p)
    p.write_text("x,y,radius\n0,0,1e-3\n")
    with pytest.raises(SpecimenError, match="missing \\['z'\\]"):
        read_grain_csv(p)


# ------------------------------------------------------------------ scenario
def test_scenario_parsing(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(
        'name = "t"\nseed = 7\n[sample]\ncontainer = { diameter = 0.02, height = 0.04 }\n'
        'grading = [ { diameter = 7.5e-3, mass_fraction = 0.8 },'
        ' { diameter_min = 0.5e-3, diameter_max = 1e-3, mass_fraction = 0.2, distribution = "uniform" } ]\n'
        'density = 2650.0\nporosity = 0.35\n[sample.packing]\nmax_overlap_ratio = 0.02\n'
        '[dem]\ntimestep = 1e-7\neffective_modulus = 1e9\n[fluid]\ncell_size = 0.005\n'
    )
    spec, dem, grains = load_scenario(p)
    assert spec.seed == 7 and spec.name == "t" and grains is None
    assert spec.grading.fractions[1].distribution == "uniform"
    assert spec.packing.max_overlap_ratio == 0.02
    assert dem.timestep == 1e-7 and dem.effective_modulus == 1e9
    # the one schema: `erodem pack` refuses a key of any table that `erodem run` would refuse
    p.write_text(p.read_text().replace("cell_size", "cell").replace("effective_modulus = 1e9",
                                                                     "effective_modulus = 1e9\nother_key = 3"))
    with pytest.raises(SpecimenError) as err:
        load_scenario(p)
    assert "dem.other_key = 3: unknown key" in str(err.value)
    assert "fluid.cell = 0.005: unknown key; did you mean 'cell_size'?" in str(err.value)


def test_scenario_unknown_packing_key(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[sample]\ncontainer = { diameter = 0.02, height = 0.04 }\n'
                 'grading = [ { diameter = 1e-3, mass_fraction = 1.0 } ]\n'
                 '[sample.packing]\nmax_overlap = 0.02\n')
    with pytest.raises(SpecimenError, match="sample.packing.max_overlap = 0.02: unknown key; "
                                            "did you mean 'max_overlap_ratio'"):
        load_scenario(p)
