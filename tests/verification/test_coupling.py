"""Two-way CFD-DEM coupling (erodem.coupling.cfddem) against numbers.

* fixed bed: superficial velocity = root of the 1-D momentum balance, laminar and inertial;
* single grain settling in still water: terminal velocity of the drag law;
* Terzaghi heave of a uniform bed at i_c = (G_s - 1)(1 - n);
* free fines in a fixed bed of grains ten times their size: lifted at the flotation gradient
  of erodem.coupling.flotation (the drag shared as the law shares it, not by volume);
* force balance grains <-> fluid at an exchange;
* erosion bookkeeping: grains in the domain + eroded = initial, exactly.
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from erodem.contact.linear import LinearContactModel
from erodem.coupling.cfddem import CoupledModel
from erodem.coupling.drag import di_felice_drag
from erodem.coupling.mapping import scatter_to_cells
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.fluid import FluidGrid, PorousFlowSolver
from erodem.state import ParticleState
from erodem.units import (
    QUARTZ_DENSITY_KG_M3,
    STANDARD_GRAVITY_M_S2,
    WATER_DENSITY_KG_M3,
    WATER_VISCOSITY_PA_S,
)

RHO_F = WATER_DENSITY_KG_M3
MU_F = WATER_VISCOSITY_PA_S
RHO_S = QUARTZ_DENSITY_KG_M3
G = STANDARD_GRAVITY_M_S2

FIXED_BED_TOL = 0.01  # issue 4: flux = 1-D balance root within 1 %
SETTLING_TOL = 0.02  # issue 4: terminal velocity within 2 %
SLIP_TOL = 0.005  # slip vs the drag-law root at the porosity the grain sees
HEAVE_TOL = 0.10  # issue 4: heave at i_c within 10 %
ROUND_OFF = 1e-12  # exact identities (sums in a different order)
STEADY_BALANCE_TOL = 1e-8  # drag vs reaction once beta has converged
FOUR_SIG = 5e-4  # literals given to 4 significant digits

#: terminal velocities of quartz grains in water from (rho_s - rho_f) V g = f_d(v), n = 1,
#: solved by hand (bisection of the Di Felice law): d = 0.75 mm -> 0.1098 m/s (Re_p 82),
#: d = 7.5 mm -> 0.5721 m/s (Re_p 4290)
TERMINAL_VELOCITY = {0.75e-3: 0.1098, 7.5e-3: 0.5721}


# ----------------------------------------------------------------------------- helpers
def _column_lattice(radius, height, d, gap, triangular=False, offset=0.0):
    """Vertical columns of touching grains of diameter d (layers z = d/2 + k d up to height),
    column axes on a square (or triangular) x-y lattice of spacing s = d (1 + gap), shifted by
    ``offset`` x s in x and y, whose grains stay clear of the cylinder wall of ``radius``."""
    s = d * (1.0 + gap)
    m = int(radius / s) + 2
    a, b = np.meshgrid(np.arange(-m, m + 1) + offset, np.arange(-m, m + 1) + offset, indexing="ij")
    if triangular:
        x, y = s * (a + 0.5 * b), s * b * math.sqrt(3.0) / 2.0
    else:
        x, y = s * a, s * b
    keep = np.hypot(x, y) <= radius - 0.5 * d * (1.0 + gap)
    xy = np.stack([x[keep], y[keep]], axis=1)
    layers = int(round(height / d))
    z = 0.5 * d + d * np.arange(layers)
    return np.array([(p, q, c) for c in z for p, q in xy])


def _terminal_velocity(d, porosity):
    """Root of (rho_s - rho_f) V g = f_d(v) for a grain in still fluid of given porosity."""
    r = 0.5 * d
    weight = (RHO_S - RHO_F) * (4.0 / 3.0) * math.pi * r**3 * G
    return brentq(lambda v: di_felice_drag(0.0, 0.0, v, porosity, r, RHO_F, MU_F)[2] - weight, 1e-9, 10.0)


# ----------------------------------------------------------------------------- fixed bed
FIXED_R, FIXED_D, FIXED_H, FIXED_CELL = 0.01, 2.0e-3, 0.02, 4.0e-3


def _fixed_bed(mode, gradient, fluid_dt, viscous=True):
    grid = FluidGrid(radius=FIXED_R, sample_height=FIXED_H, cell_size=FIXED_CELL, headroom=0.0)
    # touching grains on a square lattice aligned with the cell faces, 2 x 2 x 2 per cell
    # (n = 1 - pi/6 = 0.476 in full cells), in every active cell including the cut cells at
    # the wall (a grain-free column would take the flow unresisted). Cut cells have less
    # water; the corner ones are clamped at the porosity floor. The grains are fixed, so the
    # DEM needs no walls, and its step may equal the fluid step.
    x = _column_lattice(1.5 * FIXED_R, FIXED_H, FIXED_D, gap=0.0, offset=0.5)
    ijk = grid.locate(x)
    inside = grid.contains_index(ijk)
    x = x[inside][grid.active.ravel()[grid.flat_index(ijk[inside])]]
    state = ParticleState.from_arrays(x, 0.5 * FIXED_D, RHO_S, fixed=1)
    engine = DEMEngine(state, WallSet(), dt=fluid_dt, force_timestep=True)
    solver = PorousFlowSolver(grid, mode=mode, viscous=viscous)
    return CoupledModel(engine, grid, solver, interval=1, gradient=gradient, method="centroid")


def _expected_flux(model, gradient):
    """Sum over cell columns of the 1-D balance root, with n and N/V as the solver sees them.

    Steady 1-D flow through a fixed bed (v = 0): the fluid momentum balance per unit volume
    is 0 = -n dp'/dz - (N/V) f_d, with dp'/dz = -i rho_f g (the whole head i H is lost over
    the bed of height H; no headroom here), hence n i rho_f g = (N/V) f_d(u = q/n, n).
    With the centroid mapping of a z-periodic lattice aligned with the cell layers, every
    cell of a column has the same n and N, so each column is exactly 1-D (p' is the same
    linear profile in every column: no lateral flow).
    """
    grid = model.grid
    w = model.weights
    count = scatter_to_cells(w, np.ones(w.n_grains))
    n_c = model.porosity
    r = 0.5 * FIXED_D
    flux = 0.0
    for a in range(grid.nx):
        for b in range(grid.ny):
            if not grid.active[a, b, 0]:
                continue
            assert np.all(count[a, b] == count[a, b, 0]) and np.all(n_c[a, b] == n_c[a, b, 0])
            if count[a, b, 0] == 0:
                continue
            n = n_c[a, b, 0]
            density = count[a, b, 0] / grid.inside_volume[a, b, 0]
            rhs = n * gradient * RHO_F * G
            q = brentq(lambda q: density * di_felice_drag(0, 0, q / n, n, r, RHO_F, MU_F)[2] - rhs,
                       1e-15, 10.0)  # fmt: skip
            flux += q * grid.inside_volume[a, b, 0] / grid.cell_size  # q x column area
    return flux


@pytest.mark.parametrize(
    "gradient, re_max",
    [(1e-4, 0.5), (0.05, 60.0), (2.0, 400.0)],
    ids=["laminar", "transitional", "inertial"],
)
def test_fixed_bed_darcy_flux_equals_1d_balance_root(gradient, re_max):
    model = _fixed_bed("darcy", gradient, fluid_dt=1e-4)
    model.advance(n_exchanges=150)
    expected = _expected_flux(model, gradient)
    q = model.outlet_flux
    assert q == pytest.approx(expected, rel=FIXED_BED_TOL)
    assert model.inlet_flux == pytest.approx(q, rel=1e-12)  # fixed bed: no storage
    re = FIXED_D * RHO_F * q / model.grid.container_area / MU_F
    assert re < re_max
    # the 4 corner cells of each of the 5 layers are clamped at the floor, counted, not warned
    assert model.clamp_count == 4 * 5 * model.n_exchanges and model.clamp_exchanges == model.n_exchanges
    # fixed grains stay put and their drag balances the reaction exactly at an exchange
    assert np.array_equal(model.state.x, model.state.x_ref)
    d = model.last
    assert d.frozen_reaction == pytest.approx(d.grain_drag, rel=ROUND_OFF, abs=ROUND_OFF * abs(d.grain_drag[2]))
    assert d.reaction[2] == pytest.approx(d.grain_drag[2], rel=STEADY_BALANCE_TOL)


@pytest.mark.parametrize(
    "gradient, fluid_dt, exchanges",
    [(1e-4, 2e-2, 400), (2.0, 1e-3, 600)],
    ids=["laminar", "inertial"],
)
def test_fixed_bed_transient_flux_equals_1d_balance_root(gradient, fluid_dt, exchanges):
    """Transient solver (inertia, viscosity) run to steady state; the drag is implicit, so a
    fluid step much longer than the DEM's is stable."""
    model = _fixed_bed("transient", gradient, fluid_dt)
    model.advance(n_exchanges=exchanges)
    expected = _expected_flux(model, gradient)
    assert model.outlet_flux == pytest.approx(expected, rel=FIXED_BED_TOL)
    d = model.last
    assert d.frozen_reaction[2] == pytest.approx(d.grain_drag[2], rel=ROUND_OFF)


# ----------------------------------------------------------------------------- settling
def settling_model(d, cell, dem_dt, interval, drag_update="step"):
    """One quartz grain released from rest near the top of a water column of one cell width.

    The grid is a single column of cubic cells of edge ``cell`` (``n_lateral = 1``) round a
    container of radius cell/2; no walls in the DEM (the grain falls on the axis). A soft
    contact model (E* = 1e6 Pa) only to allow a large DEM step: the grain touches nothing.
    """
    radius = 0.5 * cell
    grid = FluidGrid(radius=radius, sample_height=0.25 if d > 1e-3 else 0.04, cell_size=cell,
                     headroom=0.0, n_lateral=1)  # fmt: skip
    x0 = [[0.0, 0.0, grid.z_outlet - 0.5 * cell - 1e-4]]
    state = ParticleState.from_arrays(x0, 0.5 * d, RHO_S)
    engine = DEMEngine(state, WallSet(), LinearContactModel(effective_modulus=1e6), dt=dem_dt,
                       skin=0.5 * cell)  # fmt: skip
    model = CoupledModel(engine, grid, interval=interval, gradient=0.0, method="polyhedron",
                         drag_update=drag_update)
    return model


def _settling(d, cell, dem_dt, interval, duration, drag_update="step"):
    """:func:`settling_model` advanced by ``duration`` [s]."""
    model = settling_model(d, cell, dem_dt, interval, drag_update)
    model.advance(duration)
    return model


@pytest.mark.parametrize("drag_update", ["step", "exchange"])
@pytest.mark.parametrize(
    "d, cell, dem_dt, interval, duration",
    [(0.75e-3, 0.01, 2e-6, 10, 0.1), (7.5e-3, 0.04, 1e-5, 10, 0.4)],
    ids=["d=0.75mm", "d=7.5mm"],
)
def test_single_grain_reaches_terminal_velocity(d, cell, dem_dt, interval, duration, drag_update):
    """Terminal velocity within 2 % of the drag law's at n = 1 (0.1098 / 0.5721 m/s), with
    the law evaluated every step or its coefficient held over each exchange.

    Two-way coupling makes the result depend on the cell size: the grain's cell holds
    n = 1 - V_grain / V_cell < 1 (more drag through n^(2 - chi)), and the drag's reaction
    sets the cell's water moving down with the grain (the column is open at both ends, so
    the whole water column takes the reaction). Both scale as V_grain / V_cell; with the
    7.5 mm grain, a 40 mm cell gives -0.1 % and a 20 mm cell -1.9 % (measured), so the test
    uses cells of ~13 and ~5 grain diameters. The slip |u - v| matches the root of the drag
    law at the grain's own porosity more tightly.
    """
    assert _terminal_velocity(d, 1.0) == pytest.approx(TERMINAL_VELOCITY[d], rel=FOUR_SIG)
    model = _settling(d, cell, dem_dt, interval, duration, drag_update)
    eng = model.engine
    v = eng.state.v[0]
    assert v[2] < 0.0 and abs(v[0]) + abs(v[1]) < 1e-9
    assert -v[2] == pytest.approx(TERMINAL_VELOCITY[d], rel=SETTLING_TOL)
    slip = eng.fluid_u[0, 2] - v[2]
    assert slip == pytest.approx(_terminal_velocity(d, eng.fluid_n[0]), rel=SLIP_TOL)



# ----------------------------------------------------------------------------- heave
HEAVE_R, HEAVE_D, HEAVE_LAYERS = 0.01, 2.5e-3, 8
HEAVE_DT = 5e-6  # DEM step [s]; dt_crit of the softened contacts (E* = 1e7 Pa) is 1.9e-5 s
HEAVE_INTERVAL = 4  # fluid step 2e-5 s, as in SPEC section 5
HEAVE_SETTLE_S = 0.01
HEAVE_LOAD_S = 0.04
HEAVE_RISE = 0.05 * HEAVE_D  # top-layer rise that counts as heave [m]
#: below i_c the top may only move elastically: the chain's whole compression under its
#: buoyant weight is ~0.3 um and the settling leaves ~1 um of oscillation (measured 1.5 and
#: 3.2 um at 0.9 and 0.95 i_c), against 125 um for heave
HEAVE_ELASTIC_FRACTION = 0.1
#: below i_c the top's largest rise during the load: the load step leaves the top grains
#: hopping under their small net weight, a bounded, decaying oscillation of period ~0.05 s
#: (measured peaks at 0.9 x i_c: 9 um with the pressure-gradient force, 39 um without it,
#: which loses the squeeze of the displaced water through the pressure), against heave,
#: which passes 125 um and keeps rising
HEAVE_HOP_FRACTION = 0.5


def _heave_run(ratio, water_cells=0, pressure_gradient_force=True, bed_share=1.0, load_s=HEAVE_LOAD_S):
    """Settle a uniform bed, then load it at i = ratio x i_c; returns (i_c, rise [m]).

    The bed: 8 layers of 2.5 mm grains in vertical columns on a triangular lattice (no
    lateral contacts, frictionless walls, grain friction 0.5) in a 20 mm cylinder. The fluid
    grid has one cell across the container (20 mm) and one cell over the bed height, so the
    mapping is uniform: every grain sees the bulk porosity n = 1 - V_s / (pi R^2 H), and the
    Terzaghi balance p_in A = i rho_f g H A = (rho_s - rho_f) g V_s gives
    i_c = (G_s - 1)(1 - n) exactly for the whole bed. No headroom: the outlet is the bed
    top, so the cell's grad p' (mean of its two face differences) is exactly -p_in / H. With
    a clear-water cell above, the top face's difference spans half soil and half water and
    the cell-centred gradient would be 0.75 p_in / H (measured): the grains' pressure-gradient
    force would fall 25 % short in that cell and heave would start at ~1.1 i_c. Darcy (quasi-steady) fluid, so the
    seepage force is there from the first step. Settling with local damping 0.7 at i = 0
    (buoyancy only), then loading with no local damping.

    ``water_cells`` clear-water cells above the bed (the cell gradient is each face's
    half-cell gradient, so the soil cell reads -p_in / H with them too); without the
    pressure-gradient force the returned i_c is the variant's (G_s - 1)(1 - n) / n.

    ``bed_share`` < 1 puts the bed top inside the one cell: the cell is height / bed_share
    tall, the rest of it clear water up to the outlet, and its grains are mapped at the
    mixed cell's porosity, not the bed's (issue 14 item 6).
    """
    height = HEAVE_LAYERS * HEAVE_D
    cell = height / bed_share
    grid = FluidGrid(radius=HEAVE_R, sample_height=height, cell_size=cell,
                     headroom=cell - height + water_cells * cell, n_lateral=1)  # fmt: skip
    assert grid.nz == 1 + water_cells
    x = _column_lattice(HEAVE_R, height, HEAVE_D, gap=0.01, triangular=True)
    state = ParticleState.from_arrays(x, 0.5 * HEAVE_D, RHO_S, friction=0.5)
    walls = WallSet.container(2 * HEAVE_R, friction=0.0)
    engine = DEMEngine(state, walls, LinearContactModel(effective_modulus=1e7), dt=HEAVE_DT,
                       local_damping=0.7)  # fmt: skip
    solver = PorousFlowSolver(grid, mode="darcy")
    model = CoupledModel(engine, grid, solver, interval=HEAVE_INTERVAL, gradient=0.0,
                         pressure_gradient_force=pressure_gradient_force)  # fmt: skip
    model.advance(HEAVE_SETTLE_S)
    porosity = 1.0 - state.volume.sum() / (grid.container_area * height)
    i_c = (RHO_S / RHO_F - 1.0) * (1.0 - porosity)
    if not pressure_gradient_force:
        i_c /= porosity  # drag alone carries n i rho_f g per unit volume
    cell_porosity = 1.0 - state.volume.sum() / (grid.container_area * cell)
    assert model.porosity[0, 0, 0] == pytest.approx(cell_porosity, rel=1e-12)
    top = state.x[:, 2] > height - HEAVE_D
    z_top0 = state.x[top, 2].mean()
    engine.local_damping = 0.0
    model.gradient = ratio * i_c
    peak = [0.0]

    def track(m):
        peak[0] = max(peak[0], m.state.x[top, 2].mean() - z_top0)

    model.advance(load_s, callback=track)
    return i_c, state.x[top, 2].mean() - z_top0, peak[0]


@pytest.mark.parametrize(
    "ratio",
    [1.0 - HEAVE_TOL, 0.95, 1.05, 1.0 + HEAVE_TOL],
)
def test_terzaghi_heave_at_critical_gradient(ratio):
    i_c, rise, _ = _heave_run(ratio)
    assert 0.4 < i_c < 1.2  # a plausible bed (n ~ 0.5)
    if ratio < 1.0:
        assert abs(rise) < HEAVE_ELASTIC_FRACTION * HEAVE_RISE  # elastic rebound only
    else:
        assert rise > HEAVE_RISE


@pytest.mark.parametrize("ratio", [1.0 - HEAVE_TOL, 1.0 + HEAVE_TOL])
def test_terzaghi_heave_with_clear_water_above(ratio):
    """The same bed under a clear-water cell: heave at i_c +- 10 % (with the old cell
    gradient, the mean of the face differences, the soil cell read 0.75 p_in / H and the
    bed still sat at 1.1 i_c)."""
    i_c, rise, peak = _heave_run(ratio, water_cells=1)
    if ratio < 1.0:
        assert abs(rise) < HEAVE_ELASTIC_FRACTION * HEAVE_RISE
        assert peak < HEAVE_HOP_FRACTION * HEAVE_RISE
    else:
        assert rise > HEAVE_RISE


#: the bed fills this share of its one cell (issue 14 item 6: a one-cell bed whose top lies
#: inside the cell; the cell's porosity 1 - 0.6 (1 - n) = 0.77 against the bed's n = 0.615)
INSIDE_CELL_BED_SHARE = 0.6
#: the load step sets the top hopping longer there: at 0.9 i_c its rise is 42 / 21 / 0.9 um
#: after 0.04 / 0.08 / 0.16 s, peak 60 um (a bounded, decaying oscillation; face-aligned bed:
#: 3.0 um after 0.04 s, peak 9.4 um); at 1.1 i_c it is 963 um after 0.04 s and rising
INSIDE_CELL_LOAD_S = 0.16


@pytest.mark.parametrize("ratio", [1.0 - HEAVE_TOL, 1.0 + HEAVE_TOL])
def test_terzaghi_heave_with_the_bed_top_inside_its_cell(ratio):
    """A one-cell bed whose top lies inside the cell (60 % of it soil, the rest water)
    heaves at the bed's own i_c = (G_s - 1)(1 - n) +- 10 %, n the bed's porosity, not the
    mixed cell's: the cell's own Darcy gradient carries all the head lost in it, and with the
    pressure-gradient force the grains take drag + pressure force = p_in A whatever porosity
    they are mapped at (docs/fluid.md section 2.5)."""
    i_c, rise, peak = _heave_run(ratio, bed_share=INSIDE_CELL_BED_SHARE, load_s=INSIDE_CELL_LOAD_S)
    if ratio < 1.0:
        assert abs(rise) < HEAVE_ELASTIC_FRACTION * HEAVE_RISE  # back at rest
        assert peak < HEAVE_RISE  # it never reached the heave mark
    else:
        assert rise > HEAVE_RISE


@pytest.mark.parametrize("ratio", [1.0 - HEAVE_TOL, 1.0 + HEAVE_TOL])
def test_heave_without_pressure_gradient_force(ratio):
    """coupling.pressure_gradient_force = false (the seed-comparison variant): grains feel
    drag and buoyancy only, the drag of a fixed bed is n i rho_f g per unit volume, and the
    bed heaves at (G_s - 1)(1 - n) / n +- 10 %, 1 / n = 1.6 x Terzaghi's here; at
    0.9 x that it is 1.47 x Terzaghi's gradient and stays put (its top hops, see
    HEAVE_HOP_FRACTION)."""
    i_c_variant, rise, peak = _heave_run(ratio, pressure_gradient_force=False)
    assert 0.4 / 0.7 < i_c_variant < 1.2 / 0.5
    if ratio < 1.0:
        assert peak < HEAVE_HOP_FRACTION * HEAVE_RISE
    else:
        assert rise > HEAVE_RISE


# ----------------------------------------------------------------------------- interface cell
#: Picard convergence of the grains' beta over the exchanges of the fixed bed: measured
#: 6e-10 after 90 exchanges, 4e-12 after 110 (1.2e-5 after 50)
UPLIFT_TOL = 1e-8
UPLIFT_EXCHANGES = 100
#: the old cell gradient (mean of the face differences) lost 3.5 % of the uplift here
OLD_UPLIFT_SHORTFALL = 0.02


def _interface_bed(pressure_gradient_force=True):
    """Fixed uniform bed of 12 layers of 2.5 mm grains (30 mm) in 20 mm cells, 10 mm of
    water above: the bed top lies in the middle of the second cell. Darcy fluid, i = 1."""
    height = 12 * HEAVE_D
    grid = FluidGrid(radius=HEAVE_R, sample_height=height, cell_size=0.02, headroom=0.01, n_lateral=1)
    assert grid.nz == 2
    x = _column_lattice(HEAVE_R, height, HEAVE_D, gap=0.01, triangular=True)
    state = ParticleState.from_arrays(x, 0.5 * HEAVE_D, RHO_S, fixed=1)
    engine = DEMEngine(state, WallSet(), dt=2e-5, force_timestep=True)
    solver = PorousFlowSolver(grid, mode="darcy")
    model = CoupledModel(engine, grid, solver, interval=1, gradient=1.0,
                         pressure_gradient_force=pressure_gradient_force)  # fmt: skip
    model.advance(n_exchanges=UPLIFT_EXCHANGES)
    return model


def _seepage_force(model):
    """Vertical fluid force on the grains less their buoyancy [N]: drag + pressure gradient."""
    eng = model.engine
    buoyancy = -RHO_F * model.state.volume[:, None] * eng.gravity[None, :]
    return float((eng.drag + eng.f_ext - buoyancy)[:, 2].sum())


def test_bed_top_inside_a_cell_takes_the_whole_uplift():
    """1-D fixed bed whose top lies inside a cell: each cell's gradient is its own Darcy
    gradient -(beta_c / n_c^2) U, and the fluid's momentum balance of the column then gives
    the grains drag + pressure-gradient force = p_in A, all the head lost across the bed.

    The mixed cell holds grains at its homogenised porosity (0.81 against the bed's 0.61);
    their drag and the fluid's resistance there are the mixed cell's, so its own Darcy
    gradient (not the packed soil's) is what balances them (docs/fluid.md section 2.5). The
    old cell gradient, the mean of the two face differences, under-reads the soil cell and
    over-reads the mixed one, and loses 3.5 % of the uplift: the denser soil cell holds more
    solid per unit of the gradient it under-reads."""
    model = _interface_bed()
    grid, f = model.grid, model.fields
    p_in = model.last.inlet_pressure
    n_c, beta_c = model.porosity[0, 0], model.cell_beta[0, 0]
    assert 0.5 < n_c[0] < 0.7 and n_c[1] > n_c[0] + 0.1  # a soil cell (n = 0.615) and a mixed cell
    u = f.superficial_velocity[0, 0, :, 2]
    expected = -beta_c / n_c**2 * u
    np.testing.assert_allclose(f.pressure_gradient[0, 0, :, 2], expected, rtol=1e-10)
    uplift = p_in * grid.container_area
    assert _seepage_force(model) == pytest.approx(uplift, rel=UPLIFT_TOL)
    # the whole p_in falls across the two cells, both with grains
    assert np.sum(-f.pressure_gradient[0, 0, :, 2] * grid.inside_volume[0, 0]) == pytest.approx(
        uplift, rel=UPLIFT_TOL)
    # the old method: mean of the two face differences, from the same pressures
    p = np.concatenate([[p_in], f.pressure[0, 0], [0.0]])
    d = np.array([0.5, 1.0, 0.5]) * grid.cell_size
    face = np.diff(p) / d
    old = 0.5 * (face[:-1] + face[1:])
    solid = np.array([scatter_to_cells(model.weights, model.state.volume)[0, 0, k] for k in range(2)])
    old_uplift = float(np.sum(-old * solid)) + float(model.engine.drag[:, 2].sum())
    assert old_uplift < (1.0 - OLD_UPLIFT_SHORTFALL) * uplift


def test_bed_top_inside_a_cell_without_pressure_gradient_force():
    """The same bed with the variant: the grains take the drag alone, sum_c n_c (-grad p'_c) V_c,
    i.e. n i rho_f g per unit volume where the bed is uniform."""
    model = _interface_bed(pressure_gradient_force=False)
    f, grid = model.fields, model.grid
    drag_expected = float(np.sum(model.porosity[0, 0] * -f.pressure_gradient[0, 0, :, 2] * grid.inside_volume[0, 0]))
    assert _seepage_force(model) == pytest.approx(drag_expected, rel=UPLIFT_TOL)
    assert _seepage_force(model) < 0.8 * model.last.inlet_pressure * grid.container_area


# ----------------------------------------------------------------------------- balance
def test_drag_reaction_identity_with_moving_grains():
    """sum_c V_c beta_c (u_c - vbar_c) = sum_g beta_g (u_g - v_g) with the exchange's weights,
    for mobile grains spanning several cells (polyhedron), to round-off."""
    grid = FluidGrid(radius=0.01, sample_height=0.02, cell_size=5e-3, headroom=0.01)
    rng = np.random.default_rng(11)
    x = _column_lattice(0.01, 0.02, 2e-3, gap=0.3)
    x[:, :2] += rng.uniform(-1e-4, 1e-4, (len(x), 2))
    state = ParticleState.from_arrays(x, 1e-3, RHO_S, v=rng.normal(0, 0.01, x.shape))
    engine = DEMEngine(state, WallSet.container(0.02), LinearContactModel(effective_modulus=1e7),
                       dt=2e-6)  # fmt: skip
    model = CoupledModel(engine, grid, interval=10, gradient=0.5, method="polyhedron")
    model.advance(n_exchanges=20)
    beta, v = engine.drag_beta.copy(), state.v.copy()
    d = model.exchange()
    assert d.n_removed == 0
    expected = (beta[:, None] * (engine.fluid_u - v)).sum(axis=0)
    np.testing.assert_allclose(d.reaction, expected, rtol=0, atol=ROUND_OFF * np.abs(expected).max())
    assert np.abs(d.grain_drag[2]) > 0


# ----------------------------------------------------------------------------- erosion
def test_eroded_grains_are_booked_and_mass_is_conserved():
    """Fine grains lifted through the outlet by a strong upward flow are removed and booked
    per fraction; grains in the domain + eroded = initial (count, ids and mass, exactly)."""
    grid = FluidGrid(radius=5e-3, sample_height=0.01, cell_size=5e-3, headroom=0.005)
    coarse = _column_lattice(5e-3, 3e-3, 3e-3, gap=0.1)  # one fixed layer on the bottom
    # fines on a loose lattice above the coarse layer, 0.6-0.8 mm, 1.2 mm apart
    fx = np.arange(-1.8e-3, 1.9e-3, 1.2e-3)
    fz = np.arange(5.0e-3, grid.z_outlet - 1.0e-3, 1.2e-3)
    fine = np.array([(a, b, c) for c in fz for a in fx for b in fx if math.hypot(a, b) < 4e-3])
    n_fine = len(fine)
    x = np.vstack([coarse, fine])
    radius = np.r_[np.full(len(coarse), 1.5e-3), np.where(np.arange(n_fine) % 2, 0.3e-3, 0.4e-3)]
    fraction = np.r_[np.zeros(len(coarse), int), np.where(np.arange(n_fine) % 2, 2, 1)]
    fixed = np.r_[np.ones(len(coarse), int), np.zeros(n_fine, int)]
    state = ParticleState.from_arrays(x, radius, RHO_S, fraction=fraction, fixed=fixed)
    ids0, mass0 = state.ids.copy(), state.mass.copy()
    engine = DEMEngine(state, WallSet.container(0.01), LinearContactModel(effective_modulus=1e7),
                       dt=2e-6, skin=5e-4)  # fmt: skip
    model = CoupledModel(engine, grid, interval=10, gradient=3.0, method="polyhedron")
    seen = []

    def check(m):
        s = m.state
        assert s.n + m.eroded.count == len(ids0)
        seen.append(s.n)

    model.advance(0.06, callback=check)
    model.exchange()
    er = model.eroded
    assert er.count > n_fine // 2  # most fines left
    assert model.state.n + er.count == len(ids0)
    assert 0 not in er.count_by_fraction()  # the fixed coarse grains stayed
    assert sum(er.count_by_fraction().values()) == er.count
    # ids: disjoint and together the initial set
    assert set(er.ids.tolist()).isdisjoint(model.state.ids.tolist())
    assert sorted(er.ids.tolist() + model.state.ids.tolist()) == ids0.tolist()
    # mass: per grain identical numbers, so the exactly rounded sums agree exactly
    assert math.fsum(er.mass.tolist() + model.state.mass.tolist()) == math.fsum(mass0.tolist())
    by_fraction = er.mass_by_fraction()
    for k, mk in by_fraction.items():
        assert mk == math.fsum(mass0[np.isin(ids0, er.ids) & (fraction == k)].tolist())
    # the mapping buffers follow the grain count
    assert model.weights.n_grains == model.state.n
    assert engine.fluid_u.shape == (model.state.n, 3)
    assert seen == sorted(seen, reverse=True) and model.state.n <= seen[-1]


# ----------------------------------------------------------------- free fines in a fixed bed
FLOAT_D_COARSE, FLOAT_D_FINE = 2.5e-3, 0.25e-3  # the seed's size ratio of 10
#: the coupled model's water against the flotation module's once the drag coefficient has
#: converged (10 exchanges: u / w - 1 = 1.3e-4 there, rising 5e-6 an exchange as the fines move)
FLOAT_RTOL = 1e-3
#: exchanges to the converged drag coefficient, then the exchanges the fines are watched over
FLOAT_SETTLE_EXCHANGES, FLOAT_WATCH_EXCHANGES = 10, 10
#: the fines' acceleration against the force balance at their mean velocity over the watch
#: (measured: 0.05-0.25 % at 0.8, 0.97, 1.03 and 1.2 x the flotation gradient)
FLOAT_ACCEL_RTOL = 0.01
#: how far from the flotation gradient the fines' velocity must already point its way: the
#: first exchange, at the still-water drag coefficient, overshoots the flow and lifts them
#: (at 0.97 x they still rise after 20 exchanges, slowing at the balance's rate)
FLOAT_SIGN_MARGIN = 0.1
#: DEM step [s]: below the fines' critical step with the heave bed's contacts (1.66e-6 s)
FLOAT_DT = 1e-6


def _free_fines_in_a_fixed_bed(ratio):
    """Fixed columns of 2.5 mm grains (the heave bed, one fluid cell over the bed, so every
    grain sees its porosity) with free 0.25 mm fines at rest in the column gaps, at their
    neck heights, touching nothing; loaded at ``ratio`` x the fines' flotation gradient
    (erodem.coupling.flotation) from the first exchange. Returns the model once its drag
    coefficient has converged, the flotation gradient, the bed's porosity and the fines' mask."""
    from erodem.coupling.flotation import flotation_gradient

    height = HEAVE_LAYERS * FLOAT_D_COARSE
    grid = FluidGrid(radius=HEAVE_R, sample_height=height, cell_size=height, headroom=0.0, n_lateral=1)
    coarse = _column_lattice(HEAVE_R, height, FLOAT_D_COARSE, gap=0.01, triangular=True)
    s = FLOAT_D_COARSE * 1.01
    holes = coarse[coarse[:, 2] == coarse[0, 2]][:, :2] + s * np.array([0.5, math.sqrt(3.0) / 6.0])
    holes = holes[np.hypot(holes[:, 0], holes[:, 1]) < HEAVE_R - 1.5 * FLOAT_D_COARSE]
    fines = np.array([(p, q, k * FLOAT_D_COARSE) for k in range(1, HEAVE_LAYERS) for p, q in holes])
    x = np.vstack([coarse, fines])
    radius = np.r_[np.full(len(coarse), 0.5 * FLOAT_D_COARSE), np.full(len(fines), 0.5 * FLOAT_D_FINE)]
    fixed = np.r_[np.ones(len(coarse), int), np.zeros(len(fines), int)]
    state = ParticleState.from_arrays(x, radius, RHO_S, friction=0.5, fixed=fixed)
    engine = DEMEngine(state, WallSet.container(2 * HEAVE_R, friction=0.0),
                       LinearContactModel(effective_modulus=1e7), dt=FLOAT_DT, local_damping=0.0)
    volume = grid.container_area * height
    n = 1.0 - float(state.volume.sum()) / volume
    i_float = flotation_gradient(0.5 * FLOAT_D_FINE, radius, n, specific_gravity=RHO_S / RHO_F,
                                 fluid_density=RHO_F, fluid_viscosity=MU_F, gravity=G)
    model = CoupledModel(engine, grid, PorousFlowSolver(grid, mode="darcy"), interval=HEAVE_INTERVAL,
                         gradient=ratio * i_float)
    model.advance(FLOAT_SETTLE_EXCHANGES * HEAVE_INTERVAL * FLOAT_DT)
    return model, i_float, n, fixed == 0


@pytest.mark.parametrize("ratio", [0.8, 0.97, 1.03, 1.2])
def test_free_fines_in_a_fixed_bed_float_at_the_flotation_gradient(ratio):
    """The coupled model shares the seepage force as erodem.coupling.flotation says: at its
    first exchange the water's slip through a fixed bed of grains ten times the fines' size is
    the module's, each fine's pressure-gradient force and buoyancy is its volume's, so its
    net force is the module's balance, and the free fines sink below their flotation
    gradient and rise above it. That gradient is a fraction of the bed's Terzaghi gradient:
    the fines take most of the drag per unit of their volume."""
    from erodem.coupling.flotation import bed_slip

    model, i_float, n, free = _free_fines_in_a_fixed_bed(ratio)
    eng, state = model.engine, model.state
    i = ratio * i_float
    assert free.sum() > 100 and i_float < 0.8 * (RHO_S / RHO_F - 1.0) * (1.0 - n)
    assert model.porosity[0, 0, 0] == pytest.approx(n, rel=1e-12)
    assert np.all(eng.fluid_n[free] == model.porosity[0, 0, 0])
    radius = np.asarray(state.radius)
    w = bed_slip(i, radius, n, fluid_density=RHO_F, fluid_viscosity=MU_F, gravity=G)
    u = np.asarray(eng.fluid_u)[free]
    assert np.allclose(u[:, 2], w, rtol=FLOAT_RTOL) and np.allclose(u[:, :2], 0.0, atol=1e-9 * w)
    r = 0.5 * FLOAT_D_FINE
    v_p = 4.0 / 3.0 * math.pi * r ** 3
    static = np.asarray(eng.f_ext)[free, 2]  # the pressure-gradient force and buoyancy [N]
    assert np.allclose(static, v_p * (i + 1.0) * RHO_F * G, rtol=FLOAT_RTOL)
    # at rest the fine's net force is the module's balance: zero at ratio 1
    at_rest = static[0] + di_felice_drag(0.0, 0.0, w, n, r, RHO_F, MU_F)[2] - v_p * RHO_S * G
    assert np.sign(at_rest) == np.sign(ratio - 1.0)
    # and the fines move off at that balance, their drag taken at their own slip u - v
    v0 = np.asarray(state.v)[free, 2].copy()
    dt = FLOAT_WATCH_EXCHANGES * HEAVE_INTERVAL * FLOAT_DT
    model.advance(dt)
    v1 = np.asarray(state.v)[free, 2]
    if abs(ratio - 1.0) >= FLOAT_SIGN_MARGIN:
        assert np.all(np.sign(v1) == np.sign(ratio - 1.0))
    slip = float(u[0, 2] - 0.5 * (v0[0] + v1[0]))
    force = static[0] + di_felice_drag(0.0, 0.0, slip, n, r, RHO_F, MU_F)[2] - v_p * RHO_S * G
    assert (v1[0] - v0[0]) / dt == pytest.approx(force / (RHO_S * v_p), rel=FLOAT_ACCEL_RTOL)
