r"""Fluid drag on a grain: the registry of drag laws, Di Felice (1994) with the Dallavalle
drag coefficient, and the null law.

Every drag law is a pointwise ``@njit`` function of the same local quantities,
``law(wx, wy, wz, porosity, radius, rho_f, mu_f) -> (fx, fy, fz, beta)``, registered by
name in :data:`DRAG_LAWS` (:func:`register_drag_law`); the scenario key ``coupling.drag``
takes one of those names. The DEM kernels are compiled with the chosen law in place
(:func:`erodem.integrate.leapfrog.step_kernels`), so no kernel tests a flag: "no drag"
is the law :func:`no_drag`, which returns zero.

Di Felice:

.. math::
    \mathbf f_d = \tfrac12 C_d \rho_f \pi r^2 n^2 |\mathbf w| \mathbf w \, n^{-\chi},
    \quad \mathbf w = \mathbf u - \mathbf v,
    \quad C_d = \left(0.63 + \frac{4.8}{\sqrt{Re_p}}\right)^2,
    \quad Re_p = \frac{2 r \rho_f n |\mathbf w|}{\mu_f},
    \quad \chi = 3.7 - 0.65 \exp\left(-\frac{(1.5 - \log_{10} Re_p)^2}{2}\right),

with **u** the interstitial fluid velocity and n the porosity at the grain, **v**
the grain velocity (slip fluid minus grain, so the drag pushes grains along the
seepage; SPEC section 4 corrects the model paper's typesetting). The
Re_p -> 0 limit is taken without dividing by |w|: C_d |w| is evaluated as
(0.63 sqrt|w| + 4.8 sqrt(mu_f / (2 r rho_f n)))^2.

References: Di Felice R. (1994), Int. J. Multiphase Flow 20(1):153-159,
doi:10.1016/0301-9322(94)90011-6; Dallavalle J.M. (1948), Micromeritics, Pitman.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

#: Dallavalle coefficients, C_d = (DALLAVALLE_A + DALLAVALLE_B / sqrt(Re))^2
DALLAVALLE_A = 0.63
DALLAVALLE_B = 4.8
#: Di Felice exponent chi = CHI_0 - CHI_1 exp(-(CHI_LOGRE - log10 Re)^2 / 2)
CHI_0 = 3.7
CHI_1 = 0.65
CHI_LOGRE = 1.5

#: How often the DEM evaluates the drag law (``coupling.drag_update``; docs/fluid.md section
#: 11): ``"exchange"`` at the exchange's first step, each grain's coefficient then held with
#: its current velocity until the next exchange; ``"step"`` every step
DRAG_UPDATES = ("exchange", "step")
#: the default since 2026-12-23: within the replicate scatter of the every-step law on the
#: quick default's bulk series, x1.15 on its run and x1.7 on the prototype's exchange loop
#: (benchmarks/RESULTS.md, "The drag coefficient held over the exchange")
DEFAULT_DRAG_UPDATE = "exchange"

#: drag laws by name (:func:`register_drag_law`, at the end of this module); the closed set
#: of ``coupling.drag``
DRAG_LAWS: dict[str, DragLaw] = {}


@njit(inline="always", cache=True)
def particle_reynolds(speed, porosity, radius, rho_f, mu_f):
    """Re_p = 2 r rho_f n |w| / mu_f [-] (superficial slip)."""
    return 2.0 * radius * rho_f * porosity * speed / mu_f


@njit(inline="always", cache=True)
def dallavalle_cd(re):
    """C_d = (0.63 + 4.8/sqrt(Re_p))^2 [-]; Re_p > 0."""
    a = DALLAVALLE_A + DALLAVALLE_B / math.sqrt(re)
    return a * a


@njit(inline="always", cache=True)
def di_felice_chi(re):
    """Di Felice voidage exponent chi(Re_p) [-]; tends to 3.7 as Re_p -> 0."""
    if re <= 0.0:
        return CHI_0
    t = CHI_LOGRE - math.log10(re)
    return CHI_0 - CHI_1 * math.exp(-0.5 * t * t)


@njit(inline="always", cache=True)
def di_felice_drag(wx, wy, wz, porosity, radius, rho_f, mu_f):
    """Drag force [N] on a grain of radius [m] for slip w = u - v [m s-1].

    Returns (fx, fy, fz, beta) with beta = |f_d| / |w| [kg s-1] the grain's
    linearised drag coefficient (what the fluid solver treats implicitly).
    """
    speed = math.sqrt(wx * wx + wy * wy + wz * wz)
    re = particle_reynolds(speed, porosity, radius, rho_f, mu_f)
    chi = di_felice_chi(re)
    root = DALLAVALLE_A * math.sqrt(speed) + DALLAVALLE_B * math.sqrt(
        mu_f / (2.0 * radius * rho_f * porosity)
    )
    cd_speed = root * root  # = C_d |w|, finite as |w| -> 0
    beta = 0.5 * cd_speed * rho_f * math.pi * radius * radius * porosity ** (2.0 - chi)
    return beta * wx, beta * wy, beta * wz, beta


@njit(inline="always", cache=True)
def no_drag(wx, wy, wz, porosity, radius, rho_f, mu_f):
    """The null drag law: no force, beta = 0 (pressure-gradient force and buoyancy only)."""
    return 0.0, 0.0, 0.0, 0.0


# ----------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class DragLaw:
    """A registered drag law.

    Attributes
    ----------
    name : str
        Its name in scenarios (``coupling.drag``).
    force : numba dispatcher
        ``force(wx, wy, wz, porosity, radius, rho_f, mu_f) -> (fx, fy, fz, beta)``: the
        drag [N] on a grain of ``radius`` [m] at porosity [-] for slip w = u - v [m s-1],
        fluid density [kg m-3] and viscosity [Pa s], and beta = |f_d| / |w| [kg s-1].
        Compiled with ``inline="always"``.
    description : str
        One line, with the reference.
    """

    name: str
    force: object
    description: str


def register_drag_law(name: str, force, description: str) -> DragLaw:
    """Register ``force`` (see :class:`DragLaw`) as the drag law ``name``."""
    if not name.isidentifier():
        raise ValueError(f"drag law name {name!r}: must be an identifier (it names compiled kernels)")
    if name in DRAG_LAWS:
        raise ValueError(f"a drag law named {name!r} is already registered")
    law = DragLaw(name, force, description)
    DRAG_LAWS[name] = law
    return law


def drag_law(name: str) -> DragLaw:
    """The registered law ``name``; ``ValueError`` naming the allowed ones otherwise."""
    try:
        return DRAG_LAWS[name]
    except KeyError:
        raise ValueError(f"drag = {name!r}: allowed drag laws are {', '.join(map(repr, DRAG_LAWS))}") from None


register_drag_law("di_felice", di_felice_drag,
                  "Di Felice (1994) with the Dallavalle C_d, doi:10.1016/0301-9322(94)90011-6")
register_drag_law("none", no_drag, "no drag (pressure-gradient force and buoyancy only)")
