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
from typing import NamedTuple

from numba import njit

from erodem.units import DEFAULT_EFFECTIVE_MODULUS_PA, DEFAULT_STIFFNESS_RATIO

#: relative size of (F_s . n)^2 below which rotating the history into the new
#: tangent plane needs no magnitude correction (it would change F_s by < 1e-16)
ROTATION_RESCALE_EPS = 1.0e-16


class ContactParams(NamedTuple):
    """The linear model's parameters as the kernels read them: a structure of scalars
    (a Numba named tuple; a CUDA device function takes it as it is).

    Made by :meth:`LinearContactModel.kernel_params`.
    """

    #: E* of the deformability method [Pa]
    effective_modulus: float
    #: kappa* = k_n / k_s [-]
    stiffness_ratio: float
    #: beta_n, critical damping ratio of the normal dashpot [-]
    normal_damping: float
    #: beta_s, critical damping ratio of the shear dashpot [-]
    shear_damping: float
    #: the wall's normal spring of the series method [N m-1]
    wall_normal_stiffness: float
    #: the wall's shear spring of the series method [N m-1]
    wall_shear_stiffness: float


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

    def kernel_params(self) -> ContactParams:
        """The parameters the kernels read, as a :class:`ContactParams`."""
        return ContactParams(*(float(getattr(self, name)) for name in ContactParams._fields))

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
    kn = params.effective_modulus * math.pi * rmin * rmin / (r1 + r2)
    return kn, kn / params.stiffness_ratio


@njit(inline="always", cache=True)
def deformability_wall_stiffness(params, r, kn1, ks1):
    """Deformability method, ball-wall (r̄ = r, L = r): k_n = E* pi r, k_s = k_n / kappa* [N m-1]."""
    kn = params.effective_modulus * math.pi * r
    return kn, kn / params.stiffness_ratio


@njit(inline="always", cache=True)
def series_pair_stiffness(params, r1, r2, kn1, kn2, ks1, ks2):
    """Springs in series, ball-ball: the grains' own springs ``kn*, ks*`` [N m-1]."""
    return series(kn1, kn2), series(ks1, ks2)


@njit(inline="always", cache=True)
def series_wall_stiffness(params, r, kn1, ks1):
    """Springs in series, ball-wall: the grain's springs with the wall's
    ``params.wall_normal_stiffness, params.wall_shear_stiffness`` [N m-1]."""
    return series(kn1, params.wall_normal_stiffness), series(ks1, params.wall_shear_stiffness)


@dataclass(frozen=True)
class StiffnessLaw:
    """A registered contact stiffness law.

    Attributes
    ----------
    name : str
        Its name (``LinearContactModel.stiffness_method``).
    pair : numba dispatcher
        ``pair(params, r1, r2, kn1, kn2, ks1, ks2) -> (k_n, k_s)`` [N m-1] of a ball-ball
        contact (``params`` a :class:`ContactParams`, radii [m], per-grain springs [N m-1]).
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


# ------------------------------------------------------------- pointwise contact bodies
# Scalars in, scalars out: no arrays, no allocation. The CPU kernels inline them; a CUDA
# kernel can call them as device functions as they are (numba.cuda.jit(device=True)).
@njit(inline="always", cache=True)
def pair_contact(params, dt, dx, dy, dz,
                 ri, vxi, vyi, vzi, wxi, wyi, wzi, mi, mui,
                 rj, vxj, vyj, vzj, wxj, wyj, wzj, mj, muj,
                 kn, ks, sx, sy, sz):
    """The linear law on one ball-ball pair (i, j), from the two grains' state.

    Parameters
    ----------
    params : ContactParams
        The dashpot ratios are read (``normal_damping``, ``shear_damping``).
    dt : float
        Time step [s].
    dx, dy, dz : float
        Centre of j minus centre of i [m].
    ri, vxi, vyi, vzi, wxi, wyi, wzi, mi, mui : float
        Grain i: radius [m], velocity [m s-1], spin [rad s-1], mass [kg], friction [-];
        the same for grain j. (Under 30 arguments: CPython passes more as one tuple,
        which Numba cannot inline.)
    kn, ks : float
        The pair's normal and shear stiffness [N m-1].
    sx, sy, sz : float
        Shear spring force on i from the previous step [N] (history).

    Returns
    -------
    touching : bool
        The spheres overlap (d^2 < (r_i + r_j)^2); when False every other value is 0
        (the history of an open contact is dropped).
    overlap : float
        delta = r_i + r_j - d [m].
    fx, fy, fz : float
        Contact force on i [N] (j receives the opposite).
    tix, tiy, tiz, tjx, tjy, tjz : float
        Contact moments on i and on j [N m] (a_i n x F_t and a_j n x F_t).
    fn : float
        Normal force k_n delta + c_n v_n [N] (compressive positive).
    sx, sy, sz : float
        Updated shear spring force on i [N].
    """
    d2 = dx * dx + dy * dy + dz * dz
    rsum = ri + rj
    if d2 >= rsum * rsum:
        z = 0.0
        return False, z, z, z, z, z, z, z, z, z, z, z, z, z, z
    d = math.sqrt(d2)
    overlap = rsum - d
    inv_d = 1.0 / d
    nx = dx * inv_d
    ny = dy * inv_d
    nz = dz * inv_d
    ai = ri - 0.5 * overlap
    aj = rj - 0.5 * overlap
    # relative velocity of i w.r.t. j at the contact point
    vrx = (vxi + ai * (wyi * nz - wzi * ny)) - (vxj - aj * (wyj * nz - wzj * ny))
    vry = (vyi + ai * (wzi * nx - wxi * nz)) - (vyj - aj * (wzj * nx - wxj * nz))
    vrz = (vzi + ai * (wxi * ny - wyi * nx)) - (vzj - aj * (wxj * ny - wyj * nx))
    cn = 0.0
    cs = 0.0
    if params.normal_damping > 0.0 or params.shear_damping > 0.0:
        meff = mi * mj / (mi + mj)
        cn = dashpot_coefficient(params.normal_damping, meff, kn)
        cs = dashpot_coefficient(params.shear_damping, meff, ks)
    mu = min(mui, muj)
    fx, fy, fz, tx, ty, tz, fn, sx, sy, sz = linear_contact_force(
        nx, ny, nz, overlap, vrx, vry, vrz, kn, ks, mu, cn, cs, dt, sx, sy, sz)
    return (True, overlap, fx, fy, fz, ai * tx, ai * ty, ai * tz, aj * tx, aj * ty, aj * tz,
            fn, sx, sy, sz)


@njit(inline="always", cache=True)
def wall_contact(params, dt, overlap, nx, ny, nz, vx, vy, vz, wx, wy, wz, r, m, kn, ks, mu,
                 sx, sy, sz):
    """The linear law on one ball-wall contact of a fixed wall.

    Parameters
    ----------
    params : ContactParams
        The dashpot ratios are read.
    dt : float
        Time step [s].
    overlap, nx, ny, nz : float
        delta > 0 [m] and the unit normal grain -> wall (:mod:`erodem.domain.walls`).
    vx, vy, vz, wx, wy, wz : float
        The grain's velocity [m s-1] and spin [rad s-1].
    r, m : float
        Its radius [m] and mass [kg] (m* = m against a wall).
    kn, ks, mu : float
        The contact's stiffnesses [N m-1] and friction [-].
    sx, sy, sz : float
        Shear spring force from the previous step [N].

    Returns
    -------
    fx, fy, fz, tx, ty, tz, fn, sx, sy, sz : float
        Force [N] and moment [N m] on the grain, the normal force [N] and the updated
        shear spring force [N].
    """
    arm = r - 0.5 * overlap
    vrx = vx + arm * (wy * nz - wz * ny)
    vry = vy + arm * (wz * nx - wx * nz)
    vrz = vz + arm * (wx * ny - wy * nx)
    cn = dashpot_coefficient(params.normal_damping, m, kn)
    cs = dashpot_coefficient(params.shear_damping, m, ks)
    fx, fy, fz, tx, ty, tz, fn, sx, sy, sz = linear_contact_force(
        nx, ny, nz, overlap, vrx, vry, vrz, kn, ks, mu, cn, cs, dt, sx, sy, sz)
    return fx, fy, fz, arm * tx, arm * ty, arm * tz, fn, sx, sy, sz
