"""Specimens and monitors in the periodic cell (issue 21): placement with the minimum
image, grain count from the cell's area, the sample file keeping the cell, the slab
regions' porosity against a direct count, unwrapped trajectories; and small settled and
confined specimens packed in the cell (porosity, equilibrium, every centre in the cell)."""

import math

import numpy as np
import pytest

from erodem.domain.periodic import PeriodicCell
from erodem.monitors import MeasurementSlabs, sphere_slab_volume, unwrapped_positions
from erodem.specimen import DemSettings, Fraction, Grading, PackingParameters, SampleSpec, generate
from erodem.specimen import measure
from erodem.specimen.io import load_specimen, save_specimen
from erodem.specimen.placement import place, place_among

W, H = 0.010, 0.010
GRADING = Grading([Fraction.single(2e-3, 0.8, "coarse"), Fraction.single(1e-3, 0.2, "fine")])
#: issue 3: porosity within +-0.02 of the target after settling
POROSITY_TOL = 0.02
#: the 2 + 1 mm 4:1 grading packs to n ~ 0.39 stress-free in the 10 mm cell (measured 0.393
#: with seed 3: no wall loosens it, against 0.42 in the 10 mm cylinder). Held on more than its
#: seed: this test's specimen on seeds 3-7 packs to 0.393, 0.417, 0.384, 0.380, 0.391 (ratios
#: 1.4e-3 to 4.0e-3 where the budget ends it, against PERIODIC_RATIO_BOUND; measured 2026-12-23)
PERIODIC_TARGET_POROSITY = 0.40
#: points per axis of the direct (grid) count of the solid in a slab: a cell of 10 mm / 100
#: = 0.1 mm against grains of 0.5-1 mm radius counts the solid to ~1e-3 of the slab volume
COUNT_POINTS = 100
COUNT_TOL = 3e-3


def _spec(preparation="settled", porosity=PERIODIC_TARGET_POROSITY, **packing):
    packing.setdefault("max_steps", 200_000)
    packing.setdefault("final_steps", 500)
    return SampleSpec(None, H, GRADING, porosity=porosity, seed=3, container_kind="periodic",
                      container_width=W, packing=PackingParameters(**packing), name="periodic",
                      preparation=preparation)


def _min_gap(x, r, cell):
    d = cell.separation(x[:, None, :] - x[None, :, :])
    dist = np.linalg.norm(d, axis=2)
    gap = dist - (r[:, None] + r[None, :])
    np.fill_diagonal(gap, np.inf)
    return gap.min()


# ------------------------------------------------------------------ counts and placement
def test_grain_count_follows_the_target_porosity_with_the_cell_s_area():
    spec = _spec()
    assert spec.container_area == W * W and spec.container_radius is None
    assert spec.solid_volume == pytest.approx((1 - 0.40) * W * W * H, rel=1e-15)
    d, _ = spec.grading.draw(spec.solid_volume, np.random.default_rng(0))
    solid = math.pi / 6 * float((d**3).sum())
    assert solid == pytest.approx(spec.solid_volume, rel=0.02)  # the nearest whole grains
    rect = SampleSpec(None, H, GRADING, container_kind="periodic", container_width=W, container_depth=0.0075)
    assert rect.container_area == pytest.approx(W * 0.0075, rel=1e-15)


@pytest.mark.parametrize("n,radius", [(60, 0.8e-3),  # random sequential addition
                                      (3500, 0.2e-3)])  # the lattice (more than RSA_MAX_GRAINS)
def test_placement_in_the_cell_keeps_clear_across_the_faces(n, radius):
    cell = PeriodicCell(W, 0.008)
    r = np.full(n, radius)
    x = place(r, None, H, np.random.default_rng(1), cell=cell)
    assert x is not None
    assert np.all(x[:, :2] >= cell.lo[:2]) and np.all(x[:, :2] < cell.hi[:2])
    assert np.all(x[:, 2] - r >= 0.0) and np.all(x[:, 2] + r <= H)
    if n < 1000:
        assert _min_gap(x, r, cell) >= 0.0
    else:  # the nearest neighbour of each, with the minimum image
        from scipy.spatial import cKDTree

        tree = cKDTree(x - cell.lo, boxsize=[W, 0.008, 0.0])
        dist, _ = tree.query(x - cell.lo, k=2)
        assert dist[:, 1].min() >= 2 * radius
        return  # the lattice tiles each period: its sites across a face are a spacing apart
    # some grain stands across a face (the cell has no wall): its centre within r of it
    near = (np.abs(np.abs(x[:, 0]) - 0.5 * W) < radius) | (np.abs(np.abs(x[:, 1]) - 0.004) < radius)
    assert near.any()


def test_fines_placed_among_fixed_grains_clear_their_images():
    cell = PeriodicCell(W, W)
    xc = np.array([[0.5 * W - 0.5e-3, 0.0, 2e-3], [0.0, -0.5 * W + 0.2e-3, 5e-3]])  # at the faces
    rc = np.full(2, 1e-3)
    rf = np.full(300, 0.3e-3)
    for sifted in (False, True):
        xf = place_among(rf, xc, rc, None, H, np.random.default_rng(2), cell=cell, sifted=sifted)
        assert xf is not None
        d = np.linalg.norm(cell.separation(xf[:, None, :] - xc[None, :, :]), axis=2)
        assert (d - rc[None, :] - rf[:, None]).min() >= 0.0


def test_grains_outside_has_no_lateral_bound_in_the_cell():
    x = np.array([[0.6 * W, 0.0, 1e-3], [0.0, 0.0, 0.5e-3]])
    r = np.full(2, 1e-3)
    assert measure.grains_outside(x, r, None, H, periodic=True) == 1  # only the one below the bottom
    assert measure.grains_outside(x, r, 0.5 * W, H) == 2


# ------------------------------------------------------------------ monitors
def test_slab_volume_is_the_specimen_measure_s():
    rng = np.random.default_rng(4)
    zc, r = rng.uniform(-1e-3, 11e-3, 50), rng.uniform(0.2e-3, 1e-3, 50)
    ours = np.array([sphere_slab_volume(z, q, 2e-3, 5e-3) for z, q in zip(zc, r)])
    np.testing.assert_allclose(ours, measure.sphere_slab_volume(zc, r, 2e-3, 5e-3), rtol=1e-12, atol=1e-24)


def test_slab_regions_tile_the_sample_and_their_porosity_matches_a_direct_count():
    cell = PeriodicCell(W, W)
    r = np.concatenate([np.full(40, 1e-3), np.full(150, 0.5e-3)])
    x = place(r, None, H, np.random.default_rng(5), cell=cell)
    slabs = MeasurementSlabs.for_cell(cell.area, 0.0, H)
    np.testing.assert_allclose(slabs.z_lo, [2 * H / 3, H / 3, 0.0], atol=1e-18)
    np.testing.assert_allclose(slabs.z_hi, [H, 2 * H / 3, H / 3], atol=1e-18)
    np.testing.assert_allclose(slabs.centres[:, 2], [5 * H / 6, H / 2, H / 6])
    por = slabs.porosity(x, r)
    # the direct count: points on a grid through the cell, solid where inside a grain or
    # one of its images
    g = (np.arange(COUNT_POINTS) + 0.5) / COUNT_POINTS
    px, py, pz = np.meshgrid(cell.lo[0] + W * g, cell.lo[1] + W * g, H * g, indexing="ij")
    pts = np.column_stack([px.ravel(), py.ravel(), pz.ravel()])
    solid = np.zeros(len(pts), dtype=bool)
    for xi, ri in zip(x, r):
        near = np.abs(pts[:, 2] - xi[2]) < ri
        d = cell.separation(pts[near] - xi)
        solid[np.nonzero(near)[0][(d**2).sum(axis=1) < ri * ri]] = True
    for k in range(3):
        inside = (pts[:, 2] >= slabs.z_lo[k]) & (pts[:, 2] < slabs.z_hi[k])
        assert por[k] == pytest.approx(1.0 - solid[inside].mean(), abs=COUNT_TOL)
    # and the whole sample: the three slabs' solid is every grain's volume
    assert float(np.mean(por)) == pytest.approx(measure.sample_porosity(r, None, H, area=cell.area), abs=1e-12)


def test_unwrapped_trajectory_of_a_grain_that_crossed_a_face():
    """A grain sliding frictionless on the bottom at 0.5 m/s crosses the x face five times
    in 0.1 s; its unwrapped path is x0 + v t, its displacement x - x_ref the same."""
    from erodem.contact.linear import LinearContactModel
    from erodem.domain.walls import WallSet
    from erodem.engine import DEMEngine
    from erodem.state import ParticleState

    walls = WallSet.periodic_box(W, W, friction=0.0)
    x0 = np.array([[0.4 * W, 0.1 * W, 1e-3], [-0.3 * W, -0.3 * W, 1e-3]])
    state = ParticleState.from_arrays(x0.copy(), np.full(2, 1e-3), 2650.0, friction=0.0)
    vx = np.array([0.5, -0.03])
    state.v[:, 0] = vx
    engine = DEMEngine(state, walls, LinearContactModel(), dt=2e-6, gravity=(0.0, 0.0, 0.0))
    t = 0.1
    engine.run(int(round(t / engine.dt)))
    assert state.image[0, 0] >= 4 and state.image[1, 0] <= 0
    assert np.all(state.x[:, 0] >= -0.5 * W - engine.skin) and np.all(state.x[:, 0] < 0.5 * W + engine.skin)
    real = unwrapped_positions(state.x, state.image, walls.period)
    np.testing.assert_allclose(real[:, 0], x0[:, 0] + vx * engine.time, rtol=1e-9)
    np.testing.assert_allclose(real[:, 1:], x0[:, 1:], atol=1e-15)
    np.testing.assert_allclose((state.x - state.x_ref)[:, 0], vx * engine.time, rtol=1e-9)


# ------------------------------------------------------------------ packed in the cell
#: the packed specimen is at rest: the bottom carries the grains' weight within this share
#: (measured 0.45 % short on the settled specimen, whose top grains still creep at 3e-4 m/s,
#: 8.6 % on the confined one, whose lid carries part of it) and the lid of the settled one
#: at most LID_LOAD_TOL of it
WEIGHT_TOL = 0.02
LID_LOAD_TOL = 1e-3
#: the settled cell's unbalanced-force ratio within this test's budget of 100k steps a stage
#: (measured 5.4e-3: the stages end at the budget; with 1M steps a stage it meets the 1e-4
#: criterion on seeds 3-5, docs/periodic.md, at a cost of 41-193 s and a porosity scattered
#: by +-0.025 from seed to seed, which this test's single seed could not hold to +-0.02)
PERIODIC_RATIO_BOUND = 2e-2
#: the confined specimen's target: denser than the grading settles stress-free (0.39), so
#: that it is held by the lid (at 0.40 a confined cell slumps from under it)
CONFINED_TARGET_POROSITY = 0.36
#: the confined preparation's porosity is the target's by construction (the lid fixed)
CONFINED_POROSITY_TOL = 5e-3


@pytest.fixture(scope="module")
def settled():
    return generate(_spec(max_steps=100_000, deposition_steps=100_000), dem=DemSettings(), threads=1)


@pytest.fixture(scope="module")
def confined():
    return generate(_spec("confined", CONFINED_TARGET_POROSITY, max_steps=40_000), dem=DemSettings(),
                    threads=1)


def _weight(specimen):
    return float(specimen.state.mass.sum()) * 9.81


@pytest.mark.parametrize("name", ["settled", "confined"])
def test_packed_in_the_cell_every_centre_inside_and_at_rest(name, request):
    sp = request.getfixturevalue(name)
    s, r = sp.state, sp.report
    assert sp.walls.cell == PeriodicCell(W, W) and not sp.walls.cylinders
    assert np.all(s.x[:, :2] >= -0.5 * W) and np.all(s.x[:, :2] < 0.5 * W)  # wrapped
    assert not s.image.any()
    np.testing.assert_array_equal(s.x_ref, s.x)
    lid = sp.walls["lid"].point[2]
    assert measure.grains_outside(s.x, s.radius, None, lid, overlap_ratio=0.01, periodic=True) == 0
    # the reported porosity is 1 - V_solid / (W D H_sample)
    assert r.porosity == pytest.approx(1 - s.volume.sum() / (W * W * r.sample_height), rel=1e-12)
    bottom, top = r.wall_normal_forces["bottom"], r.wall_normal_forces["lid"]
    assert "cylinder" not in r.wall_normal_forces
    assert bottom + top == pytest.approx(_weight(sp), rel=WEIGHT_TOL if name == "settled" else 0.1)
    assert r.max_overlap_ratio < sp.spec.packing.max_overlap_ratio


def test_settled_in_the_cell_packs_to_the_target_porosity(settled):
    r = settled.report
    assert r.porosity == pytest.approx(PERIODIC_TARGET_POROSITY, abs=POROSITY_TOL)
    assert r.wall_normal_forces["lid"] <= LID_LOAD_TOL * _weight(settled)
    assert r.unbalanced_force_ratio < PERIODIC_RATIO_BOUND
    assert r.mass_fractions["coarse"] == pytest.approx(0.8, abs=0.01)


def test_confined_in_the_cell_holds_the_target(confined):
    r = confined.report
    assert r.porosity == pytest.approx(CONFINED_TARGET_POROSITY, abs=CONFINED_POROSITY_TOL)
    assert confined.walls["lid"].point[2] == pytest.approx(H, rel=1e-12)


def test_sample_file_keeps_the_cell(settled, tmp_path):
    path = save_specimen(settled, tmp_path / "cell.h5")
    back = load_specimen(path)
    assert back.walls.cell == settled.walls.cell and not back.walls.cylinders
    assert back.walls.names == settled.walls.names
    assert back.spec == settled.spec and back.spec.periodic
    np.testing.assert_array_equal(back.state.x, settled.state.x)
    np.testing.assert_array_equal(back.state.image, settled.state.image)
    assert back.report.porosity == settled.report.porosity
    assert back.walls["lid"].point[2] == settled.walls["lid"].point[2]
