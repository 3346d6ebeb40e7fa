"""Grain-cell mapping kernels against a naive NumPy reference, conservation and continuity."""

import numpy as np
import pytest

from erodem.coupling.mapping import (
    POROSITY_FLOOR,
    PorosityClampWarning,
    cell_drag_coefficient,
    cell_porosity,
    cell_solid_volume,
    cells_per_axis,
    drag_coefficient_from_force,
    grain_cell_weights,
    interpolate_to_grains,
    scatter_to_cells,
    sphere_volume,
)
from erodem.fluid.grid import FluidGrid

#: Sums of weights and volumes are exact up to round-off of a few hundred additions.
SUM_RTOL = 1.0e-12
COARSE_R = 0.00375  # 7.5 mm grain
FINE_R = 0.000375  # 0.75 mm grain


def _grid():
    return FluidGrid(0.01, 0.04, 0.005, 0.015)  # 4 x 4 x 11, 5 mm cells


def _grains(g, n, rng, coarse_fraction=0.3):
    r = np.where(rng.random(n) < coarse_fraction, COARSE_R, FINE_R)
    phi = rng.uniform(0.0, 2.0 * np.pi, n)
    rho = np.sqrt(rng.random(n)) * (g.radius - r)
    z = g.z0 + r + rng.random(n) * (g.z_outlet - g.z0 + r)  # some grains cross the outlet
    return np.column_stack([g.center_x + rho * np.cos(phi), g.center_y + rho * np.sin(phi), z]), r


def _naive_polyhedron(g, pos, r):
    """Dense (n, n_cells) weights and grid fractions by brute-force box overlaps."""
    h = g.cell_size
    lo_grid = np.array([g.x0, g.y0, g.z0])
    hi_grid = lo_grid + h * np.array(g.shape)
    lo = np.maximum(pos - r[:, None], lo_grid)
    hi_cube = pos + r[:, None]
    hi = np.minimum(hi_cube, hi_grid)
    per_axis = []
    for d, nd in enumerate(g.shape):
        edges = lo_grid[d] + h * np.arange(nd + 1)
        ov = np.clip(np.minimum(hi[:, d, None], edges[None, 1:]) - np.maximum(lo[:, d, None], edges[None, :-1]), 0, None)
        per_axis.append(ov)
    w = np.einsum("ni,nj,nk->nijk", *per_axis).reshape(len(r), -1)
    w[:, ~g.active.ravel()] = 0.0
    total = w.sum(axis=1)
    touching = total > 0
    w[touching] /= total[touching, None]
    frac = np.where(touching, (hi[:, 2] - lo[:, 2]) / (hi_cube[:, 2] - lo[:, 2]), 0.0)
    return w, frac


def _dense(weights):
    out = np.zeros((weights.n_grains, weights.n_cells))
    for i in range(weights.n_grains):
        k = weights.count[i]
        np.add.at(out[i], weights.cell_index[i, :k], weights.weight[i, :k])
    return out


def test_polyhedron_weights_match_naive_reference():
    g = _grid()
    rng = np.random.default_rng(0)
    pos, r = _grains(g, 400, rng)
    w = grain_cell_weights(g, pos, r, "polyhedron")
    assert w.cell_index.shape[1] == cells_per_axis(COARSE_R, g.cell_size) ** 3 == 27
    ref, frac = _naive_polyhedron(g, pos, r)
    assert np.allclose(_dense(w), ref, atol=1e-14)
    assert np.allclose(w.grid_fraction, frac, atol=1e-14)
    inside = w.count > 0
    assert np.allclose(w.weight.sum(axis=1)[inside], 1.0, atol=1e-14)
    assert np.all(w.cell_index[~inside] == -1)
    # a coarse grain spans 3 cells per axis when centred in a cell
    centred = grain_cell_weights(g, np.array([[g.x0 + 1.5 * g.cell_size, g.y0 + 1.5 * g.cell_size, 0.0125]]),
                                 np.array([COARSE_R]), "polyhedron")
    assert centred.count[0] == 27


def test_centroid_weights_and_exact_solid_volume():
    g = _grid()
    rng = np.random.default_rng(1)
    pos, r = _grains(g, 500, rng)
    w = grain_cell_weights(g, pos, r, "centroid")
    below_top = pos[:, 2] < g.z_outlet
    assert np.array_equal(w.count, below_top.astype(np.int64))
    expected = g.flat_index(g.locate(pos[below_top]))
    assert np.array_equal(w.cell_index[below_top, 0], expected)
    vol = sphere_volume(r)
    assert cell_solid_volume(w, vol).sum() == pytest.approx(vol[below_top].sum(), rel=SUM_RTOL)


@pytest.mark.parametrize("method", ["exact", "polyhedron"])
def test_solid_volume_sums_to_total(method):
    g = _grid()
    rng = np.random.default_rng(2)
    pos, r = _grains(g, 500, rng)
    pos[:, 2] = np.minimum(pos[:, 2], g.z_outlet - r - 1e-6)  # all wholly inside the grid
    w = grain_cell_weights(g, pos, r, method)
    vol = sphere_volume(r)
    assert cell_solid_volume(w, vol).sum() == pytest.approx(vol.sum(), rel=SUM_RTOL)


@pytest.mark.parametrize("axis", [0, 2])
def test_polyhedron_porosity_is_continuous_across_faces(axis):
    """Sweep a coarse grain across cell faces: no porosity jump larger than the bound
    ``V dz / (2 r V_cell)`` (a 1-D overlap fraction changes by at most dz / 2r per step), nor,
    for the exact method, than ``pi r^2 dz / V_cell`` (the sphere's largest cross-section
    sweeps at most that volume across a face); the centroid method jumps by ``V / V_cell``."""
    g = _grid()
    h = g.cell_size
    r = np.array([COARSE_R])
    vol = sphere_volume(r)[0]
    start = np.array([g.center_x - 0.8 * h, g.center_y + 0.1 * h, g.z0 + 1.2 * h])
    dz = h / 97.0
    bound = vol * dz / (2.0 * r[0] * g.cell_volume) * (1.0 + 1e-9)
    prev = {}
    jumps = {"exact": 0.0, "polyhedron": 0.0, "centroid": 0.0}
    for step in range(2 * 97):
        p = start.copy()
        p[axis] += step * dz
        for method in jumps:
            w = grain_cell_weights(g, p[None, :], r, method)
            por, _ = cell_porosity(g, w, np.array([vol]), warn=False)
            assert cell_solid_volume(w, np.array([vol])).sum() == pytest.approx(vol, rel=SUM_RTOL)
            if method in prev:
                jumps[method] = max(jumps[method], np.max(np.abs(por - prev[method])))
            prev[method] = por
    assert jumps["polyhedron"] <= bound
    assert 0.0 < jumps["exact"] <= np.pi * r[0] ** 2 * dz / g.cell_volume * (1.0 + 1e-6)
    assert jumps["centroid"] > 0.5 * vol / g.cell_volume


@pytest.mark.parametrize("method", ["exact", "polyhedron"])
def test_grain_leaving_through_outlet_is_continuous(method):
    g = _grid()
    r = np.array([COARSE_R])
    vol = sphere_volume(r)
    dz = 4e-5
    last = None
    for z in np.arange(g.z_outlet - 2 * r[0], g.z_outlet + 1.5 * r[0], dz):
        w = grain_cell_weights(g, np.array([[0.0, 0.0, z]]), r, method)
        solid = cell_solid_volume(w, vol).sum()
        if method == "polyhedron":  # the cube's part below the outlet
            expected = vol[0] * np.clip((g.z_outlet - (z - r[0])) / (2 * r[0]), 0.0, 1.0)
            largest_step = vol[0] * dz / (2 * r[0])
        else:  # the sphere less its cap above the outlet
            c = np.clip(g.z_outlet - z, -r[0], r[0])
            expected = vol[0] - np.pi * (r[0] - c) ** 2 * (2 * r[0] + c) / 3
            largest_step = np.pi * r[0] ** 2 * dz
        assert solid == pytest.approx(expected, rel=1e-12, abs=1e-18)
        if last is not None:
            assert abs(solid - last) <= largest_step * (1 + 1e-9)
        last = solid
    assert w.count[0] == 0 and w.grid_fraction[0] == 0.0  # wholly above: weight 0


def test_grains_below_grid_or_outside_are_errors():
    g = _grid()
    r = np.array([FINE_R])
    with pytest.raises(ValueError, match="below"):
        grain_cell_weights(g, np.array([[0.0, 0.0, g.z0 - 1e-4]]), r)
    with pytest.raises(ValueError, match="outside"):
        grain_cell_weights(g, np.array([[g.x0 - 1e-3, 0.0, 0.01]]), r, "centroid")


def test_scatter_interpolate_consistency_and_drag_balance():
    g = _grid()
    rng = np.random.default_rng(4)
    pos, r = _grains(g, 3000, rng)
    pos[:, 2] = np.minimum(pos[:, 2], g.z_outlet - 1e-6)
    w = grain_cell_weights(g, pos, r)
    force = rng.normal(size=(len(r), 3)) * 1e-6
    cell_force = scatter_to_cells(w, force)
    assert cell_force.shape == g.shape + (3,)
    assert np.allclose(cell_force.reshape(-1, 3).sum(0), force.sum(0), rtol=SUM_RTOL, atol=1e-18)
    # adjointness: sum_g a_g interp(F)_g == sum_c F_c scatter(a)_c
    field = rng.normal(size=g.shape)
    a = rng.random(len(r))
    lhs = np.dot(a, interpolate_to_grains(w, field))
    rhs = np.sum(field * scatter_to_cells(w, a))
    assert lhs == pytest.approx(rhs, rel=SUM_RTOL)
    # uniform fields interpolate exactly; vector fields keep their shape
    vec = np.broadcast_to(np.array([1.0, -2.0, 3.0]), g.shape + (3,))
    assert np.allclose(interpolate_to_grains(w, vec), [1.0, -2.0, 3.0], rtol=1e-14)


def test_cell_drag_coefficient_reproduces_total_drag():
    """sum_c V_c beta_c (u - vbar_c) == sum_g beta_g (u - v_g) for a uniform fluid velocity."""
    g = _grid()
    rng = np.random.default_rng(6)
    pos, r = _grains(g, 2000, rng)
    pos[:, 2] = np.minimum(pos[:, 2], g.z_outlet - 1e-6)
    w = grain_cell_weights(g, pos, r)
    beta_g = rng.uniform(1e-4, 1e-2, len(r))
    v = rng.normal(scale=1e-3, size=(len(r), 3))
    u = np.array([0.0, 0.0, 5e-3])
    beta_c, vbar = cell_drag_coefficient(g, w, beta_g, v, sphere_volume(r))
    grain_total = (beta_g[:, None] * (u - v)).sum(0)
    cell_total = (g.inside_volume[..., None] * beta_c[..., None] * (u - vbar)).reshape(-1, 3).sum(0)
    assert np.allclose(cell_total, grain_total, rtol=1e-11)
    # no grains with beta: volume-weighted velocity; empty cells: 0
    beta0, vbar0 = cell_drag_coefficient(g, w, np.zeros(len(r)), np.ones((len(r), 3)), sphere_volume(r))
    occupied = scatter_to_cells(w, np.ones(len(r))) > 0
    assert np.all(beta0 == 0) and np.allclose(vbar0[occupied], 1.0) and np.all(vbar0[~occupied] == 0)


def test_porosity_floor_clamps_and_counts():
    g = _grid()
    h = g.cell_size
    # four coarse grains centred in one 5 mm cell: centroid solid volume 885 mm^3 > 125 mm^3
    p = np.tile([g.x0 + 1.5 * h, g.y0 + 1.5 * h, g.z0 + 2.5 * h], (4, 1))
    r = np.full(4, COARSE_R)
    w = grain_cell_weights(g, p, r, "centroid")
    with pytest.warns(PorosityClampWarning):
        por, clamped = cell_porosity(g, w, sphere_volume(r))
    assert clamped == 1
    assert por.min() == POROSITY_FLOOR
    assert np.all(por[~g.active] == 1.0)
    por2, clamped2 = cell_porosity(g, w, sphere_volume(r), warn=False)
    assert clamped2 == 1 and np.array_equal(por, por2)


def test_polyhedron_porosity_uses_inside_volume_of_cut_cells():
    g = _grid()
    h = g.cell_size
    corner = np.array([[g.x0 + 0.8 * h, g.y0 + 0.8 * h, g.z0 + 0.5 * h]])  # in the cut corner cell
    r = np.array([0.2 * h])
    w = grain_cell_weights(g, corner, r)
    por, _ = cell_porosity(g, w, sphere_volume(r), warn=False)
    assert por[0, 0, 0] == pytest.approx(1.0 - sphere_volume(r)[0] / g.inside_volume[0, 0, 0], rel=1e-12)


def test_drag_coefficient_from_force():
    f = np.array([[0.0, 0.0, 2e-6], [0.0, 0.0, 0.0]])
    u = np.array([[0.0, 0.0, 1e-3], [0.0, 0.0, 0.0]])
    v = np.zeros((2, 3))
    beta = drag_coefficient_from_force(f, u, v, fallback=7.0)
    assert beta[0] == pytest.approx(2e-3) and beta[1] == 7.0


def test_weights_buffer_reuse():
    g = _grid()
    rng = np.random.default_rng(9)
    pos, r = _grains(g, 200, rng)
    w1 = grain_cell_weights(g, pos, r)
    ref = _dense(w1)
    pos2 = pos.copy()
    pos2[:, 2] = np.maximum(pos2[:, 2] - 1e-3, g.z0 + 1e-6)
    fresh = _dense(grain_cell_weights(g, pos2, r))
    w2 = grain_cell_weights(g, pos2, r, out=w1)
    assert w2.cell_index is w1.cell_index
    assert np.allclose(_dense(w2), fresh) and not np.allclose(fresh, ref)
