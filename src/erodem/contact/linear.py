r"""Linear contact model (PFC "linear" model) for ball-ball and ball-wall contacts.

Sign conventions (see ``docs/dem.md``): for a contact between grain *i* and
partner *j* (another grain or a wall), the unit normal :math:`\hat n` points
from *i* towards *j*; the overlap :math:`\delta = (r_i + r_j) - d > 0` (ball-wall:
:math:`\delta = r_i - d_{wall}`). The relative velocity of *i* with respect to *j*
at the contact point is

.. math::
    \mathbf v_r = (\mathbf v_i + \boldsymbol\omega_i \times a_i \hat n)
                - (\mathbf v_j - \boldsymbol\omega_j \times a_j \hat n),
    \qquad a_k = r_k - \delta/2 .

Force on *i*:

.. math::
    \mathbf F_i = -(k_n \delta + c_n v_{r,n})\,\hat n + \mathbf F_s + \mathbf F_s^d ,

where the shear spring force is incremental with history,
:math:`\mathbf F_s \leftarrow \mathrm{rot}(\mathbf F_s) - k_s \mathbf v_{r,t}\,\Delta t`,
limited by Coulomb, :math:`|\mathbf F_s| \le \mu k_n \delta`, and the shear
dashpot :math:`\mathbf F_s^d = -c_s \mathbf v_{r,t}` acts only while not sliding.
The partner gets :math:`-\mathbf F_i`. Moments: :math:`a_i \hat n \times \mathbf F_t`
on *i* and :math:`a_j \hat n \times \mathbf F_t` on *j* (same sign), with
:math:`\mathbf F_t` the total tangential force.

Stiffness (SPEC section 1): deformability method
:math:`k_n = E^* \pi \bar r^2 / L` with :math:`\bar r=\min(r_i, r_j)`,
:math:`L = r_i + r_j` (ball-ball) or :math:`\bar r = r, L = r` (ball-wall), and
:math:`k_s = k_n/\kappa^*`; or per-grain springs in series, :math:`1/k = 1/k_a + 1/k_b`.
Dashpots: :math:`c = 2\beta\sqrt{m^* k}` with :math:`m^* = m_i m_j/(m_i+m_j)`
(:math:`m^* = m_i` against a wall).

Reference: Itasca, PFC 6/7 documentation, "Linear Model"; Cundall & Strack (1979),
Geotechnique 29(1):47-65, doi:10.1680/geot.1979.29.1.47.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from erodem.units import DEFAULT_EFFECTIVE_MODULUS_PA, DEFAULT_STIFFNESS_RATIO

#: slots of :meth:`LinearContactModel.kernel_params` (what the kernels read)
P_MODULUS = 0  # E* [Pa]
P_RATIO = 1  # kappa* [-]
P_BETA_N = 2  # normal damping ratio [-]
P_BETA_S = 3  # shear damping ratio [-]
P_WALL_KN = 4  # wall normal spring [N m-1] (series)
P_WALL_KS = 5  # wall shear spring [N m-1] (series)
#: relative size of (F_s . n)^2 below which rotating the history into the new
#: tangent plane needs no magnitude correction (it would change F_s by < 1e-16)
ROTATION_RESCALE_EPS = 1.0e-16


@dataclass(frozen=True)
class LinearContactModel:
    """Parameters of the linear contact model (immutable).

    Parameters
    ----------
    effective_modulus : float
        E* [Pa] of the deformability method.
    stiffness_ratio : float
        kappa* = k_n / k_s [-].
    normal_damping, shear_damping : float
        Critical damping ratios beta_n, beta_s of the contact dashpots [-], in [0, 1).
    stiffness_method : str
        A registered stiffness law (:data:`STIFFNESS_LAWS`): ``"deformability"``
        (default) or ``"series"``; the latter reads per-grain springs
        ``grain_normal_stiffness``/``grain_shear_stiffness`` [N m-1] and the walls'
        ``wall_normal_stiffness``/``wall_shear_stiffness``.
    """

    effective_modulus: float = DEFAULT_EFFECTIVE_MODULUS_PA
    stiffness_ratio: float = DEFAULT_STIFFNESS_RATIO
    normal_damping: float = 0.0
    shear_damping: float = 0.0
    stiffness_method: str = "deformability"
    grain_normal_stiffness: float = 0.0
    grain_shear_stiffness: float = 0.0
    wall_normal_stiffness: float = 0.0
    wall_shear_stiffness: float = 0.0

    def __post_init__(self):
        if self.stiffness_method not in STIFFNESS_LAWS:
            raise ValueError(
                f"stiffness_method = {self.stiffness_method!r}; allowed: {sorted(STIFFNESS_LAWS)}"
            )
        if self.stiffness_method == "deformability":
            if not self.effective_modulus > 0.0:
                raise ValueError(f"effective_modulus = {self.effective_modulus!r}; must be > 0 Pa")
            if not self.stiffness_ratio > 0.0:
                raise ValueError(f"stiffness_ratio = {self.stiffness_ratio!r}; must be > 0")
        else:
            for name in (
                "grain_normal_stiffness",
                "grain_shear_stiffness",
                "wall_normal_stiffness",
                "wall_shear_stiffness",
            ):
                if not getattr(self, name) > 0.0:
                    raise ValueError(f"{name} = {getattr(self, name)!r}; must be > 0 N/m")
        for name in ("normal_damping", "shear_damping"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ValueError(f"{name} = {value!r}; allowed range is [0, 1)")

    @classmethod
    def from_scenario(cls, dem) -> "LinearContactModel":
        """The model of a scenario's validated ``[dem]`` section."""
        return cls(effective_modulus=dem.effective_modulus, stiffness_ratio=dem.stiffness_ratio,
                   normal_damping=dem.normal_damping, shear_damping=dem.shear_damping)

    @property
    def stiffness_law(self) -> "StiffnessLaw":
        """The registered stiffness law of :attr:`stiffness_method`."""
        return STIFFNESS_LAWS[self.stiffness_method]

    def kernel_params(self) -> np.ndarray:
        """Parameters packed for kernels (slots ``P_*``): [E*, kappa*, beta_n, beta_s, kn_w, ks_w]."""
        return np.array(
            [
                self.effective_modulus,
                self.stiffness_ratio,
                self.normal_damping,
                self.shear_damping,
                self.wall_normal_stiffness,
                self.wall_shear_stiffness,
            ],
            dtype=np.float64,
        )

    # Python-level helpers (tests, time-step estimate) using the same kernels
    def pair_stiffness(self, r1: float, r2: float) -> tuple[float, float]:
        """(k_n, k_s) [N m-1] of a ball-ball contact between grains with default springs."""
        kn, ks = self.grain_normal_stiffness, self.grain_shear_stiffness
        return self.stiffness_law.pair(self.kernel_params(), r1, r2, kn, kn, ks, ks)

    def wall_stiffness(self, r: float) -> tuple[float, float]:
        """(k_n, k_s) [N m-1] of a ball-wall contact of a grain with default springs."""
        kn, ks = self.grain_normal_stiffness, self.grain_shear_stiffness
        return self.stiffness_law.wall(self.kernel_params(), r, kn, ks)


# ----------------------------------------------------------------- pointwise laws
@njit(inline="always", cache=True)
def series(ka, kb):
    """Springs in series: k = ka kb / (ka + kb) [N m-1]."""
    return ka * kb / (ka + kb)


@njit(inline="always", cache=True)
def deformability_pair_stiffness(params, r1, r2, kn1, kn2, ks1, ks2):
    """Deformability method, ball-ball: k_n = E* pi rmin^2 / (r1 + r2), k_s = k_n / kappa*
    [N m-1] for radii ``r1, r2`` [m] (the per-grain springs are not read)."""
    rmin = min(r1, r2)
    kn = params[P_MODULUS] * math.pi * rmin * rmin / (r1 + r2)
    return kn, kn / params[P_RATIO]


@njit(inline="always", cache=True)
def deformability_wall_stiffness(params, r, kn1, ks1):
    """Deformability method, ball-wall (r̄ = r, L = r): k_n = E* pi r, k_s = k_n / kappa* [N m-1]."""
    kn = params[P_MODULUS] * math.pi * r
    return kn, kn / params[P_RATIO]


@njit(inline="always", cache=True)
def series_pair_stiffness(params, r1, r2, kn1, kn2, ks1, ks2):
    """Springs in series, ball-ball: the grains' own springs ``kn*, ks*`` [N m-1]."""
    return series(kn1, kn2), series(ks1, ks2)


@njit(inline="always", cache=True)
def series_wall_stiffness(params, r, kn1, ks1):
    """Springs in series, ball-wall: the grain's springs with the wall's
    ``params[P_WALL_KN], params[P_WALL_KS]`` [N m-1]."""
    return series(kn1, params[P_WALL_KN]), series(ks1, params[P_WALL_KS])


@dataclass(frozen=True)
class StiffnessLaw:
    """A registered contact stiffness law.

    Attributes
    ----------
    name : str
        Its name (``LinearContactModel.stiffness_method``).
    pair : numba dispatcher
        ``pair(params, r1, r2, kn1, kn2, ks1, ks2) -> (k_n, k_s)`` [N m-1] of a ball-ball
        contact (radii [m], per-grain springs [N m-1]).
    wall : numba dispatcher
        ``wall(params, r, kn1, ks1) -> (k_n, k_s)`` [N m-1] of a ball-wall contact.
    """

    name: str
    pair: object
    wall: object


#: stiffness laws by name (the closed set of ``LinearContactModel.stiffness_method``);
#: the engine computes pair and wall stiffnesses with the chosen law once per neighbour
#: list, outside the time-step loop
STIFFNESS_LAWS: dict[str, StiffnessLaw] = {
    "deformability": StiffnessLaw("deformability", deformability_pair_stiffness,
                                  deformability_wall_stiffness),
    "series": StiffnessLaw("series", series_pair_stiffness, series_wall_stiffness),
}

#: contact models by name: the closed set of the scenario key ``dem.contact_model``
#: (each has ``from_scenario(dem)``)
CONTACT_MODELS: dict[str, type] = {"linear": LinearContactModel}


@njit(inline="always", cache=True)
def dashpot_coefficient(beta, mass_eff, k):
    """Viscous coefficient c = 2 beta sqrt(m* k) [N s m-1]."""
    return 2.0 * beta * math.sqrt(mass_eff * k)


@njit(inline="always", cache=True)
def linear_contact_force(
    nx, ny, nz, overlap, vrx, vry, vrz, kn, ks, mu, cn, cs, dt, sx, sy, sz
):
    """Force of the linear model on grain *i* and its updated shear history.

    Parameters
    ----------
    nx, ny, nz : float
        Unit normal from *i* to its partner.
    overlap : float
        delta > 0 [m].
    vrx, vry, vrz : float
        Relative velocity of *i* w.r.t. the partner at the contact point [m s-1].
    kn, ks : float
        Normal and shear stiffness [N m-1].
    mu : float
        Friction coefficient [-].
    cn, cs : float
        Normal and shear dashpot coefficients [N s m-1].
    dt : float
        Time step [s].
    sx, sy, sz : float
        Shear spring force on *i* from the previous step [N] (history).

    Returns
    -------
    fx, fy, fz : float
        Total contact force on *i* [N].
    tx, ty, tz : float
        n x F_t, the moment per unit lever arm [N] (moment on *i* = a_i * this).
    fn : float
        Normal force magnitude k_n delta + c_n v_n (compressive positive) [N].
    sx, sy, sz : float
        Updated shear spring force (the new history) [N].
    """
    vn = vrx * nx + vry * ny + vrz * nz
    fn = kn * overlap + cn * vn
    # rotate the history into the current tangent plane, keeping its magnitude
    s_old2 = sx * sx + sy * sy + sz * sz
    sn = sx * nx + sy * ny + sz * nz
    sx -= sn * nx
    sy -= sn * ny
    sz -= sn * nz
    s_new2 = sx * sx + sy * sy + sz * sz
    # restore the magnitude; skipped when the change is below rounding
    # (scale - 1 ~ sn^2 / (2 |s|^2) < 1e-16), which saves a sqrt and a division
    if sn * sn > ROTATION_RESCALE_EPS * s_new2 and s_new2 > 0.0:
        scale = math.sqrt(s_old2 / s_new2)
        sx *= scale
        sy *= scale
        sz *= scale
    # incremental shear displacement
    vtx = vrx - vn * nx
    vty = vry - vn * ny
    vtz = vrz - vn * nz
    sx -= ks * vtx * dt
    sy -= ks * vty * dt
    sz -= ks * vtz * dt
    # Coulomb slip on the spring force
    fs_max = mu * kn * overlap
    s2 = sx * sx + sy * sy + sz * sz
    ftx, fty, ftz = sx, sy, sz
    if s2 > fs_max * fs_max:
        scale = fs_max / math.sqrt(s2)
        sx *= scale
        sy *= scale
        sz *= scale
        ftx, fty, ftz = sx, sy, sz
    else:
        ftx -= cs * vtx
        fty -= cs * vty
        ftz -= cs * vtz
    fx = -fn * nx + ftx
    fy = -fn * ny + fty
    fz = -fn * nz + ftz
    tx = ny * ftz - nz * fty
    ty = nz * ftx - nx * ftz
    tz = nx * fty - ny * ftx
    return fx, fy, fz, tx, ty, tz, fn, sx, sy, sz
