"""The storage term dn/dt and its two explicit-coupling instabilities (docs/fluid.md section 8).

A 1-D column of porosity 0.1 whose solid moves freely in each cell under the pressure-gradient
force, with dn/dt from the solid flux: the loop "solid motion -> dn/dt -> p' -> force -> solid
motion" that every exchange closes. Taken explicitly (the pressure of this exchange from the
motion of the last) it diverges

* in transient mode at any drag: the water the solid displaces must be accelerated, an added
  mass ``rho_f (1 - n) / n`` per unit solid volume, 3.4 x the solid's here (the partitioned
  fluid-structure coupling's added-mass instability, independent of the step);
* in Darcy mode where the squeeze gain ``G = (1 - n) beta dt_f / (n^2 rho_s)`` exceeds ~2;

with the solid's implicit response in the pressure equation it stays bounded in both, and a
steady state is unchanged.
"""

import numpy as np
import pytest

from erodem.fluid.grid import FluidGrid
from erodem.fluid.solver import PorousFlowSolver

H = 5e-3  # cell [m]
DT = 2e-5  # fluid step [s]
RHO_S = 2650.0  # grain density [kg m-3]
N0 = 0.1  # porosity [-]
LAYERS = 10
KICK = 1e-3  # initial solid velocity in one cell [m s-1]
STEPS = 60


def _free_solid_column(gain, implicit, mode):
    """Largest solid speed per step [m s-1]; ``None`` if the porosity left (0, 1] (diverged)."""
    g = FluidGrid(radius=H / 2, sample_height=LAYERS * H, cell_size=H, headroom=0.0)
    beta = gain * N0**2 * RHO_S / ((1.0 - N0) * DT)
    solver = PorousFlowSolver(g, mode=mode)
    n = np.full(g.shape, N0)
    solver.set_porosity(n)
    b = np.full(g.shape, beta)
    w = np.zeros(g.nz)
    area = g.inside_volume[0, 0, 0] / H
    speeds = []
    for step in range(STEPS):
        if step == 1:  # the first exchange at rest (as a run starts), then the kick
            w[LAYERS // 2] = KICK
        flux = np.zeros(g.nz + 1)  # solid volume flux through the z faces, none at the ends
        flux[1:-1] = (1.0 - N0) * area * 0.5 * (w[:-1] + w[1:])
        n = n + (DT * (flux[1:] - flux[:-1]) / g.inside_volume[0, 0, :])[None, None, :]
        try:
            f = solver.step(DT, porosity=n, beta=b, inlet_pressure=0.0,
                            solid_response=0.5 * DT / RHO_S if implicit else 0.0)
        except ValueError:
            return None
        w = w - DT * f.pressure_gradient[0, 0, :, 2] / RHO_S
        speeds.append(float(np.abs(w).max()))
    return speeds


@pytest.mark.parametrize("mode", ["transient", "darcy"])
@pytest.mark.parametrize("gain", [0.02, 1.0, 10.0, 100.0])
def test_implicit_storage_stays_bounded(gain, mode):
    speeds = _free_solid_column(gain, implicit=True, mode=mode)
    assert speeds is not None
    assert max(speeds) <= 2.0 * KICK  # measured: 1.0-1.53 x the kick, the most at G = 100
    assert speeds[-1] <= KICK  # measured: 0.49-0.67 x after 60 steps


@pytest.mark.parametrize("gain", [0.02, 1.0])
def test_explicit_storage_diverges_in_transient_mode_by_added_mass(gain):
    assert _free_solid_column(gain, implicit=False, mode="transient") is None


def test_explicit_storage_in_darcy_mode_diverges_only_above_the_squeeze_gain():
    stable = _free_solid_column(1.0, implicit=False, mode="darcy")
    assert stable is not None and stable[-1] < KICK
    assert _free_solid_column(10.0, implicit=False, mode="darcy") is None


@pytest.mark.parametrize("mode", ["transient", "darcy"])
def test_implicit_response_leaves_a_steady_state_unchanged(mode):
    g = FluidGrid(radius=0.01, sample_height=0.04, cell_size=0.005, headroom=0.01)
    rng = np.random.default_rng(4)
    n = np.where(g.active, rng.uniform(0.2, 0.6, g.shape), 1.0)
    beta = np.where(g.active, rng.uniform(1e5, 1e7, g.shape), 0.0)
    fields = {}
    for s in (0.0, 0.5 * DT / RHO_S):
        solver = PorousFlowSolver(g, mode=mode)
        solver.set_porosity(n)
        for _ in range(2000):
            f = solver.step(DT, porosity=n, beta=beta, inlet_pressure=100.0, solid_response=s)
        fields[s] = f
    a, b = fields.values()
    # both converged to 1e-10 of the head; the response changes the way there, not the end
    assert np.allclose(a.pressure, b.pressure, rtol=0.0, atol=1e-10 * 100.0)
    assert b.outlet_flux == pytest.approx(a.outlet_flux, rel=1e-10)
    # and the fluid's global balance still holds with the response on
    assert b.inlet_flux == pytest.approx(b.outlet_flux + b.storage_rate, rel=1e-12)
