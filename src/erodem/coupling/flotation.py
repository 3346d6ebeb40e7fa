r"""The seepage gradient that lifts a grain touching nothing: how a bed's seepage force is
shared among its grains.

In a fixed bed under an upward gradient i the water's excess pressure falls by i rho_f g per
metre, and the grains carry that force, V i rho_f g on a volume V of bed. Erodem's coupling
(SPEC section 4, docs/fluid.md) splits it in two:

- the pressure-gradient force, V_p i rho_f g on a grain of volume V_p: shared by **volume**,
  (1 - n) V i rho_f g in all;
- the drag, beta(r, n, w) w on a grain of radius r at the slip w: shared as the drag law
  shares it, n V i rho_f g in all (the fluid's momentum balance, -n grad p' = the drag per
  unit volume). At low particle Reynolds numbers Di Felice's beta goes as r, so each grain's
  drag per unit of its volume goes as 1 / r^2: **a fine takes far more than its volume's share**.

A grain touching nothing is lifted where its share exceeds its buoyant weight,
V_p (rho_s - rho_f) g:

.. math::
    V_p \, i \rho_f g + \beta(r) w(i) = V_p (\rho_s - \rho_f) g,
    \qquad \sum_j \beta(r_j) w = n V i \rho_f g,

with w the interstitial slip, the same for every grain of a bed of uniform porosity n. In a
bed of one size every grain takes V_p / ((1 - n) V) of the force and this is Terzaghi's
(G_s - 1)(1 - n) whatever the drag law. In a gap-graded soil the fines take most of the drag
(96 % of it in the seed experiment's element, whose fines are 20 % of the solids), so a fine
that carries no effective stress floats at a fraction of Terzaghi's gradient: 0.42 for the
element's 0.5 mm fines, 0.95 for its 1.0 mm ones, against 1.24 (docs/soil-element.md, (d)).
Without the pressure-gradient force (``coupling.pressure_gradient_force = false``) the drag
alone carries n V i rho_f g, and a uniform bed floats at (G_s - 1)(1 - n) / n, as the coupled
heave does (tests/verification/test_coupling.py).

This is a bound for the model's fines, not a prediction of the soil's: a fine wedged between
coarse grains carries part of the effective stress (alpha, erodem.specimen.stress) and needs
more; the local porosity around a fine varies, and with it its drag (n^(1 - chi)).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.optimize import brentq

from erodem.coupling.drag import drag_law
from erodem.units import (
    QUARTZ_DENSITY_KG_M3,
    STANDARD_GRAVITY_M_S2,
    WATER_DENSITY_KG_M3,
    WATER_VISCOSITY_PA_S,
)

#: quartz in water [-], the study's and the seed's G_s
QUARTZ_SPECIFIC_GRAVITY = QUARTZ_DENSITY_KG_M3 / WATER_DENSITY_KG_M3

#: the search for the slip that carries a gradient's force: the first upper end [m s-1], the
#: factor it widens by, and the largest [m s-1] (the drag is zero at zero slip)
SLIP_START, SLIP_WIDEN, SLIP_MAX = 1e-9, 10.0, 1e3
#: the largest gradient searched for a grain's lift-off [-]
MAX_GRADIENT = 100.0
#: the gradient the fines' share of the drag is read at [-]: within the range where fines
#: float; the share moves little with it while the fines' Re_p stays near or below 1
DRAG_SHARE_GRADIENT = 0.5

_BED_DRAG = {}


def _bed_drag_kernel(name: str):
    """``total(w, radii, n, rho_f, mu_f)``: the summed drag [N] on grains of ``radii`` [m]
    at slip ``w`` [m s-1] under the registered law ``name`` (compiled once a process)."""
    if name not in _BED_DRAG:
        force = drag_law(name).force

        @njit
        def total(w, radii, porosity, rho_f, mu_f):
            s = 0.0
            for r in radii:
                s += force(0.0, 0.0, w, porosity, r, rho_f, mu_f)[2]
            return s

        _BED_DRAG[name] = total
    return _BED_DRAG[name]


def _upper_slip(below, limit_message: str) -> float:
    """The first slip of SLIP_START x SLIP_WIDEN^k [m s-1] at which ``below(w)`` is False:
    the upper end of a root's bracket (zero slip is the lower); ValueError past SLIP_MAX."""
    high = SLIP_START
    while below(high):
        if high > SLIP_MAX:
            raise ValueError(limit_message)
        high *= SLIP_WIDEN
    return high


def bed_slip(gradient: float, radii, porosity: float, *, fluid_density: float = WATER_DENSITY_KG_M3,
             fluid_viscosity: float = WATER_VISCOSITY_PA_S, gravity: float = STANDARD_GRAVITY_M_S2, drag: str = "di_felice") -> float:
    """The interstitial slip w [m s-1] at which the drag on a bed of grains ``radii`` [m]
    (uniform ``porosity`` [-]) carries the gradient's n i rho_f g per unit volume of bed."""
    radii = np.ascontiguousarray(radii, dtype=np.float64)
    volume = float(np.sum(4.0 / 3.0 * math.pi * radii ** 3)) / (1.0 - porosity)
    need = porosity * gradient * fluid_density * gravity * volume
    if need <= 0.0:
        return 0.0
    total = _bed_drag_kernel(drag)

    def short(w):  # the gradient's force the drag at slip w leaves uncarried [N]
        return need - total(w, radii, porosity, fluid_density, fluid_viscosity)

    high = _upper_slip(lambda w: short(w) > 0.0,
                       f"i = {gradient:g}: the drag law {drag!r} carries it at no slip up to {SLIP_MAX:g} m/s")
    return brentq(short, 0.0, high, xtol=1e-300, rtol=1e-12)


def flotation_gradient(radius: float, radii, porosity: float, *, specific_gravity: float = QUARTZ_SPECIFIC_GRAVITY,
                       fluid_density: float = WATER_DENSITY_KG_M3, fluid_viscosity: float = WATER_VISCOSITY_PA_S, gravity: float = STANDARD_GRAVITY_M_S2,
                       drag: str = "di_felice", pressure_gradient_force: bool = True) -> float:
    """The upward gradient [-] that lifts a grain of ``radius`` [m] touching nothing in a bed of
    grains ``radii`` [m] of uniform ``porosity`` [-], under erodem's coupling (module
    docstring): its pressure-gradient force and drag equal its buoyant weight.

    ``specific_gravity`` is rho_s / rho_f [-]; the fluid's density [kg m-3], viscosity [Pa s]
    and ``gravity`` [m s-2] enter the drag. A bed of one size gives (G_s - 1)(1 - n)
    (Terzaghi) with the pressure-gradient force, (G_s - 1)(1 - n) / n without it."""
    if not 0.0 < porosity < 1.0:
        raise ValueError(f"porosity = {porosity!r}: must lie strictly between 0 and 1")
    if specific_gravity <= 1.0:
        raise ValueError(f"specific_gravity = {specific_gravity!r}: a grain that floats at i = 0 (must exceed 1)")
    if drag == "none":  # nothing carries the bed's force but the pressure-gradient force
        if not pressure_gradient_force:
            raise ValueError("drag = 'none' without the pressure-gradient force: no force lifts a grain")
        return specific_gravity - 1.0
    law = drag_law(drag).force
    radii = np.ascontiguousarray(radii, dtype=np.float64)
    total = _bed_drag_kernel(drag)
    v_p = 4.0 / 3.0 * math.pi * radius ** 3
    weight = v_p * (specific_gravity - 1.0) * fluid_density * gravity
    unit = fluid_density * gravity
    bed = porosity * unit * float(np.sum(4.0 / 3.0 * math.pi * radii ** 3)) / (1.0 - porosity)

    def gradient(w):  # the gradient whose force the bed's drag carries at slip w
        return total(w, radii, porosity, fluid_density, fluid_viscosity) / bed

    def excess(w):  # the grain's lift less its buoyant weight at slip w [N]
        lift = law(0.0, 0.0, w, porosity, radius, fluid_density, fluid_viscosity)[2]
        if pressure_gradient_force:
            lift += v_p * gradient(w) * unit
        return lift - weight

    unlifted = f"a grain of radius {radius:g} m is not lifted below i = {MAX_GRADIENT:g}"

    def below(w):  # not yet lifted at slip w (and within the gradients searched)
        if excess(w) >= 0.0:
            return False
        if gradient(w) > MAX_GRADIENT:
            raise ValueError(unlifted)
        return True

    high = _upper_slip(below, unlifted)
    return gradient(brentq(excess, 0.0, high, xtol=1e-300, rtol=1e-13))


def drag_share(share_of, radii, porosity: float, slip: float, *, fluid_density: float = WATER_DENSITY_KG_M3,
               fluid_viscosity: float = WATER_VISCOSITY_PA_S, drag: str = "di_felice") -> float:
    """The share [-] of a bed's drag at ``slip`` [m s-1] on the grains where ``share_of`` (a
    boolean mask over ``radii`` [m]) is true."""
    radii = np.ascontiguousarray(radii, dtype=np.float64)
    mask = np.asarray(share_of, bool)
    total = _bed_drag_kernel(drag)
    whole = total(slip, radii, porosity, fluid_density, fluid_viscosity)
    return total(slip, np.ascontiguousarray(radii[mask]), porosity, fluid_density, fluid_viscosity) / whole


def free_fines(radii, fine, porosity: float, *, specific_gravity: float = QUARTZ_SPECIFIC_GRAVITY,
               at_gradient: float = DRAG_SHARE_GRADIENT, fluid_density: float = WATER_DENSITY_KG_M3,
               fluid_viscosity: float = WATER_VISCOSITY_PA_S, gravity: float = STANDARD_GRAVITY_M_S2,
               drag: str = "di_felice", pressure_gradient_force: bool = True) -> dict:
    """What the seepage force does to a bed's fines touching nothing (``fine``: a boolean mask
    over ``radii`` [m]): ``fines_drag_share`` at ``at_gradient`` (a share of the bed's drag),
    ``free_fine_gradient_smallest`` and ``_largest`` (where its smallest and largest fine
    float, :func:`flotation_gradient`) and their diameters [m], with the coupling they hold
    for (``drag``, ``pressure_gradient_force``; the run's defaults unless given)."""
    radii = np.asarray(radii, float)
    fine = np.asarray(fine, bool)
    if not fine.any():
        raise ValueError("free_fines: the mask selects no grain")
    fluid = {"fluid_density": fluid_density, "fluid_viscosity": fluid_viscosity}
    slip = bed_slip(at_gradient, radii, porosity, gravity=gravity, drag=drag, **fluid)
    smallest, largest = float(radii[fine].min()), float(radii[fine].max())

    def floats_at(r):
        return flotation_gradient(r, radii, porosity, specific_gravity=specific_gravity, gravity=gravity,
                                  drag=drag, pressure_gradient_force=pressure_gradient_force, **fluid)

    return {"fines_drag_share": drag_share(fine, radii, porosity, slip, drag=drag, **fluid),
            "free_fine_gradient_smallest": floats_at(smallest),
            "free_fine_gradient_largest": floats_at(largest),
            "free_fine_diameter_smallest_m": 2.0 * smallest,
            "free_fine_diameter_largest_m": 2.0 * largest,
            "drag": drag, "pressure_gradient_force": pressure_gradient_force}


def specimen_free_fines(specimen, stress, **coupling) -> dict | None:
    """:func:`free_fines` of the specimen's fines (the fractions
    ``stress.fines`` names), at its measured porosity and G_s, under ``coupling`` (``drag``,
    ``pressure_gradient_force``: the run's defaults unless given); None without fines."""
    names = list(specimen.spec.grading.names)
    fine = np.isin(np.asarray(specimen.state.fraction), [k for k, n in enumerate(names) if n in stress.fines])
    if not fine.any() or fine.all():
        return None
    return free_fines(np.asarray(specimen.state.radius, float), fine, stress.porosity,
                      specific_gravity=stress.specific_gravity, **coupling)
