"""PorousFlowSolver against a dense reference assembly, mass balance, API behaviour."""

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from erodem.fluid.grid import FluidGrid
from erodem.fluid.solver import PorousFlowSolver, inlet_pressure

RHO = 1000.0
MU = 1.0e-3
DT = 2.0e-5
#: Brief: the Darcy solve must agree with an independent dense solve within 0.1 %; the same
#: discretisation assembled independently agrees to round-off, so we assert this much.
DENSE_RTOL = 1.0e-9
#: Mass balance is exact by construction, up to the round-off of the banded solve.
BALANCE_RTOL = 1.0e-11


def _grid(n_lateral=None):
    return FluidGrid(0.01, 0.04, 0.005, 0.015, n_lateral=n_lateral)


def _random_fields(g, rng):
    por = rng.uniform(0.3, 0.6, g.shape)
    por[:, :, -2:] = 0.99  # headroom-like layers
    beta = rng.uniform(1e5, 1e6, g.shape)
    beta[:, :, -2:] = rng.uniform(10.0, 100.0, (g.nx, g.ny, 2))
    vbar = rng.normal(0.0, 1e-3, g.shape + (3,))
    return por, beta, vbar


def _dense_darcy(g, por_old, por, beta, vbar, p_in, dt, floor):
    """Independent dense finite-volume Darcy assembly straight from the grid's face arrays.

    U_f = (s_f - (p_+ - p_-) / d) / r_f on every open face, with r = beta / n^2 combined in
    series, s_f the mean of r n vbar over the two half cells; sum_out A U + V dn/dt = 0.
    """
    h = g.cell_size
    idx = -np.ones(g.shape, dtype=int)
    cells = [tuple(c) for c in np.argwhere(g.active)]
    for m, c in enumerate(cells):
        idx[c] = m
    n_u = len(cells)
    mat = np.zeros((n_u, n_u))
    rhs = np.zeros(n_u)
    r = beta / por**2
    fracs = (g.face_fraction_x, g.face_fraction_y, g.face_fraction_z)
    for m, c in enumerate(cells):
        rhs[m] -= g.inside_volume[c] * (por[c] - por_old[c]) / dt
        for d in range(3):
            for side in (-1, 1):
                face = list(c)
                if side == 1:
                    face[d] += 1
                area = fracs[d][tuple(face)] * h * h
                if area == 0.0:
                    continue
                nb = list(c)
                nb[d] += side
                s_c = r[c] * por[c] * vbar[c + (d,)]
                if 0 <= nb[d] < g.shape[d]:
                    nb = tuple(nb)
                    rf = max(0.5 * (r[c] + r[nb]), floor)
                    sf = 0.5 * (s_c + r[nb] * por[nb] * vbar[nb + (d,)])
                    k = area / (h * rf)
                    mat[m, m] += k
                    mat[m, idx[nb]] -= k
                else:  # inlet (side -1 at k = 0) or outlet
                    rf = max(r[c], floor)
                    sf = s_c
                    k = area / (0.5 * h * rf)
                    mat[m, m] += k
                    rhs[m] += k * (p_in if side == -1 else 0.0)
                # outward advective part of U_f: side * A * sf / rf
                rhs[m] -= side * area * sf / rf
    p = np.linalg.solve(mat, rhs)
    out = np.zeros(g.shape)
    for m, c in enumerate(cells):
        out[c] = p[m]
    return out


@pytest.mark.parametrize("n_lateral", [None, 6])
def test_darcy_matches_dense_reference(n_lateral):
    g = _grid(n_lateral)
    rng = np.random.default_rng(11)
    por_old, beta, vbar = _random_fields(g, rng)
    por = por_old * (1.0 + 1e-3 * rng.standard_normal(g.shape))
    p_in = inlet_pressure(1.5, g.sample_height)
    s = PorousFlowSolver(g, mode="darcy")
    s.set_porosity(por_old)
    f = s.step(DT, porosity=por, beta=beta, grain_velocity=vbar, inlet_pressure=p_in)
    ref = _dense_darcy(g, por_old, por, beta, vbar, p_in, DT, s.resistance_floor)
    assert np.max(np.abs(f.pressure - ref)) <= DENSE_RTOL * p_in
    assert np.all(f.pressure[~g.active] == 0.0)


@pytest.mark.parametrize("mode", ["darcy", "transient"])
def test_mass_balance_with_changing_porosity(mode):
    g = _grid(6)
    rng = np.random.default_rng(5)
    por, beta, vbar = _random_fields(g, rng)
    s = PorousFlowSolver(g, mode=mode)
    s.set_porosity(por)
    p_in = inlet_pressure(2.0, g.sample_height)
    for _ in range(20):
        new = np.clip(por * (1.0 + 2e-3 * rng.standard_normal(g.shape)), 0.05, 1.0)
        f = s.step(DT, porosity=new, beta=beta, grain_velocity=vbar, inlet_pressure=p_in)
        scale = max(abs(f.inlet_flux), abs(f.storage_rate))
        assert f.inlet_flux - f.outlet_flux - f.storage_rate == pytest.approx(0.0, abs=BALANCE_RTOL * scale)
        # per-cell discrete continuity: V dn/dt + sum of outgoing face fluxes = 0
        qx, qy, qz = s.face_fluxes()
        div = (qx[1:] - qx[:-1]) + (qy[:, 1:] - qy[:, :-1]) + (qz[:, :, 1:] - qz[:, :, :-1])
        resid = div + g.inside_volume * (new - por) / DT
        assert np.max(np.abs(resid[g.active])) <= BALANCE_RTOL * scale
        assert np.all(qx[1:][~g.active] == 0) and np.all(qz[:, :, 1:][~g.active] == 0)
        por = new


def test_grains_drag_fluid_along():
    """No pressure difference, uniform bed moving up at w: the fluid moves with it, U = n w."""
    g = _grid()
    n, w = 0.4, 2e-3
    s = PorousFlowSolver(g, mode="darcy")
    s.set_porosity(np.full(g.shape, n))
    vbar = np.zeros(g.shape + (3,))
    vbar[..., 2] = w
    f = s.step(DT, beta=np.full(g.shape, 3e5), grain_velocity=vbar, inlet_pressure=0.0)
    assert f.mean_outlet_velocity == pytest.approx(n * w, rel=1e-12)
    assert np.allclose(f.velocity[g.active][:, 2], w, rtol=1e-12)
    assert np.max(np.abs(f.pressure)) < 1e-12


def test_uniform_bed_pressure_gradient_and_cell_velocity():
    g = _grid(6)
    n, beta = 0.35, 5e5
    p_in = 400.0
    s = PorousFlowSolver(g, mode="darcy")
    s.set_porosity(np.full(g.shape, n))
    f = s.step(DT, beta=np.full(g.shape, beta), inlet_pressure=p_in)
    length = g.nz * g.cell_size
    grad = f.pressure_gradient[g.active]
    assert np.allclose(grad[:, 2], -p_in / length, rtol=1e-12)
    assert np.max(np.abs(grad[:, :2])) < 1e-9 * p_in / length
    u_super = p_in / length / (beta / n**2)
    assert np.allclose(f.superficial_velocity[g.active][:, 2], u_super, rtol=1e-12)
    assert np.allclose(f.velocity[g.active][:, 2], u_super / n, rtol=1e-12)
    assert np.all(f.velocity[~g.active] == 0.0)
    # pressure is linear in z, half a cell from the Dirichlet planes
    z = g.cell_centers()[0, 0, :, 2] - g.z0
    col = f.pressure[2, 2]
    assert np.allclose(col, p_in * (1.0 - z / length), rtol=1e-12)


def test_inlet_pressure_uses_sample_height():
    assert inlet_pressure(0.5, 0.08) == pytest.approx(0.5 * 1000.0 * 9.81 * 0.08)
    assert inlet_pressure(1.0, 0.04, density=1025.0, g=9.8) == pytest.approx(1025.0 * 9.8 * 0.04)


def test_input_validation():
    g = _grid()
    s = PorousFlowSolver(g)
    with pytest.raises(ValueError, match="porosity"):
        s.step(DT, porosity=np.zeros(g.shape))
    with pytest.raises(ValueError, match="beta"):
        s.step(DT, porosity=np.full(g.shape, 0.4), beta=np.full(g.shape, -1.0))
    with pytest.raises(ValueError, match="shape"):
        s.step(DT, porosity=np.full((2, 2, 2), 0.4))
    with pytest.raises(ValueError, match="dt"):
        s.step(0.0)
    with pytest.raises(ValueError, match="mode"):
        PorousFlowSolver(g, mode="simple")


def test_blas_thread_count_is_restored():
    g = _grid()
    s = PorousFlowSolver(g, blas_threads=1)
    with threadpool_limits(limits=2, user_api="blas"):
        before = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
        s.set_porosity(np.full(g.shape, 0.4))
        s.step(DT, beta=np.full(g.shape, 1e5), inlet_pressure=100.0)
        after = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
    assert before == after


# ------------------------------------------------------------------ interface-cell gradient
#: The cell gradient is each face's half-cell gradient on the cell's side; in a 1-D steady
#: column that is the cell's own Darcy gradient exactly, up to the round-off of the solve.
GRADIENT_RTOL = 1.0e-10
#: The old cell gradient, the mean of the two face differences, reads 0.75 of the soil's in
#: the top soil cell under clear water (docs/fluid.md section 2.5): a 25 % shortfall.
OLD_SHORTFALL = 0.25
#: transient steps of 1e-2 s to steady state (the start-up time rho / (beta / n) is < 1e-4 s)
STEADY_STEPS = 200


def _column(n_k, beta_k, vbar_k, mode, p_in):
    """Steady 1-D column (one cell across) with per-layer n, beta, vbar_z; returns FlowFields."""
    nz = len(n_k)
    g = FluidGrid(0.01, 0.02 * nz, 0.02, 0.0, n_lateral=1)  # one 20 mm cell across
    assert g.shape == (1, 1, nz)
    shape = g.shape
    por = np.broadcast_to(n_k, shape).copy()
    beta = np.broadcast_to(beta_k, shape).copy()
    vbar = np.zeros(shape + (3,))
    vbar[..., 2] = np.broadcast_to(vbar_k, shape)
    s = PorousFlowSolver(g, mode=mode, resistance_floor=None if mode == "transient" else 1e-30)
    s.set_porosity(por)
    dt, steps = (DT, 1) if mode == "darcy" else (1e-2, STEADY_STEPS)
    for _ in range(steps):
        f = s.step(dt, porosity=por, beta=beta, grain_velocity=vbar, inlet_pressure=p_in)
    return g, f


def _layered(nz, n_soil, rng):
    n_k = rng.uniform(0.3, 0.6, nz)
    beta_k = rng.uniform(1e5, 1e6, nz)
    n_k[n_soil:], beta_k[n_soil:] = 1.0, 0.0  # clear water above the soil
    return n_k, beta_k


@pytest.mark.parametrize("mode", ["darcy", "transient"])
def test_cell_gradient_under_clear_water_is_the_soil_darcy_gradient(mode):
    """A uniform soil layer of 3 cells under 2 cells of clear water: every soil cell reads
    the soil's analytic Darcy gradient -p_in / H_soil (the water loses no head), the water
    cells 0; the mean of the two face differences under-reads the top soil cell by 25 %."""
    nz, n_soil, p_in = 5, 3, 300.0
    n_k = np.where(np.arange(nz) < n_soil, 0.4, 1.0)
    beta_k = np.where(np.arange(nz) < n_soil, 4e5, 0.0)
    g, f = _column(n_k, beta_k, np.zeros(nz), mode, p_in)
    h = g.cell_size
    exact = -p_in / (n_soil * h)
    grad = f.pressure_gradient[0, 0, :, 2]
    np.testing.assert_allclose(grad[:n_soil], exact, rtol=GRADIENT_RTOL)
    np.testing.assert_allclose(grad[n_soil:], 0.0, atol=GRADIENT_RTOL * abs(exact))
    p = f.pressure[0, 0]
    old_top = 0.5 * ((p[n_soil] - p[n_soil - 1]) + (p[n_soil - 1] - p[n_soil - 2])) / h
    assert old_top / exact == pytest.approx(1.0 - OLD_SHORTFALL, rel=1e-9)


@pytest.mark.parametrize("mode", ["darcy", "transient"])
def test_cell_gradient_is_each_layers_darcy_gradient(mode):
    """Random layers with moving grains, clear water above: each cell's gradient is its own
    Darcy gradient -r_k (U - n_k vbar_k), r = beta / n^2, with the series flux
    U = (p_in + h sum r_k n_k vbar_k) / (h sum r_k)."""
    rng = np.random.default_rng(7)
    nz, n_soil, p_in = 7, 5, 500.0
    n_k, beta_k = _layered(nz, n_soil, rng)
    vbar_k = np.where(np.arange(nz) < n_soil, rng.normal(0.0, 2e-4, nz), 0.0)
    g, f = _column(n_k, beta_k, vbar_k, mode, p_in)
    h = g.cell_size
    r_k = beta_k / n_k**2
    u = (p_in + h * np.sum(r_k * n_k * vbar_k)) / (h * np.sum(r_k))
    assert f.superficial_velocity[0, 0, :, 2] == pytest.approx(np.full(nz, u), rel=GRADIENT_RTOL)
    expected = -r_k * (u - n_k * vbar_k)
    scale = np.abs(expected).max()
    np.testing.assert_allclose(f.pressure_gradient[0, 0, :, 2], expected, rtol=0, atol=GRADIENT_RTOL * scale)
    # the layers differ enough that the mean of the face differences is far off somewhere
    p = np.concatenate([[p_in], f.pressure[0, 0], [0.0]])
    d = np.concatenate([[0.5 * h], np.full(nz - 1, h), [0.5 * h]])
    old = 0.5 * (np.diff(p)[:-1] / d[:-1] + np.diff(p)[1:] / d[1:])
    assert np.abs(old - expected).max() > 0.05 * scale
