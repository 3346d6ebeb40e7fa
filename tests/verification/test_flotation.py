"""The gradient that lifts a grain touching nothing (erodem.coupling.flotation) against its
closed forms: Terzaghi's (G_s - 1)(1 - n) for a bed of one size, with and without the
pressure-gradient force, and the Stokes limit of Di Felice's drag for the seed's size ratio of
10, where the fines take nearly all the drag."""

import math

import numpy as np
import pytest

from erodem.coupling.flotation import bed_slip, flotation_gradient

#: agreement with a closed form where the numerics alone differ [-] (brentq's rtol 1e-10)
ROOT_RTOL = 1e-8
#: the Stokes limit: Di Felice's C_d |w| -> 4.8^2 mu / (2 r rho n) and chi -> 3.7 as Re_p -> 0;
#: at mu = 10 Pa s the largest Re_p here is ~1e-7 and the neglected terms ~1e-3 [-]
STOKES_RTOL = 5e-3
#: Dallavalle's B and Di Felice's low-Re chi (erodem.coupling.drag)
DALLAVALLE_B, CHI_STOKES = 4.8, 3.7


@pytest.mark.parametrize("radius, porosity", [(1e-3, 0.4), (3.75e-3, 0.3), (0.25e-3, 0.45)])
def test_a_bed_of_one_size_floats_at_terzaghis_gradient(radius, porosity):
    """Every grain takes V_p / ((1 - n) V) of the force: (G_s - 1)(1 - n) whatever the drag
    law's regime; without the pressure-gradient force the drag alone carries n i rho g, so
    (G_s - 1)(1 - n) / n (the coupled heave's, test_coupling.py)."""
    bed = np.full(500, radius)
    terzaghi = (2.65 - 1.0) * (1.0 - porosity)
    assert flotation_gradient(radius, bed, porosity) == pytest.approx(terzaghi, rel=ROOT_RTOL)
    assert flotation_gradient(radius, bed, porosity, pressure_gradient_force=False) == pytest.approx(
        terzaghi / porosity, rel=ROOT_RTOL)
    assert flotation_gradient(radius, bed, porosity, drag="none") == pytest.approx(1.65, rel=ROOT_RTOL)


def _gap_graded_bed(rng):
    """The seed's size ratio: 4:1 by mass of 5-10 mm and 0.5-1.0 mm grains, log-uniform in
    each range (the experiment's grading), a few thousand grains [m radii]."""
    coarse = np.exp(rng.uniform(np.log(2.5e-3), np.log(5e-3), 40))
    v_coarse = np.sum(coarse ** 3)
    fines = np.exp(rng.uniform(np.log(0.25e-3), np.log(0.5e-3), 100_000))
    keep = int(np.searchsorted(np.cumsum(fines ** 3), v_coarse / 4.0)) + 1
    return np.concatenate([coarse, fines[:keep]])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_fines_of_a_gap_graded_bed_float_at_the_stokes_share_of_the_drag(seed):
    """In the Stokes limit each grain's drag goes as its radius at one slip, so a grain of
    radius r floats at (G_s - 1) / (1 + n (r / V_r) V / sum r_j), V = sum V_j / (1 - n): the
    fines at a fraction of Terzaghi's gradient, the coarse grains above it."""
    bed, n, mu = _gap_graded_bed(np.random.default_rng(seed)), 0.25, 10.0
    volume = np.sum(4.0 / 3.0 * math.pi * bed ** 3) / (1.0 - n)
    for r in (bed.min(), float(np.median(bed)), bed.max()):
        share = n * r / (4.0 / 3.0 * math.pi * r ** 3) * volume / np.sum(bed)
        expected = 1.65 / (1.0 + share)
        assert flotation_gradient(r, bed, n, fluid_viscosity=mu) == pytest.approx(expected, rel=STOKES_RTOL)
    fine, coarse = flotation_gradient(bed.min(), bed, n, fluid_viscosity=mu), flotation_gradient(bed.max(), bed, n)
    assert fine < 0.5 * 1.65 * (1.0 - n) < 1.65 * (1.0 - n) < coarse < 1.65


def test_the_bed_slip_carries_the_gradients_force_through_the_drag():
    """The slip's drag on the bed is n i rho g on its volume (the Stokes-limit drag
    5.76 pi mu r n^(1 - chi) w summed), and it grows with the gradient."""
    bed, n, mu, i = np.full(200, 0.5e-3), 0.35, 10.0, 0.7
    w = bed_slip(i, bed, n, fluid_viscosity=mu)
    beta = 0.5 * DALLAVALLE_B ** 2 * mu / (2.0 * bed * 1000.0 * n) * 1000.0 * math.pi * bed ** 2 * n ** (2.0 - CHI_STOKES)
    volume = np.sum(4.0 / 3.0 * math.pi * bed ** 3) / (1.0 - n)
    assert np.sum(beta) * w == pytest.approx(n * i * 1000.0 * 9.81 * volume, rel=STOKES_RTOL)
    assert bed_slip(2.0 * i, bed, n, fluid_viscosity=mu) == pytest.approx(2.0 * w, rel=STOKES_RTOL)
    assert bed_slip(0.0, bed, n) == 0.0


@pytest.mark.parametrize("kwargs, words", [
    ({"porosity": 1.0}, "porosity = 1.0"),
    ({"specific_gravity": 0.9}, "specific_gravity = 0.9"),
    ({"drag": "stokes"}, "allowed drag laws are 'di_felice', 'none'"),
    ({"drag": "none", "pressure_gradient_force": False}, "no force lifts a grain"),
])
def test_bad_arguments_are_refused_naming_them(kwargs, words):
    args = {"radius": 1e-3, "radii": np.full(10, 1e-3), "porosity": 0.4} | kwargs
    with pytest.raises(ValueError, match=words):
        flotation_gradient(**args)


def test_the_free_fines_of_a_gap_graded_bed_take_most_of_the_drag_and_float_below_terzaghi():
    """free_fines (what ``erodem assess SPECIMEN.h5`` prints): the seed's size ratio puts ~96 %
    of the drag on fines that are 20 % of the solids, and they float between their smallest
    and largest grain's gradients, both below Terzaghi's; each gradient is flotation_gradient's."""
    from erodem.assess.assessment import SpecimenAssessment, free_fines_line
    from erodem.coupling.flotation import free_fines

    bed, n = _gap_graded_bed(np.random.default_rng(4)), 0.25
    fine = bed < 1e-3
    f = free_fines(bed, fine, n)
    assert 0.9 < f["fines_drag_share"] < 1.0
    assert f["free_fine_gradient_smallest"] == flotation_gradient(bed[fine].min(), bed, n)
    assert f["free_fine_gradient_smallest"] < f["free_fine_gradient_largest"] < 1.65 * (1.0 - n)
    assert f["free_fine_diameter_largest_m"] == 2.0 * bed[fine].max()
    line = free_fines_line(f)
    assert line.startswith(f"Fines touching nothing float at i = {f['free_fine_gradient_smallest']:.3g}")
    assert f"{100 * f['fines_drag_share']:.3g} % of the drag at i = 0.5 (di_felice, with the pressure-gradient force" in line
    one_size = free_fines(np.where(fine, 0.375e-3, bed), fine, n)  # a fraction of one size: one gradient
    assert free_fines_line(one_size).startswith(
        f"Fines touching nothing float at i = {one_size['free_fine_gradient_smallest']:.3g} (0.75 mm): they take")

    class _Stress:  # the partition's face SpecimenAssessment needs
        def to_dict(self):
            return {"alpha": 0.01}

        def table(self):
            return "stress"

    class _Grading:
        def to_dict(self):
            return {"verdicts": {}}

        def table(self):
            return "grading"

    a = SpecimenAssessment(stress=_Stress(), grading=_Grading(), source="x.h5", free_fines=f)
    assert a.to_dict()["free_fines"] == f and a.table() == f"Specimen: x.h5\n\nstress\n\n{line}\n\ngrading"
    with pytest.raises(ValueError, match="selects no grain"):
        free_fines(bed, np.zeros_like(fine), n)


def test_a_specimens_fines_are_the_fractions_its_stress_partition_names():
    """``erodem assess SPECIMEN.h5``'s free fines: the grains of the fractions the partition
    counts as fines (by name, through the grains' fraction indices); none for a specimen of one
    fraction, whose grains are all or none of them fines."""
    from types import SimpleNamespace

    from erodem.coupling.flotation import free_fines, specimen_free_fines

    bed = _gap_graded_bed(np.random.default_rng(5))
    fraction = (bed < 1e-3).astype(int)  # 0 coarse, 1 fine
    grading = SimpleNamespace(names=["coarse", "fine"])
    specimen = SimpleNamespace(spec=SimpleNamespace(grading=grading),
                               state=SimpleNamespace(radius=bed, fraction=fraction))
    stress = SimpleNamespace(fines=["fine"], porosity=0.3, specific_gravity=2.65)
    assert specimen_free_fines(specimen, stress) == free_fines(bed, fraction == 1, 0.3, specific_gravity=2.65)
    assert specimen_free_fines(specimen, SimpleNamespace(fines=[], porosity=0.3, specific_gravity=2.65)) is None
    one = SimpleNamespace(spec=SimpleNamespace(grading=SimpleNamespace(names=["fine"])),
                          state=SimpleNamespace(radius=bed, fraction=np.zeros_like(fraction)))
    assert specimen_free_fines(one, stress) is None
