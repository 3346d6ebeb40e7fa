r"""Two-way CFD-DEM coupling: the exchange loop between the DEM and the coarse-grid fluid.

:class:`CoupledModel` owns a :class:`~erodem.engine.DEMEngine`, a
:class:`~erodem.fluid.grid.FluidGrid`, a :class:`~erodem.fluid.solver.PorousFlowSolver` and
the grain-cell mapping buffers (SPEC section 5). Every ``interval`` DEM steps of ``dt`` it
performs one exchange at the current time *t*:

1. grains whose centre is at or above the outlet plane ``grid.z_outlet`` are removed from the
   DEM and booked as eroded (:class:`ErosionRecord`);
2. grains -> cells: mapping weights (``"centroid"`` or ``"polyhedron"``), cell porosity
   ``n_c`` (clamped at the floor, clamps counted here, not warned), cell drag coefficient
   ``beta_c = sum_g w_gc beta_g / V_c`` and mean grain velocity ``vbar_c`` from the grains'
   linearised drag coefficients ``beta_g = |f_d| / |u - v|`` of the last DEM step
   (``engine.drag_beta``). A grain that has not been through a DEM step with the fluid set
   (the very first exchange, or a grain added since) gets ``beta_g`` from the drag law at the
   current state: its current velocity, the fluid velocity it was last given (0 at the
   start: the fluid at rest) and the cell porosity interpolated to it;
3. one fluid step of ``dt_f = interval * dt`` ending at *t*, with the inlet excess pressure
   ``p_in = i(t) rho_f g H`` (``H = grid.sample_height``);
4. cells -> grains with the same weights: interstitial velocity **u**, porosity *n* and
   :math:`\nabla p'`; ``engine.set_fluid(u, n, static_force)`` with

   .. math::
       \mathbf f_{static} = -V_i \nabla p' - \rho_f V_i \mathbf g

   (pressure-gradient force plus buoyancy; ``p'`` excludes hydrostatics so buoyancy is
   counted exactly once; with ``pressure_gradient_force=False``, the seed-comparison
   variant, buoyancy ``-rho_f V_i g`` alone). Until the next exchange these are frozen and the DEM kernel
   holds each grain's drag coefficient beta of the exchange's first step (the registered law
   ``drag``, Di Felice by default) and applies beta (u - v) with the grain's current
   velocity (``drag_update = "exchange"``, the default), or re-evaluates the law every step
   (``"step"``).

Force balance: with the same weights, ``sum_c V_c beta_c (u_c - vbar_c) = sum_g beta_g
(u_g - v_g)``, so the reaction the fluid receives equals the drag the grains receive for the
same slip; each exchange records both (:class:`ExchangeDiagnostics`).

Units are SI throughout (m, kg, s, N, Pa).
"""

from __future__ import annotations

import functools
import math
import time as _time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numba
import numpy as np
from numba import prange

from erodem._jit import specialise
from erodem.coupling.drag import DEFAULT_DRAG_UPDATE, DRAG_UPDATES, drag_law
from erodem.coupling.mapping import (
    METHODS,
    POROSITY_FLOOR,
    GrainCellWeights,
    cell_drag_coefficient,
    cell_porosity,
    grain_cell_weights,
    interpolate_to_grains,
)
from erodem.fluid.grid import FluidGrid
from erodem.fluid.solver import FlowFields, PorousFlowSolver, inlet_pressure
from erodem.threads import numba_threads
from erodem.units import DEFAULT_EXCHANGE_INTERVAL

if TYPE_CHECKING:
    from erodem.engine import DEMEngine


#: How the grains' motion enters the fluid's storage term ``dn/dt`` (docs/fluid.md section 8):
#: ``"implicit"`` (default) the change of the cell porosity over the exchange interval, plus
#: the grains' implicit response to the pressure increment in the pressure equation
#: (:data:`SOLID_RESPONSE_FRACTION`); ``"exchange"`` that change alone (explicit: the
#: squeeze force on the grains is then unstable where ``(1 - n) beta dt_f / (n^2 rho_s) > 2``);
#: ``"none"`` no storage term (the fluid sees the current porosity, grains displace no water).
POROSITY_RATES = ("implicit", "exchange", "none")


#: Default time constant [s] of the low-pass filter on the porosity the fluid sees. It must
#: be longer than the events the coarse grid cannot resolve - a coarse grain's collision
#: (pi sqrt(m*/k_n) = 7e-5 s for two 7.5 mm grains at E* = 1e8 Pa) and the bounce of a fine
#: trickling through the skeleton while it straddles a cell face - whose reversal of
#: dn/dt the water's inertia would turn into a pressure pulse, and far shorter than erosion
#: and heave (ms to s). Measured on the test model at i = 0.25 for 0.05 s (docs/fluid.md
#: section 8.4): 1e-4 s lets one such bounce reach -0.19 p_in for 60 us, 5e-4 s keeps p'
#: within [-0.03, 0.943] p_in; at i = 4 the bulk series do not move beyond their noise.
DEFAULT_POROSITY_FILTER_TIME_S = 5e-4

#: ``"implicit"`` storage: the grains' mean velocity change over one fluid step under a
#: pressure-gradient force increment held for the step, as a fraction of ``dt_f / rho_s``
#: times that force per unit solid volume. A velocity that grows linearly from 0 averages
#: half its end value over the step, and the storage term at the next exchange sees the
#: mean (the displacement over the step / dt_f): 1/2.
SOLID_RESPONSE_FRACTION = 0.5

#: Relative slack when turning a duration into a whole number of exchanges, so that
#: 0.01 s / 2e-5 s = 499.99999999999994 gives 500 exchanges and not 501.
EXCHANGE_COUNT_ROUNDING = 1.0e-9


# ----------------------------------------------------------------------------- kernels
def drag_force(wx, wy, wz, porosity, radius, rho_f, mu_f):
    """Placeholder of the drag law in :func:`_drag_law_beta` (bound by :func:`_beta_kernel`)."""
    raise NotImplementedError("_drag_law_beta is a template: use _beta_kernel(drag)")


def _drag_law_beta(slip, porosity, radius, rho_f, mu_f, out):
    """Per-grain drag coefficient ``|f_d| / |w|`` [kg s-1] for slip ``w`` (n, 3) (template)."""
    for g in prange(slip.shape[0]):
        _, _, _, beta = drag_force(
            slip[g, 0], slip[g, 1], slip[g, 2], porosity[g], radius[g], rho_f, mu_f
        )
        out[g] = beta


@functools.cache
def _beta_kernel(drag: str):
    """:func:`_drag_law_beta` compiled with the registered drag law ``drag``."""
    return specialise(_drag_law_beta, f"drag_law_beta__{drag}", parallel=True,
                      drag_force=drag_law(drag).force)


def drag_law_beta(
    slip: np.ndarray, porosity: np.ndarray, radius: np.ndarray, density: float, viscosity: float,
    drag: str = "di_felice",
) -> np.ndarray:
    """Linearised drag coefficient of each grain, ``beta_g = |f_d| / |u - v|``, by the
    registered drag law ``drag`` (default Di Felice).

    Parameters
    ----------
    slip : ndarray, (n, 3)
        Slip velocity ``u - v`` (fluid minus grain) [m s-1].
    porosity : ndarray, (n,)
        Porosity at the grain [-], in (0, 1].
    radius : ndarray, (n,)
        Grain radii [m].
    density, viscosity : float
        Fluid density [kg m-3] and dynamic viscosity [Pa s].

    Returns
    -------
    ndarray, (n,)
        ``beta_g`` [kg s-1]; finite and > 0 at zero slip (the Stokes limit).
    """
    w = np.ascontiguousarray(slip, dtype=np.float64).reshape(-1, 3)
    n = np.ascontiguousarray(porosity, dtype=np.float64)
    r = np.ascontiguousarray(radius, dtype=np.float64)
    out = np.empty(w.shape[0])
    _beta_kernel(drag)(w, n, r, float(density), float(viscosity), out)
    return out


# ----------------------------------------------------------------------------- records
@dataclass
class ErosionRecord:
    """Grains removed through the outlet, in the order they left.

    Attributes
    ----------
    ids : ndarray of int64, (m,)
        Persistent grain ids (``ParticleState.ids``).
    fraction : ndarray of int32, (m,)
        Grading fraction index of each grain.
    mass : ndarray of float64, (m,)
        Grain masses [kg].
    radius : ndarray of float64, (m,)
        Grain radii [m].
    time : ndarray of float64, (m,)
        Time of the exchange that removed the grain [s].
    """

    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    fraction: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    mass: np.ndarray = field(default_factory=lambda: np.zeros(0))
    radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def append(self, ids, fraction, mass, radius, t: float) -> None:
        """Book removed grains (arrays of equal length) at time ``t`` [s]."""
        self.ids = np.concatenate([self.ids, np.asarray(ids, dtype=np.int64)])
        self.fraction = np.concatenate([self.fraction, np.asarray(fraction, dtype=np.int32)])
        self.mass = np.concatenate([self.mass, np.asarray(mass, dtype=np.float64)])
        self.radius = np.concatenate([self.radius, np.asarray(radius, dtype=np.float64)])
        self.time = np.concatenate([self.time, np.full(len(ids), float(t))])

    def checkpoint_state(self) -> dict:
        return {"ids": self.ids, "fraction": self.fraction, "mass": self.mass,
                "radius": self.radius, "time": self.time}

    def restore_state(self, saved) -> None:
        self.ids = np.asarray(saved["ids"], dtype=np.int64)
        self.fraction = np.asarray(saved["fraction"], dtype=np.int32)
        self.mass = np.asarray(saved["mass"], dtype=np.float64)
        self.radius = np.asarray(saved["radius"], dtype=np.float64)
        self.time = np.asarray(saved["time"], dtype=np.float64)

    @property
    def count(self) -> int:
        """Number of eroded grains."""
        return int(self.ids.size)

    @property
    def total_mass(self) -> float:
        """Eroded mass [kg] (``math.fsum``, exactly rounded)."""
        return math.fsum(self.mass.tolist())

    def count_by_fraction(self) -> dict[int, int]:
        """Eroded grain count per fraction index."""
        keys, counts = np.unique(self.fraction, return_counts=True)
        return {int(k): int(c) for k, c in zip(keys, counts)}

    def mass_by_fraction(self) -> dict[int, float]:
        """Eroded mass [kg] per fraction index."""
        return {
            int(k): math.fsum(self.mass[self.fraction == k].tolist()) for k in np.unique(self.fraction)
        }


@dataclass(frozen=True)
class ExchangeDiagnostics:
    """What one exchange did (all at the exchange time).

    Attributes
    ----------
    time : float
        Exchange time t [s] (the fluid step ends here).
    gradient : float
        Hydraulic gradient i(t) [-].
    inlet_pressure : float
        Inlet excess pressure ``i rho_f g H`` [Pa].
    n_clamped : int
        Cells clamped at the porosity floor at this exchange.
    n_removed : int
        Grains removed through the outlet at this exchange.
    grain_drag : ndarray, (3,)
        ``sum_g f_d`` of the last DEM step before the exchange [N] (0 at the first exchange).
    frozen_reaction : ndarray, (3,)
        ``sum_c V_c beta_c (u_c - vbar_c)`` [N] with the cell velocities the grains were
        frozen with during the last interval (u = 0 at the first exchange). Equals ``grain_drag``
        to round-off for fixed grains; for moving grains it differs by the change of the
        weights and of the grain velocities over the last DEM step.
    reaction : ndarray, (3,)
        ``sum_c V_c beta_c (u_c - vbar_c)`` [N] with the new cell velocities: the drag the
        fluid received in this step (linearised), and ``= sum_g beta_g (u_g - v_g)`` of the
        grains for the interpolated new u (the same weights).
    """

    time: float
    gradient: float
    inlet_pressure: float
    n_clamped: int
    n_removed: int
    grain_drag: np.ndarray
    frozen_reaction: np.ndarray
    reaction: np.ndarray


@dataclass
class CouplingTimers:
    """Wall-clock time [s] spent in the DEM (``engine.run``) and in the exchanges."""

    dem: float = 0.0
    exchange: float = 0.0
    mapping: float = 0.0
    fluid: float = 0.0

    @property
    def coupling_share(self) -> float:
        """Share of the wall time spent outside ``engine.run`` [-]."""
        total = self.dem + self.exchange
        return self.exchange / total if total > 0.0 else 0.0


# ----------------------------------------------------------------------------- model
def _check_same_container(engine: DEMEngine, grid: FluidGrid) -> None:
    """A DEM in the periodic cell needs a fluid grid over the same cell (a cylinder grid would
    drop the grains' images at the faces; a grid over another cell would wrap them at the wrong
    period). A periodic grid with a DEM without the cell is allowed: fixed beds need no walls."""
    walls = getattr(engine, "walls", None)
    cell = getattr(walls, "cell", None)
    if cell is None:
        return
    if grid.periodic is None or (grid.periodic.width, grid.periodic.depth) != (cell.width, cell.depth):
        raise ValueError(f"the DEM's container is the periodic cell {cell.width:g} m x {cell.depth:g} m: "
                         "the fluid grid must cover the same cell (FluidGrid.periodic_cell(walls.cell, ...))")


class CoupledModel:
    """Two-way coupled DEM + coarse-grid fluid (see the module docstring for the sequence).

    Parameters
    ----------
    engine : DEMEngine
        The DEM (its time step ``engine.dt`` [s] sets ``dt_f = interval * engine.dt``;
        an engine with an automatic step whose quantum is the fluid step keeps ``dt_f`` =
        that quantum: :meth:`DEMEngine.set_auto_timestep`).
    grid : FluidGrid
        Fluid grid covering the container; its ``sample_height`` H [m] converts the gradient
        into the inlet pressure and its ``z_outlet`` [m] is the erosion plane.
    solver : PorousFlowSolver, optional
        Fluid solver on ``grid``; default transient, water (``rho_f = 1000 kg m-3``,
        ``mu_f = 1e-3 Pa s``). Fluid density and viscosity are taken from it.
    interval : int
        DEM steps per exchange (default :data:`DEFAULT_EXCHANGE_INTERVAL`).
    gradient : float or callable
        Hydraulic gradient i [-], constant or a schedule ``i(t)`` of time [s] (e.g.
        :class:`erodem.schedules.GradientSchedule`).
    method : {"exact", "polyhedron", "centroid"}
        Porosity / weight method (SPEC section 3; docs/fluid.md section 3).
    porosity_floor : float
        Porosity floor [-] (clamped cells are counted in :attr:`clamp_count`).
    drag : str
        A registered drag law (:data:`erodem.coupling.drag.DRAG_LAWS`; ``"none"``, the null
        law: pressure-gradient force and buoyancy only).
    drag_update : {"exchange", "step"}
        ``"exchange"`` (default, :data:`DEFAULT_DRAG_UPDATE`): the DEM kernel evaluates the
        drag law at the first step after an exchange, then each grain's coefficient
        beta = |f_d| / |u - v| is held until the next one and the drag is beta (u - v) with
        the current velocity (the coupling interval of CFDEM; the law's transcendentals
        once an exchange). ``"step"``: the law every step from the grain's current velocity
        (erodem before 2026-12-23, bit for bit); docs/fluid.md section 11.
    porosity_rate : {"implicit", "exchange", "none"}
        How the grains' motion enters the fluid's storage term dn/dt (:data:`POROSITY_RATES`).
    porosity_filter_time : float, optional
        Time constant [s] of the first-order low-pass filter on the porosity the fluid sees
        (default :data:`DEFAULT_POROSITY_FILTER_TIME_S`; 0: no filter).
    erosion_height : float, optional
        Height [m] at which a grain's centre counts as having left (default ``grid.z_outlet``;
        a screen lid's plane with ``sample.lid_at_seepage = "screen"``).
    pressure_gradient_force : bool
        ``True`` (default, SPEC section 4): a grain feels ``-V grad p'`` besides drag and
        buoyancy. ``False``, the seed-comparison variant: drag and buoyancy ``-rho_f V g``
        only; the fluid's equation is unchanged (its exchange term stays the drag's
        reaction), so a fixed bed takes ``n i rho_f g`` per unit volume and heaves at
        ``(G_s - 1)(1 - n) / n`` (docs/fluid.md section 9).

    Notes
    -----
    Fixed-bed mode: ``engine.state.fixed[:] = 1``. Fixed grains do not move but the DEM still
    evaluates their drag, so the fluid feels them.
    """

    def __init__(
        self,
        engine: DEMEngine,
        grid: FluidGrid,
        solver: PorousFlowSolver | None = None,
        *,
        interval: int = DEFAULT_EXCHANGE_INTERVAL,
        gradient: float | Callable[[float], float] = 0.0,
        method: str = "exact",
        porosity_floor: float = POROSITY_FLOOR,
        drag: str = "di_felice",
        drag_update: str = DEFAULT_DRAG_UPDATE,
        porosity_rate: str = "implicit",
        porosity_filter_time: float | None = None,
        erosion_height: float | None = None,
        pressure_gradient_force: bool = True,
    ) -> None:
        if porosity_rate not in POROSITY_RATES:
            raise ValueError(f"porosity_rate must be one of {POROSITY_RATES}, got {porosity_rate!r}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        drag_law(drag)  # a registered law, or ValueError naming them
        if int(interval) < 1:
            raise ValueError(f"interval = {interval!r}; must be >= 1 DEM step")
        if solver is not None and solver.grid is not grid:
            raise ValueError("solver must be built on the same grid")
        _check_same_container(engine, grid)
        if not isinstance(pressure_gradient_force, (bool, np.bool_)):
            raise ValueError(f"pressure_gradient_force = {pressure_gradient_force!r}; must be True or False")
        self.pressure_gradient_force = bool(pressure_gradient_force)
        #: grains whose centre reaches this height [m] leave and are counted as eroded: the
        #: fluid outlet ``grid.z_outlet`` by default, a screen lid's plane with one
        self.erosion_height = float(grid.z_outlet if erosion_height is None else erosion_height)
        self.engine = engine
        self.grid = grid
        self.solver = solver if solver is not None else PorousFlowSolver(grid)
        self.interval = int(interval)
        self.gradient = gradient
        self.method = method
        self.porosity_floor = float(porosity_floor)
        self.drag = drag
        self.drag_update = drag_update  # checked; held by the engine (the property below)
        self.porosity_rate = porosity_rate
        self.porosity_filter_time = (
            DEFAULT_POROSITY_FILTER_TIME_S if porosity_filter_time is None else float(porosity_filter_time)
        )
        if not self.porosity_filter_time >= 0.0:
            raise ValueError(f"porosity_filter_time = {porosity_filter_time!r}; must be >= 0 s")
        self._fluid_porosity: np.ndarray | None = None
        self.eroded = ErosionRecord()
        #: total number of cell clamps at the porosity floor, summed over exchanges
        self.clamp_count = 0
        #: number of exchanges at which at least one cell was clamped
        self.clamp_exchanges = 0
        self.n_exchanges = 0
        self.timers = CouplingTimers()
        self.last: ExchangeDiagnostics | None = None
        self._weights: GrainCellWeights | None = None
        shape = grid.shape
        self._porosity = np.ones(shape)
        self._beta = np.zeros(shape)
        self._vbar = np.zeros(shape + (3,))
        self._fields: FlowFields | None = None
        self._u_frozen = np.zeros(shape + (3,))

    # ------------------------------------------------------------ properties
    @property
    def state(self):
        """The DEM's :class:`~erodem.state.ParticleState`."""
        return self.engine.state

    @property
    def time(self) -> float:
        """Simulated time [s] (the DEM's clock)."""
        return self.engine.time

    @property
    def fluid_dt(self) -> float:
        """Fluid step [s]: ``interval * engine.dt``, or, when the engine chooses its step
        automatically with the fluid step as its quantum, that quantum (the DEM step is
        then ``dt_f / k`` and ``interval`` follows it)."""
        quantum = self._step_quantum
        return quantum if quantum is not None else self.interval * self.engine.dt

    @property
    def _step_quantum(self) -> float | None:
        auto = self.engine.auto_timestep
        return None if auto is None else auto.quantum

    @property
    def density(self) -> float:
        """Fluid density rho_f [kg m-3]."""
        return self.solver.density

    @property
    def viscosity(self) -> float:
        """Fluid dynamic viscosity mu_f [Pa s]."""
        return self.solver.viscosity

    @property
    def porosity(self) -> np.ndarray:
        """Cell porosity of the last exchange [-], (nx, ny, nz) (1 before the first)."""
        return self._porosity

    @property
    def fluid_porosity(self) -> np.ndarray | None:
        """Porosity the fluid saw at the last exchange (the grains' through the low-pass
        filter) [-], (nx, ny, nz); ``None`` before the first exchange."""
        return self._fluid_porosity

    @fluid_porosity.setter
    def fluid_porosity(self, value: np.ndarray | None) -> None:
        self._fluid_porosity = None if value is None else np.array(value, dtype=np.float64).reshape(self.grid.shape)

    @property
    def cell_beta(self) -> np.ndarray:
        """Cell drag coefficient of the last exchange [kg m-3 s-1], (nx, ny, nz)."""
        return self._beta

    @property
    def cell_grain_velocity(self) -> np.ndarray:
        """Cell mean grain velocity vbar of the last exchange [m s-1], (nx, ny, nz, 3)."""
        return self._vbar

    @property
    def fields(self) -> FlowFields | None:
        """Fluid fields of the last exchange (pressure p' [Pa], u [m s-1], grad p' [Pa m-1],
        fluxes [m3 s-1]); ``None`` before the first exchange."""
        return self._fields

    @property
    def inlet_flux(self) -> float:
        """Volume flux in through the bottom [m3 s-1] (last exchange)."""
        return self._fields.inlet_flux if self._fields is not None else 0.0

    @property
    def outlet_flux(self) -> float:
        """Volume flux out through the top [m3 s-1] (last exchange)."""
        return self._fields.outlet_flux if self._fields is not None else 0.0

    @property
    def outlet_velocity(self) -> float:
        """Mean outlet velocity, outlet flux / ``grid.container_area`` [m s-1] (``pi R^2``; the
        periodic cell's ``W D``) (last exchange)."""
        return self._fields.mean_outlet_velocity if self._fields is not None else 0.0

    @property
    def weights(self) -> GrainCellWeights | None:
        """Grain-cell weights of the last exchange (for the grains then in the domain)."""
        return self._weights

    def gradient_at(self, t: float) -> float:
        """Hydraulic gradient i(t) [-] of the schedule at time ``t`` [s]."""
        return float(self.gradient(t)) if callable(self.gradient) else float(self.gradient)

    # ------------------------------------------------------------ the loop
    def remove_eroded(self) -> int:
        """Remove grains whose centre is at or above :attr:`erosion_height` and book them.

        Returns the number removed. The per-grain mapping buffers are re-sized at the next
        mapping (the weights are rebuilt for the new grain count).
        """
        s = self.engine.state
        mask = s.x[:, 2] >= self.erosion_height
        if not mask.any():
            return 0
        gone = self.engine.remove_grains(mask)
        self.eroded.append(gone.ids, gone.fraction, gone.mass, gone.radius, self.engine.time)
        self._weights = None
        return int(gone.n)

    @property
    def drag_update(self) -> str:
        """``"exchange"`` when the engine holds each grain's drag coefficient over an
        exchange, else ``"step"`` (:data:`~erodem.coupling.drag.DRAG_UPDATES`)."""
        return "exchange" if self.engine.hold_drag else "step"

    @drag_update.setter
    def drag_update(self, value: str) -> None:
        if value not in DRAG_UPDATES:
            raise ValueError(f"drag_update must be one of {DRAG_UPDATES}, got {value!r}")
        self.engine.hold_drag = value == "exchange"

    def exchange(self) -> ExchangeDiagnostics:
        """One exchange at the current time (module docstring, steps 1-4).

        The mapping kernels run on parallel threads when the DEM's next call does
        (``engine.runs_parallel()``), else on one Numba thread: a parallel launch on a loaded
        machine costs milliseconds (measured 18 ms against 0.6 ms per exchange for 610 grains
        at load 3.8 on 2 cores), far more than the work. The sums over grains are taken in
        the DEM's chunk count of blocks either way, so the bits do not depend on it.
        """
        serial = numba.get_num_threads() > 1 and not self.engine.runs_parallel()
        blocks = self.engine.chunks
        with numba_threads(1 if serial else None):
            return self._exchange(blocks)

    def _exchange(self, blocks: int) -> ExchangeDiagnostics:
        t_start = _time.perf_counter()
        eng, grid = self.engine, self.grid
        t = eng.time
        n_removed = self.remove_eroded()
        s = eng.state
        rho, mu = self.density, self.viscosity
        first = self.n_exchanges == 0

        # what the grains felt over the last interval, before the new mapping
        grain_drag = eng.drag.sum(axis=0) if s.n else np.zeros(3)

        # 2. grains -> cells
        t_map = _time.perf_counter()
        self._weights = w = grain_cell_weights(grid, s.x, s.radius, self.method, out=self._weights)
        volume = s.volume
        porosity, clamped = cell_porosity(grid, w, volume, floor=self.porosity_floor, warn=False,
                                          blocks=blocks)
        if clamped:
            self.clamp_count += clamped
            self.clamp_exchanges += 1
        beta_g = eng.drag_beta.copy()
        missing = ~(beta_g > 0.0)
        if missing.any():
            n_at = interpolate_to_grains(w, porosity)[missing]
            slip = eng.fluid_u[missing] - s.v[missing]
            beta_g[missing] = drag_law_beta(slip, n_at, s.radius[missing], rho, mu, self.drag)
        beta_c, vbar_c = cell_drag_coefficient(grid, w, beta_g, s.v, volume, blocks)
        self.timers.mapping += _time.perf_counter() - t_map

        # 3. fluid step ending at t
        t_fluid = _time.perf_counter()
        fluid_n = self._porosity_seen_by_fluid(porosity)
        if first or self.porosity_rate == "none":
            self.solver.set_porosity(fluid_n)  # no storage term (at the start: none spurious)
        i_t = self.gradient_at(t)
        p_in = inlet_pressure(i_t, grid.sample_height, rho)
        solid_response = 0.0
        if self.porosity_rate == "implicit" and s.n:
            rho_s = float(s.mass.sum() / volume.sum())
            solid_response = SOLID_RESPONSE_FRACTION * self.fluid_dt / rho_s
        f = self.solver.step(
            self.fluid_dt, porosity=fluid_n, beta=beta_c, grain_velocity=vbar_c, inlet_pressure=p_in,
            solid_response=solid_response, pressure_gradient_force=self.pressure_gradient_force,
        )
        self.timers.fluid += _time.perf_counter() - t_fluid

        # force balance diagnostics (cell sums; inactive cells have beta = 0)
        bv = beta_c * grid.inside_volume
        frozen_reaction = np.einsum("ijk,ijkl->l", bv, self._u_frozen - vbar_c)
        reaction = np.einsum("ijk,ijkl->l", bv, f.velocity - vbar_c)

        # 4. cells -> grains with the same weights
        t_map = _time.perf_counter()
        stacked = np.concatenate([f.velocity, f.pressure_gradient, porosity[..., None]], axis=-1)
        at_grains = interpolate_to_grains(w, stacked)
        u_g = at_grains[:, 0:3]
        gradp_g = at_grains[:, 3:6]
        n_g = at_grains[:, 6]
        if self.pressure_gradient_force:
            static = -volume[:, None] * (gradp_g + rho * eng.gravity[None, :])
        else:  # the seed-comparison variant: buoyancy only
            static = -volume[:, None] * (rho * eng.gravity[None, :])
        eng.set_fluid(u_g, n_g, static, density=rho, viscosity=mu, drag=self.drag)
        self.timers.mapping += _time.perf_counter() - t_map

        self._porosity, self._beta, self._vbar, self._fields = porosity, beta_c, vbar_c, f
        self._u_frozen = f.velocity
        self.n_exchanges += 1
        self.last = ExchangeDiagnostics(
            time=t, gradient=i_t, inlet_pressure=p_in, n_clamped=int(clamped), n_removed=n_removed,
            grain_drag=grain_drag, frozen_reaction=frozen_reaction, reaction=reaction,
        )  # fmt: skip
        self.timers.exchange += _time.perf_counter() - t_start
        return self.last

    def _porosity_seen_by_fluid(self, porosity: np.ndarray) -> np.ndarray:
        """Cell porosity handed to the fluid step: the grains' through the low-pass filter
        (the grains' own at the first exchange, when the filter has nothing yet)."""
        if self.porosity_filter_time == 0.0 or self._fluid_porosity is None:
            self._fluid_porosity = porosity
            return porosity
        alpha = self.fluid_dt / (self.porosity_filter_time + self.fluid_dt)
        self._fluid_porosity = self._fluid_porosity + alpha * (porosity - self._fluid_porosity)
        return self._fluid_porosity

    def advance(
        self,
        duration: float | None = None,
        *,
        n_exchanges: int | None = None,
        callback: Callable[["CoupledModel"], None] | None = None,
    ) -> None:
        """Run exchange + ``interval`` DEM steps, repeatedly.

        Parameters
        ----------
        duration : float, optional
            Simulated time to advance [s]; rounded to whole exchanges,
            ``round(duration / dt_f)``.
        n_exchanges : int, optional
            Number of exchange cycles (give this or ``duration``).
        callback : callable, optional
            Called as ``callback(model)`` after each cycle (monitors, output).
        """
        if (duration is None) == (n_exchanges is None):
            raise ValueError("give exactly one of duration [s] or n_exchanges")
        if duration is not None:
            if not duration >= 0.0:
                raise ValueError(f"duration = {duration!r}; must be >= 0 s")
            n_exchanges = int(math.floor(duration / self.fluid_dt + 0.5 + EXCHANGE_COUNT_ROUNDING))
        for _ in range(int(n_exchanges)):
            self.exchange()
            t0 = _time.perf_counter()
            if self._step_quantum is None:
                self.engine.run(self.interval)
            else:  # the automatic step: one fluid step of DEM, the step chosen at its start
                self.engine.run_for(self.fluid_dt)
                self.interval = round(self.fluid_dt / self.engine.dt)
            self.timers.dem += _time.perf_counter() - t0
            if callback is not None:
                callback(self)

    # ------------------------------------------------------------ checkpoint protocol
    def checkpoint_state(self) -> dict:
        """The engine's, the fluid solver's and the exchange loop's own state (counters,
        the filtered porosity the fluid saw, the erosion record)."""
        own = {"n_exchanges": self.n_exchanges, "clamp_count": self.clamp_count,
               "clamp_exchanges": self.clamp_exchanges, "eroded": self.eroded.checkpoint_state(),
               "pressure_gradient_force": self.pressure_gradient_force}
        if self._fluid_porosity is not None:
            own["fluid_porosity"] = self._fluid_porosity
        return {"engine": self.engine.checkpoint_state(), "fluid": self.solver.checkpoint_state(),
                "coupling": own}

    def restore_state(self, saved) -> None:
        """Continue from :meth:`checkpoint_state` (a model built on the same scenario).

        The grain-cell weights are rebuilt at the next exchange (the last exchange's
        fields are not kept: a resumed run starts with an exchange).
        """
        own = saved["coupling"]
        saved_pgf = bool(own.get("pressure_gradient_force", True))  # older checkpoints: the default
        if saved_pgf != self.pressure_gradient_force:
            raise ValueError(f"written with coupling.pressure_gradient_force = {str(saved_pgf).lower()}, "
                             f"this run has {str(self.pressure_gradient_force).lower()}")
        self.engine.restore_state(saved["engine"])
        self.solver.restore_state(saved["fluid"])
        self.fluid_porosity = own.get("fluid_porosity")
        self.n_exchanges = int(own["n_exchanges"])
        self.clamp_count = int(own["clamp_count"])
        self.clamp_exchanges = int(own["clamp_exchanges"])
        self.eroded.restore_state(own["eroded"])
        self._weights = None

    # ------------------------------------------------------------ diagnostics
    def grains_in_domain(self) -> int:
        """Number of grains still in the DEM."""
        return self.engine.state.n

    def mass_in_domain(self) -> float:
        """Mass of the grains still in the DEM [kg] (``math.fsum``)."""
        return math.fsum(self.engine.state.mass.tolist())
