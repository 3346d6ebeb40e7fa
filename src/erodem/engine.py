"""The DEM engine: grains, walls, contact law, neighbour lists and the time loop.

:class:`DEMEngine` is orchestration only: it validates, allocates and calls the
compiled kernels of :mod:`erodem.integrate.leapfrog`, rebuilding the Verlet list
(:mod:`erodem.neighbors.multilevel`) when a grain has moved half the skin.

Fluid coupling hooks: :meth:`DEMEngine.set_fluid` freezes, per grain, the
interstitial fluid velocity and porosity (for the drag, re-evaluated every step
from the grain's current velocity with the registered drag law it names) and a
static force (pressure gradient and buoyancy); ``engine.drag`` and
``engine.drag_beta`` return what the grains felt.

Per-grain arrays live in two struct-of-arrays, each field declared once: the grains'
own :class:`~erodem.state.ParticleState` and the engine's :class:`GrainInteractions`
(fluid seen, drag felt, springs, wall histories). Removing, adding, saving and
restoring grains iterate over their declarations.

Periodic cell (``walls.cell``, :mod:`erodem.domain.periodic`): the pair pass and the
neighbour search take separations to their minimum image, and the grains are wrapped
into the cell (``state.image`` counting the crossings, ``state.x_ref`` shifted with them)
at construction and at every list rebuild only, so between rebuilds a centre may stand up
to half a skin outside the cell. A cell too narrow for the minimum image is refused
(:class:`~erodem.domain.periodic.PeriodicCellError`) at construction and whenever grains
are added or radii change.

Time is exact: ``engine.time`` is the step count times the step
(:class:`~erodem.clock.Clock`). The thread count given as ``threads`` holds while the
engine runs and is restored after each :meth:`DEMEngine.run`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numba
import numpy as np

from erodem.clock import Clock
from erodem.contact.linear import LinearContactModel
from erodem.coupling.drag import drag_law
from erodem.domain.periodic import wrap_positions_and_reference
from erodem.domain.walls import WallSet, grains_near_walls
from erodem.integrate import bundles, leapfrog
from erodem.neighbors.multilevel import VerletList
from erodem.state import GrainArrays, ParticleState, grain_field
from erodem.threads import PARALLEL_MIN_GRAINS as THREADS_PARALLEL_MIN_GRAINS
from erodem.threads import ExecutionChooser, numba_threads, prefer_openmp
from erodem.units import (
    GRAVITY_M_S2,
    VERLET_SKIN_FRACTION,
    WATER_DENSITY_KG_M3,
    WATER_VISCOSITY_PA_S,
)

#: how far from a wall [skin] a grain is evaluated against it (``_walls_near``): a grain
#: moves less than one skin between the flags and any step they serve; the extra 1 % is
#: room for the round-off of the overlaps compared, not physics
WALL_REACH_OVER_SKIN = 1.01
#: default Verlet skin as a fraction of the smallest grain diameter (erodem.units)
DEFAULT_SKIN_FRACTION = VERLET_SKIN_FRACTION
#: an overlap beyond this fraction of the smaller radius is a blow-up: the
#: linear model has no meaning there (typical overlaps are < 1 % of r)
RUNAWAY_OVERLAP_RATIO = 0.5
#: below this many grains the step is one chunk (the serial kernels) unless the engine is
#: given another bound (``parallel_min_grains``; erodem.threads)
PARALLEL_MIN_GRAINS = THREADS_PARALLEL_MIN_GRAINS
#: largest number of steps handed to one kernel call (bounds the latency of
#: progress reporting; the loop returns earlier when a rebuild is due)
MAX_STEPS_PER_CALL = 10_000


class TimestepError(ValueError):
    """The requested time step exceeds the critical step of the contact stiffness."""


class BlowUpError(RuntimeError):
    """The state became unphysical (runaway overlap, NaN, a grain through a wall)."""

    def __init__(self, message: str, *, kind: str, grain: int | None = None, step: int = 0):
        super().__init__(message)
        self.kind = kind
        self.grain = grain
        self.step = step


@dataclass(frozen=True)
class TimestepEstimate:
    """Critical step [s] and the grain that sets it."""

    critical: float
    grain: int
    contacts: int

    def message(self, dt: float) -> str:
        return (
            f"time step {dt:.3g} s exceeds the critical step {self.critical:.3g} s "
            f"(grain {self.grain} with {self.contacts} contacts; dt_crit = "
            f"min_i min(sqrt(m_i / sum k_n), sqrt(I_i / (r_i^2 sum k_s)))). "
            f"Use a step <= {self.critical:.3g} s, lower the stiffness, or pass force_timestep=True."
        )


@dataclass(frozen=True)
class AutoTimestep:
    """The automatic time step: ``dt <= safety x`` the critical step of the current contacts.

    Parameters
    ----------
    safety : float
        Step / critical step, in (0, 1] (docs/dem.md, "Automatic time step").
    quantum : float, optional
        A period [s] the step must divide into whole steps (the fluid step of a coupled
        run): the step is then ``quantum / k`` for the smallest integer ``k`` that keeps
        it under the bound, so exchanges stay on the fluid step.
    largest : float, optional
        The longest step [s] (the packing's ``timestep_factor`` x the run's step).
    """

    safety: float
    quantum: float | None = None
    largest: float | None = None

    def __post_init__(self):
        if not 0.0 < self.safety <= 1.0:
            raise ValueError(f"timestep_safety = {self.safety!r}; allowed range is (0, 1]")
        if self.quantum is not None and not (self.quantum > 0.0 and math.isfinite(self.quantum)):
            raise ValueError(f"timestep quantum = {self.quantum!r}; must be a finite period > 0 s")
        if self.largest is not None and not self.largest > 0.0:
            raise ValueError(f"largest step = {self.largest!r}; must be > 0 s")

    def step_for(self, critical: float) -> float:
        """The step [s] for a critical step ``critical`` [s]: the largest that stays
        at or under ``safety x critical`` (and ``largest``) and, with a quantum, divides it."""
        bound = self.safety * critical
        if self.largest is not None:
            bound = min(bound, self.largest)
        if self.quantum is None:
            return bound
        return self.quantum / steps_per_period(self.quantum, bound)


def steps_per_period(period: float, bound: float) -> int:
    """The fewest whole steps of at most ``bound`` [s] that cover ``period`` [s]."""
    k = max(1, math.ceil(period / bound))
    while period / k > bound:  # rounding of the division
        k += 1
    return k


@dataclass
class TimestepRecord:
    """The steps an automatic-step engine took: smallest, largest and time-weighted mean
    step [s], and how often the step was changed."""

    smallest: float = math.inf
    largest: float = 0.0
    changes: int = 0

    def note(self, dt: float) -> None:
        self.smallest = min(self.smallest, dt)
        self.largest = max(self.largest, dt)

    def checkpoint_state(self) -> dict:
        return {"smallest": self.smallest, "largest": self.largest, "changes": self.changes}

    def restore_state(self, saved) -> None:
        self.smallest = float(saved["smallest"])
        self.largest = float(saved["largest"])
        self.changes = int(saved["changes"])


@dataclass
class GrainInteractions(GrainArrays):
    """The engine's per-grain arrays besides the :class:`~erodem.state.ParticleState`.

    Wall arrays have a leading wall axis: ``plane_*[w, i]`` for the w-th plane of
    ``walls.planes``, ``cyl_*[w, i]`` for the w-th cylinder.
    """

    f_ext: np.ndarray = grain_field("static fluid force (pressure gradient and buoyancy)",
                                    unit="N", shape=(3,))
    fluid_u: np.ndarray = grain_field("interstitial fluid velocity at the grain", unit="m s-1",
                                      shape=(3,))
    fluid_n: np.ndarray = grain_field("porosity at the grain", unit="-", fill=1.0)
    drag: np.ndarray = grain_field("drag of the last step", unit="N", shape=(3,))
    drag_beta: np.ndarray = grain_field("linearised drag coefficient |f_d| / |u - v| of the last step",
                                        unit="kg s-1")
    kn_grain: np.ndarray = grain_field("the grain's normal spring (series method)", unit="N m-1")
    ks_grain: np.ndarray = grain_field("the grain's shear spring (series method)", unit="N m-1")
    plane_shear: np.ndarray = grain_field("shear spring force against each plane", unit="N",
                                          shape=(3,), axis=1)
    plane_fn: np.ndarray = grain_field("normal force on each plane", unit="N", axis=1)
    cyl_shear: np.ndarray = grain_field("shear spring force against each cylinder", unit="N",
                                        shape=(3,), axis=1)
    cyl_fn: np.ndarray = grain_field("normal force on each cylinder", unit="N", axis=1)

    @classmethod
    def allocate(cls, n: int, n_planes: int, n_cylinders: int, model) -> "GrainInteractions":
        """Arrays for ``n`` grains: fill values, the model's per-grain springs."""
        lead = {"plane_shear": (n_planes,), "plane_fn": (n_planes,),
                "cyl_shear": (n_cylinders,), "cyl_fn": (n_cylinders,)}
        arrays = {name: cls.empty_field(name, n, lead.get(name, ())) for name, _ in cls.grain_fields()}
        arrays["kn_grain"][:] = model.grain_normal_stiffness
        arrays["ks_grain"][:] = model.grain_shear_stiffness
        return cls(**arrays)


class _GrainArray:
    """An engine attribute that is a field of its :class:`GrainInteractions`."""

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, engine, owner=None):
        if engine is None:
            return self
        return getattr(engine.grains, self.name)

    def __set__(self, engine, value):
        setattr(engine.grains, self.name, value)


class DEMEngine:
    """Discrete element model of rigid spheres with the linear contact model.

    Parameters
    ----------
    state : ParticleState
        Grains (taken over, updated in place).
    walls : WallSet
        Fixed walls; with ``walls.cell`` (:meth:`WallSet.periodic_box`) the grains live
        in a cell periodic in x and y.
    model : LinearContactModel
        Contact law parameters.
    dt : float
        Time step [s]; refused (``TimestepError``) above the critical step
        unless ``force_timestep``.
    gravity : 3 floats
        [m s-2], default (0, 0, -9.81).
    local_damping : float
        Cundall local damping alpha in [0, 1).
    skin : float, optional
        Verlet skin [m]; default 0.1 x the smallest grain diameter.
    threads : int, optional
        Numba threads while :meth:`run` runs (the caller's count is restored after
        it); default: the caller's.
    runaway_overlap_ratio : float
        An overlap above this fraction of the smaller radius stops the run as a blow-up.
    fast_math : bool
        Run the pair and grain passes compiled with fast-math flags that keep NaN and
        infinity checks (:data:`erodem._jit.FASTMATH_FLAGS`): faster (benchmarks/RESULTS.md,
        "Speed levers"), the same physics, other round-off; default False, the exact
        kernels, bitwise equal to earlier versions. Settable between runs.
    parallel_min_grains : int
        From this many grains, with more than one Numba thread, the step's work is split in
        one chunk per thread; below it the step is one chunk, whose results do not depend on
        the thread count. Default :data:`PARALLEL_MIN_GRAINS` (a packing);
        a seepage run passes :data:`erodem.threads.RUN_PARALLEL_MIN_GRAINS`. Settable between
        runs.
    execution : "auto", "parallel" or "serial"
        How a step of several chunks runs them: "auto" (default) whichever is faster as the
        run goes (:class:`erodem.threads.ExecutionChooser`), or pinned. The bits are the same
        in every mode. Settable between runs.

    Building an engine puts Numba's OpenMP threading layer first, unless the user chose one
    or a layer is already running (:func:`erodem.threads.prefer_openmp`).
    """

    f_ext = _GrainArray()
    fluid_u = _GrainArray()
    fluid_n = _GrainArray()
    drag = _GrainArray()
    drag_beta = _GrainArray()
    kn_grain = _GrainArray()
    ks_grain = _GrainArray()
    plane_shear = _GrainArray()
    plane_fn = _GrainArray()
    cyl_shear = _GrainArray()
    cyl_fn = _GrainArray()

    def __init__(
        self,
        state: ParticleState,
        walls: WallSet | None = None,
        model: LinearContactModel | None = None,
        *,
        dt: float,
        gravity=GRAVITY_M_S2,
        local_damping: float = 0.0,
        skin: float | None = None,
        threads: int | None = None,
        force_timestep: bool = False,
        runaway_overlap_ratio: float = RUNAWAY_OVERLAP_RATIO,
        fast_math: bool = False,
        parallel_min_grains: int = PARALLEL_MIN_GRAINS,
    ):
        prefer_openmp()
        self.state = state
        self.walls = walls if walls is not None else WallSet()
        #: the periodic cell (None: bounded by the walls only) and the kernels' period and
        #: lower corner [m] (zeros without a cell)
        self.cell = self.walls.cell
        self._period = self.walls.period
        self._period_lo = self.walls.period_lo
        self.model = model if model is not None else LinearContactModel()
        self.clock = Clock(dt)
        self.gravity = np.asarray(gravity, dtype=np.float64).reshape(3)
        if not 0.0 <= local_damping < 1.0:
            raise ValueError(f"local_damping = {local_damping!r}; allowed range is [0, 1)")
        self.local_damping = float(local_damping)
        r_min = state.radius.min() if state.n else 1.0
        self.skin = float(skin) if skin is not None else DEFAULT_SKIN_FRACTION * 2.0 * r_min
        if not self.skin > 0:
            raise ValueError(f"skin = {skin!r}; must be > 0 m")
        if threads is not None and not 1 <= int(threads) <= numba.config.NUMBA_NUM_THREADS:
            raise ValueError(f"threads = {threads!r}; allowed range is 1..{numba.config.NUMBA_NUM_THREADS}")
        self.threads = None if threads is None else int(threads)
        if not int(parallel_min_grains) >= 1:
            raise ValueError(f"parallel_min_grains = {parallel_min_grains!r}; must be >= 1")
        #: from this many grains, with more than one Numba thread, the step is split in one
        #: chunk a thread (below it one chunk: the same results on any thread count)
        self.parallel_min_grains = int(parallel_min_grains)
        self.execution = "auto"
        self.force_timestep = bool(force_timestep)
        if not runaway_overlap_ratio > 0:
            raise ValueError(f"runaway_overlap_ratio = {runaway_overlap_ratio!r}; must be > 0")
        self.runaway_overlap_ratio = float(runaway_overlap_ratio)
        if not isinstance(fast_math, (bool, np.bool_)):
            raise ValueError(f"fast_math = {fast_math!r}; must be True or False")
        #: the fast-math twins of the step's passes (True) or the exact kernels (False)
        self.fast_math = bool(fast_math)
        self.n_rebuilds = 0
        #: the automatic step (:meth:`set_auto_timestep`), None for a fixed step
        self.auto_timestep: AutoTimestep | None = None
        self.timestep_record = TimestepRecord()
        self._params = self.model.kernel_params()
        self._status = np.zeros(4, dtype=np.int64)
        self.grains = GrainInteractions.allocate(state.n, len(self.walls.planes),
                                                 len(self.walls.cylinders), self.model)
        #: the fluid the drag law sees (set by :meth:`set_fluid`)
        self.fluid_density = WATER_DENSITY_KG_M3
        self.fluid_viscosity = WATER_VISCOSITY_PA_S
        self.drag_law = "none"
        #: hold each grain's drag coefficient beta over an exchange (``coupling.drag_update
        #: = "exchange"``): the law is evaluated at the first step after :meth:`set_fluid`,
        #: then f_d = beta (u - v) with the current velocity; False: the law every step
        self.hold_drag = False
        self._beta_fresh = False
        # per-thread force/moment buffers of the pair pass (sized at the next step)
        self._buf_f = np.zeros((0, 0, 3))
        self._buf_t = np.zeros((0, 0, 3))
        self._touched = np.zeros((0, 0), dtype=np.uint8)
        self._chunk_rows = np.zeros(1, dtype=np.int64)
        self._chunks_of = None
        # the grains that can touch a wall before the next list build (_walls_near)
        self._near = np.zeros(0, dtype=np.uint8)
        self._near_of = None
        self._check_cell(state.radius)
        self.neighbors = self._build_list(None)
        self.n_rebuilds += 1
        self._invalidate()

    # ------------------------------------------------------------ time
    @property
    def dt(self) -> float:
        """Time step [s]; a new step starts a new clock segment (time stays exact)."""
        return self.clock.dt

    @dt.setter
    def dt(self, value: float) -> None:
        self.clock.dt = value

    time = property(lambda self: self.clock.time, doc="Simulated time [s]: the clock's steps x dt.")
    steps = property(lambda self: self.clock.steps, doc="Steps taken.")

    # ------------------------------------------------------------ derived quantities
    def _invalidate(self, *, timestep_check: bool = True) -> None:
        """Forget what is derived from the grains and the model (masses, stiffnesses,
        list chunks and, with ``timestep_check``, the passed time-step check): after
        radii, densities, grains or the model change."""
        self._mass = None
        self._stiffness_of = None
        self._chunks_of = None
        self._near_of = None
        #: (list, critical step of its possible contacts [s]): the automatic step's bound,
        #: assessed once per list (at the start and at each rebuild)
        self._possible_critical = None
        if timestep_check:
            #: (list, dt) that passed the time-step check: checked once per list and step
            self._checked = None

    def _masses(self) -> tuple[np.ndarray, np.ndarray]:
        if self._mass is None:
            self._mass = self.state.mass
            self._inertia = self.state.inertia
        return self._mass, self._inertia

    def _stiffness(self, parallel: bool = False):
        """(pkn, pks, wkn, wks) [N m-1] of the current list: pair stiffnesses and the
        grains' wall stiffnesses, by the model's stiffness law, once per list."""
        nb = self.neighbors
        if self._stiffness_of is not nb:
            kernel = leapfrog.stiffness_kernel(self.model.stiffness_method, parallel)
            s, g = self.state, self.grains
            self._pkn, self._pks, self._wkn, self._wks = kernel(
                self._params, s.radius, g.kn_grain, g.ks_grain, nb.first, nb.col)
            self._stiffness_of = nb
        return self._pkn, self._pks, self._wkn, self._wks

    def set_radii(self, radius: np.ndarray) -> None:
        """Change the grains' radii [m] between runs (masses, stiffnesses and the
        neighbour list follow). A periodic cell too narrow for the new radii is refused
        (``PeriodicCellError``) before anything changes."""
        self._check_cell(np.broadcast_to(np.asarray(radius, np.float64), self.state.radius.shape))
        self.state.radius[:] = radius
        self._invalidate()
        self.rebuild()

    # --------------------------------------------------------------- running
    def run(self, nsteps: int) -> None:
        """Advance ``nsteps`` time steps.

        Raises ``TimestepError`` if the step exceeds the critical one for the
        current contacts, ``BlowUpError`` when the state becomes unphysical
        (the state is left as it was at the failing step, for diagnosis).
        """
        nsteps = int(nsteps)
        if nsteps < 0:
            raise ValueError(f"nsteps = {nsteps}; must be >= 0")
        with numba_threads(self.threads):
            self._run(nsteps)

    def run_for(self, duration: float) -> None:
        """Advance ``duration`` [s] of simulated time exactly, in whole steps.

        With an automatic step that has a quantum (:class:`AutoTimestep`), ``duration``
        must be a whole number of quanta: the step is chosen afresh at the start (it may
        grow) and divided by a whole number at a rebuild that lowers the bound (the
        steps left are multiplied by it), so the run ends exactly at ``duration``.
        Otherwise ``duration`` must be a whole number of the current step.
        """
        auto = self.auto_timestep
        if auto is not None and auto.quantum is not None:
            self.adapt_timestep(grow=True)
            quanta = duration / auto.quantum
            if not math.isclose(quanta, round(quanta), rel_tol=1e-9, abs_tol=1e-9):
                raise ValueError(f"duration = {duration!r} s is not a whole number of the "
                                 f"step quantum {auto.quantum!r} s")
        nsteps = duration / self.dt
        if not math.isclose(nsteps, round(nsteps), rel_tol=1e-9, abs_tol=1e-9):
            raise ValueError(f"duration = {duration!r} s is not a whole number of steps of {self.dt!r} s")
        self.run(round(nsteps))

    def _run(self, nsteps: int) -> None:
        if self._checked != (self.neighbors, self.dt):
            nsteps *= self._assess_timestep()
        done = 0
        while done < nsteps:
            if self.state.n == 0:
                self.clock.advance(nsteps - done)
                return
            k = self._advance(min(nsteps - done, MAX_STEPS_PER_CALL))
            done += k
            self.clock.advance(k)
            st = self._status
            if st[leapfrog.STATUS_BLOWUP] != leapfrog.BLOWUP_NONE:
                self._raise_blowup()
            if st[leapfrog.STATUS_REBUILD]:
                self.rebuild()
                nsteps = done + (nsteps - done) * self._assess_timestep()

    @property
    def execution(self) -> str:
        """How a step of several chunks runs them: "auto", "parallel" or "serial"."""
        return self._execution

    @execution.setter
    def execution(self, value: str) -> None:
        modes = {"auto": None, "parallel": True, "serial": False}
        if value not in modes:
            raise ValueError(f"execution = {value!r}; allowed: {sorted(modes)}")
        self._execution = value
        self.chooser = ExecutionChooser(modes[value])

    def chunks_for(self, grains: int) -> int:
        """How many chunks a step of ``grains`` grains is split in: one per Numba thread from
        ``parallel_min_grains`` grains, else one."""
        threads = numba.get_num_threads()
        return threads if threads > 1 and grains >= self.parallel_min_grains else 1

    @property
    def chunks(self) -> int:
        """How many chunks the step's work is split in now (:meth:`chunks_for`)."""
        return self.chunks_for(self.state.n)

    def runs_parallel(self) -> bool:
        """Whether the next kernel call runs its chunks on parallel threads."""
        return self.chunks > 1 and self.chooser.parallel()

    def _advance(self, nsteps: int) -> int:
        s, nb, g = self.state, self.neighbors, self.grains
        packed = self.walls.kernel_arrays()
        pp, pn, pf, pa, cc, cr, cf, ca, pass_radius = packed
        near = self._walls_near(packed)
        self._status[:] = 0
        nthreads = self.chunks
        parallel = nthreads > 1 and self.chooser.parallel()
        if self._buf_f.shape[:2] != (nthreads, s.n) or self._chunks_of is not nb:
            self._buf_f = np.zeros((nthreads, s.n, 3))
            self._buf_t = np.zeros((nthreads, s.n, 3))
            self._touched = np.zeros((nthreads, s.n), dtype=np.uint8)
            self._chunk_rows = nb.chunk_rows(nthreads)
            self._chunks_of = nb
        pkn, pks, wkn, wks = self._stiffness(parallel)
        mass, inertia = self._masses()
        # the kernel's argument bundles (erodem.integrate.bundles): a field the step
        # needs is one field there and one keyword here
        ctl = bundles.StepControls(
            dt=self.dt, gx=float(self.gravity[0]), gy=float(self.gravity[1]),
            gz=float(self.gravity[2]), local_damping=self.local_damping,
            half_skin2=(0.5 * self.skin) * (0.5 * self.skin),
            max_overlap_ratio=self.runaway_overlap_ratio, period_x=float(self._period[0]),
            period_y=float(self._period[1]), period_z=float(self._period[2]))
        grains = bundles.Grains(
            x=s.x, v=s.v, omega=s.omega, radius=s.radius, mass=mass, inertia=inertia,
            friction=s.friction, fixed=s.fixed, wall_kn=wkn, wall_ks=wks, force=s.force,
            torque=s.torque)
        contacts = bundles.Contacts(
            row_ptr=nb.row_ptr, col=nb.col, kn=pkn, ks=pks, shear=nb.shear,
            half_overlap=nb.half_overlap, normal_force=nb.normal_force, x_build=nb.x_build,
            chunk_rows=self._chunk_rows, buf_f=self._buf_f, buf_t=self._buf_t,
            touched=self._touched)
        walls = bundles.Walls(
            plane_point=pp, plane_normal=pn, plane_friction=pf, plane_active=pa,
            plane_shear=g.plane_shear, plane_fn=g.plane_fn, cyl_center=cc, cyl_radius=cr,
            cyl_friction=cf, cyl_active=ca, cyl_shear=g.cyl_shear, cyl_fn=g.cyl_fn,
            plane_pass_radius=pass_radius, near=near)
        fluid = bundles.Fluid(
            f_ext=g.f_ext, u=g.fluid_u, porosity=g.fluid_n, drag=g.drag, drag_beta=g.drag_beta,
            density=self.fluid_density, viscosity=self.fluid_viscosity,
            hold_beta=int(self.hold_drag and self._beta_fresh))
        if self.hold_drag and not self._beta_fresh:
            nsteps = 1  # the exchange's first step evaluates the law, the rest hold its beta
        kernel = leapfrog.step_kernels(self.drag_law, self.fast_math)
        t0 = time.perf_counter()
        done = kernel(parallel, nsteps, ctl, self._params, grains, contacts, walls, fluid, self._status)
        if nthreads > 1:
            self.chooser.record(parallel, done, time.perf_counter() - t0)
        self._beta_fresh = self.hold_drag
        return done

    def _walls_near(self, packed: tuple) -> np.ndarray:
        """uint8[n]: 1 for the grains that can touch a wall before the next list build
        (:func:`erodem.domain.walls.grains_near_walls`, within the skin of one). Made again
        when the list, the walls (``packed``: :meth:`WallSet.kernel_arrays`, a new tuple
        whenever a wall changed), the grains or the skin change; between builds a grain moves
        less than half the skin from its build position, so the flags stay exact and the
        step's wall forces are bit for bit those of evaluating every grain."""
        s, nb = self.state, self.neighbors
        key = self._near_of
        if not (key is not None and key[0] is nb and key[1] is packed and key[2] is s.x
                and key[3] == (s.n, self.skin)):
            if self._near.shape[0] != s.n:
                self._near = np.zeros(s.n, dtype=np.uint8)
            pp, pn, _, pa, cc, cr, _, ca, pass_radius = packed
            g = self.grains
            grains_near_walls(s.x, s.radius, WALL_REACH_OVER_SKIN * self.skin, pp, pn, pa, pass_radius, g.plane_shear,
                              g.plane_fn, cc, cr, ca, g.cyl_shear, g.cyl_fn, self._near)
            self._near_of = (nb, packed, s.x, (s.n, self.skin))
        return self._near

    def _raise_blowup(self) -> None:
        st = self._status
        code, idx = int(st[leapfrog.STATUS_BLOWUP]), int(st[leapfrog.STATUS_INDEX])
        s = self.state
        when = f"at t = {self.time:.6g} s (step {self.steps})"
        if code == leapfrog.BLOWUP_OVERLAP:
            i, j = int(self.neighbors.first[idx]), int(self.neighbors.col[idx])
            ov = 2.0 * self.neighbors.half_overlap[idx]
            msg = (
                f"runaway overlap {when}: grains {s.ids[i]} and {s.ids[j]} (slots {i}, {j}) "
                f"overlap by {ov:.3g} m, more than {self.runaway_overlap_ratio} x the smaller radius "
                f"{min(s.radius[i], s.radius[j]):.3g} m. The time step is probably too large "
                f"for the stiffness, or grains were generated overlapping."
            )
            raise BlowUpError(msg, kind="overlap", grain=i, step=self.steps)
        if code == leapfrog.BLOWUP_NONFINITE:
            msg = (
                f"non-finite position or velocity {when}: grain {s.ids[idx]} (slot {idx}) at "
                f"x = {s.x[idx]}, v = {s.v[idx]}."
            )
            raise BlowUpError(msg, kind="nonfinite", grain=idx, step=self.steps)
        wall = self.walls.names[int(st[leapfrog.STATUS_WALL])]
        msg = (
            f"grain {s.ids[idx]} (slot {idx}) passed through wall {wall!r} {when}: "
            f"x = {s.x[idx]}, r = {s.radius[idx]:.3g} m. The time step is probably too large."
        )
        raise BlowUpError(msg, kind="wall_escape", grain=idx, step=self.steps)

    def rebuild(self) -> None:
        """Rebuild the Verlet list now (history carried over; in a periodic cell the
        grains are wrapped into it first)."""
        self.neighbors = self._build_list(self.neighbors)
        self.n_rebuilds += 1

    def _check_cell(self, radius: np.ndarray) -> None:
        """Refuse a periodic cell too narrow for grains of ``radius`` [m] and the skin
        (:meth:`~erodem.domain.periodic.PeriodicCell.check_minimum_image`)."""
        if self.cell is not None and radius.size:
            self.cell.check_minimum_image(2.0 * float(radius.max()), self.skin)

    def _build_list(self, previous: VerletList | None) -> VerletList:
        """A Verlet list of the current grains (history carried from ``previous``). In a
        periodic cell the grains are first wrapped into it: ``image`` counts the crossing
        and ``x_ref`` moves with ``x``, so unwrapped positions and displacements are kept;
        the new list's build positions are the wrapped ones (the skin criterion)."""
        s = self.state
        if self.cell is None:
            return VerletList(s.x, s.radius, self.skin, previous)
        wrap_positions_and_reference(s.x, s.x_ref, s.image, self._period, self._period_lo)
        return VerletList(s.x, s.radius, self.skin, previous, period=self._period,
                          period_lo=self._period_lo, wrapped=True)

    def set_contact_model(self, model) -> None:
        """Use another contact model from the next step on (e.g. a softer one while a
        specimen is packed); the shear-spring histories are kept as they are."""
        self.model = model
        self._params = model.kernel_params()
        # the per-grain springs (series method) and the cached pair and wall stiffnesses
        # follow the new model at once
        self.kn_grain[:] = model.grain_normal_stiffness
        self.ks_grain[:] = model.grain_shear_stiffness
        self._invalidate()

    # ---------------------------------------------------------- time step
    def critical_timestep(self, possible: bool = False) -> TimestepEstimate:
        """Critical step of the current contacts [s], or with ``possible`` of every
        contact that can form before the next list rebuild.

        Per grain, dt_i = min(sqrt(m/sum k_n), sqrt(I/(r^2 sum k_s))); a grain
        with no contact is assessed as touching one wall (its stiffest likely contact).
        With ``possible`` the sums run over every pair of the Verlet list (no contact
        can form outside it before the next rebuild) and the walls touched, at least one:
        the bound then holds until the next rebuild, whatever touches meanwhile (the
        automatic step uses it; docs/dem.md).
        """
        s, nb = self.state, self.neighbors
        if s.n == 0:
            return TimestepEstimate(math.inf, -1, 0)
        pkn, pks, wkn, wks = self._stiffness()
        mass, inertia = self._masses()
        if possible:
            kn_sum, ks_sum = leapfrog.contact_stiffness_sums(
                nb.first, nb.col, np.ones(nb.col.shape[0]), pkn, pks, wkn, wks,
                np.zeros((0, s.n)), np.zeros((0, s.n)),
            )
            walls = np.maximum((self.plane_fn > 0).sum(axis=0) + (self.cyl_fn > 0).sum(axis=0), 1)
            kn_sum += walls * wkn
            ks_sum += walls * wks
        else:
            kn_sum, ks_sum = leapfrog.contact_stiffness_sums(
                nb.first, nb.col, nb.half_overlap, pkn, pks, wkn, wks, self.plane_fn, self.cyl_fn,
            )
            lonely = kn_sum == 0.0
            kn_sum[lonely] = wkn[lonely]
            ks_sum[lonely] = wks[lonely]
        dt_i = np.minimum(
            np.sqrt(mass / kn_sum), np.sqrt(inertia / (s.radius**2 * ks_sum))
        )
        dt_i[s.fixed != 0] = np.inf
        i = int(np.argmin(dt_i))
        ncontacts = int(np.count_nonzero(nb.half_overlap[nb.first == i] > 0)) + int(
            np.count_nonzero(nb.half_overlap[nb.col == i] > 0)
        )
        return TimestepEstimate(float(dt_i[i]), i, ncontacts)

    def _assess_timestep(self) -> int:
        """The fixed step checked, or the automatic one adapted, for the current list;
        returns the whole number the step was divided by (the steps left grow by it)."""
        if self.auto_timestep is None:
            self.check_timestep()
            return 1
        return self.adapt_timestep()

    def set_auto_timestep(self, safety: float, quantum: float | None = None,
                          largest: float | None = None) -> float:
        """Choose the step automatically from now on (:class:`AutoTimestep`): at once, at
        every list rebuild and, with a quantum, at the start of each :meth:`run_for`;
        at most ``largest`` [s] when given. Returns the step [s] chosen now."""
        self.auto_timestep = AutoTimestep(float(safety), None if quantum is None else float(quantum),
                                          None if largest is None else float(largest))
        self.adapt_timestep(grow=True)
        return self.dt

    def adapt_timestep(self, grow: bool | None = None) -> int:
        """Set the automatic step for the current contacts; returns the whole number the
        step was divided by (1 when it did not shrink by a division).

        Without a quantum the step is ``safety x critical``, up or down. With one, a step
        may grow only with ``grow=True`` (at the start of a period); otherwise, if the
        bound fell below it, it is divided by the smallest whole number that brings it
        under the bound (so the period in progress is still covered by whole steps).
        A fixed-step engine is left as it is (returns 1).
        """
        auto = self.auto_timestep
        if auto is None:
            return 1
        if self._possible_critical is None or self._possible_critical[0] is not self.neighbors:
            self._possible_critical = (self.neighbors, self.critical_timestep(possible=True).critical)
        critical = self._possible_critical[1]
        if not math.isfinite(critical):  # no grain can move: keep the step
            self._checked = (self.neighbors, self.dt)
            return 1
        divided = 1
        if auto.quantum is None or grow:
            new = auto.step_for(critical)
        else:
            divided = steps_per_period(self.dt, auto.safety * critical)
            new = self.dt / divided
        if new != self.dt:
            self.timestep_record.changes += 1
        self.dt = new
        self.timestep_record.note(new)
        self._checked = (self.neighbors, self.dt)
        return divided

    def check_timestep(self) -> None:
        """Raise ``TimestepError`` if dt exceeds the critical step (unless forced)."""
        if self.force_timestep:
            return
        est = self.critical_timestep()
        if self.dt > est.critical:
            raise TimestepError(est.message(self.dt))
        self._checked = (self.neighbors, self.dt)

    # ------------------------------------------------------ adding/removing
    def add_grains(self, new: ParticleState) -> np.ndarray:
        """Append grains (fresh ids); returns their slots. The list is rebuilt. A periodic
        cell too narrow for the new grains is refused (``PeriodicCellError``) before any is
        added."""
        self._check_cell(new.radius)
        slots = self.state.append(new)
        self.grains.grow(new.n, {"kn_grain": np.full(new.n, self.model.grain_normal_stiffness),
                                 "ks_grain": np.full(new.n, self.model.grain_shear_stiffness)})
        self._invalidate()
        self.rebuild()
        return slots

    def remove_grains(self, remove: np.ndarray) -> ParticleState:
        """Remove grains where ``remove`` (bool[n]) is True; returns them as a state.

        The other grains keep their contacts and shear history.
        """
        remove = np.asarray(remove, dtype=bool)
        gone = self.state.copy()
        gone.compact(remove)
        keep = ~remove
        old_to_new = self.state.compact(keep)
        self.grains.compact(keep)
        self.neighbors.remap(old_to_new, self.state.x)
        self._invalidate(timestep_check=False)  # fewer grains cannot lower the critical step
        return gone

    # ------------------------------------------------------------ checkpoint protocol
    def checkpoint_state(self) -> dict:
        """The engine's state for a checkpoint: grains, per-grain arrays, clock, fluid
        parameters and the pair shear histories.

        The neighbour list is rebuilt first, so that the resumed run (which builds its
        list afresh) continues from exactly this engine's state.
        """
        self.rebuild()
        nb = self.neighbors
        return {
            "state": self.state.checkpoint_state(),
            "grains": self.grains.checkpoint_state(),
            "clock": self.clock.checkpoint_state(),
            "timestep": self.timestep_record.checkpoint_state(),
            "fluid": {"drag_law": self.drag_law, "density": self.fluid_density,
                      "viscosity": self.fluid_viscosity, "beta_fresh": int(self._beta_fresh)},
            "pairs": {"first": nb.first, "second": nb.col, "shear": nb.shear},
        }

    def restore_state(self, saved) -> None:
        """Continue from :meth:`checkpoint_state` (same walls and model).

        Raises ``ValueError`` when the rebuilt neighbour list differs from the saved
        one, ``KeyError`` when a part is missing.
        """
        self.state.restore_state(saved["state"])
        self.grains.restore_state(saved["grains"])
        self.clock.restore_state(saved["clock"])
        if "timestep" in saved:  # checkpoints before the automatic step have none
            self.timestep_record.restore_state(saved["timestep"])
        fluid = saved["fluid"]
        self.drag_law = drag_law(str(fluid["drag_law"])).name
        self.fluid_density = float(fluid["density"])
        self.fluid_viscosity = float(fluid["viscosity"])
        # whether the held coefficients are this exchange's (hold_drag is the model's
        # setting, not the checkpoint's; checkpoints before coupling.drag_update: no)
        self._beta_fresh = bool(int(fluid.get("beta_fresh", 0)))
        self._invalidate()
        self._check_cell(self.state.radius)
        self.neighbors = self._build_list(None)
        self.n_rebuilds += 1
        pairs, nb = saved["pairs"], self.neighbors
        if not (np.array_equal(nb.first, pairs["first"]) and np.array_equal(nb.col, pairs["second"])):
            raise ValueError("the rebuilt neighbour list differs from the saved one")
        nb.set_history(np.asarray(pairs["shear"]))

    #: the Verlet list's arrays a snapshot keeps (:meth:`snapshot`)
    _LIST_FIELDS = ("row_ptr", "col", "shear", "first", "half_overlap", "normal_force", "x_build",
                    "period")

    def snapshot(self) -> dict:
        """The engine's whole dynamic state, exactly, without disturbing it: the
        :meth:`checkpoint_state` parts (copies), the neighbour list as built (no rebuild),
        the walls' positions and activity, gravity and local damping.

        Unlike :meth:`checkpoint_state` (which rebuilds the list first), taking a snapshot
        changes nothing, so a run that takes them and one that does not stay bitwise equal,
        and :meth:`restore_snapshot` continues exactly where the snapshot was taken (the
        resumable packing, :mod:`erodem.specimen.resume`). Same engine structure expected
        on restore: the same grains count, walls and contact model.
        """
        nb = self.neighbors
        planes = self.walls.planes
        return {
            "state": _copied(self.state.checkpoint_state()),
            "grains": _copied(self.grains.checkpoint_state()),
            "clock": self.clock.checkpoint_state(),
            "list": {**{k: np.array(getattr(nb, k)) for k in self._LIST_FIELDS}, "skin": nb.skin},
            "plane_point": np.array([w.point for w in planes], dtype=np.float64).reshape(-1, 3),
            "plane_active": np.array([w.active for w in planes], dtype=bool),
            "wall_friction": np.array([w.friction for w in planes + self.walls.cylinders]),
            "gravity": self.gravity.copy(),
            "local_damping": self.local_damping,
            "n_rebuilds": self.n_rebuilds,
        }

    def restore_snapshot(self, saved) -> None:
        """Continue exactly from :meth:`snapshot`. Raises ``ValueError`` when the engine's
        grain count or walls differ from the snapshot's."""
        n = int(np.asarray(saved["state"]["x"]).shape[0])
        if n != self.state.n or len(saved["plane_point"]) != len(self.walls.planes):
            raise ValueError(f"the snapshot holds {n} grains and {len(saved['plane_point'])} planes; "
                             f"this engine {self.state.n} and {len(self.walls.planes)}")
        self.state.restore_state(saved["state"])
        self.grains.restore_state(saved["grains"])
        self.clock.restore_state(saved["clock"])
        nb = VerletList.__new__(VerletList)
        lst = saved["list"]
        for k in self._LIST_FIELDS:
            setattr(nb, k, np.ascontiguousarray(np.asarray(lst[k]), dtype=np.asarray(lst[k]).dtype))
        nb.skin = float(lst["skin"])
        self.neighbors = nb
        for w, p, a in zip(self.walls.planes, np.asarray(saved["plane_point"]),
                           np.asarray(saved["plane_active"])):
            w.point = (float(p[0]), float(p[1]), float(p[2]))
            w.active = bool(a)
        for w, f in zip(self.walls.planes + self.walls.cylinders, np.asarray(saved["wall_friction"])):
            w.friction = float(f)
        self.gravity[:] = np.asarray(saved["gravity"], dtype=np.float64)
        self.local_damping = float(saved["local_damping"])
        self.n_rebuilds = int(saved["n_rebuilds"])
        self._invalidate()

    # ------------------------------------------------------------ walls
    def remove_wall(self, name: str) -> None:
        """Deactivate a wall (e.g. ``"lid"``) and drop its contact history."""
        self.walls.remove(name)
        for k, w in enumerate(self.walls.planes):
            if w.name == name:
                self.plane_shear[k] = 0.0
                self.plane_fn[k] = 0.0
        for k, w in enumerate(self.walls.cylinders):
            if w.name == name:
                self.cyl_shear[k] = 0.0
                self.cyl_fn[k] = 0.0

    def screen_wall(self, name: str, pass_radius: float) -> None:
        """Make plane ``name`` a screen: grains of radius below ``pass_radius`` [m] pass
        through it (their contact history with it is dropped), larger ones rest on it."""
        if not pass_radius >= 0.0:
            raise ValueError(f"pass_radius = {pass_radius!r}; must be >= 0 m")
        for k, w in enumerate(self.walls.planes):
            if w.name == name:
                w.passes_below = float(pass_radius)
                small = self.state.radius < pass_radius
                self.plane_shear[k, small] = 0.0
                self.plane_fn[k, small] = 0.0
                return
        raise KeyError(f"no plane named {name!r}; planes: {[w.name for w in self.walls.planes]}")

    def wall_normal_force(self, name: str) -> float:
        """Sum of the normal contact forces the grains exert on a wall [N]."""
        for k, w in enumerate(self.walls.planes):
            if w.name == name:
                return float(self.plane_fn[k].sum())
        for k, w in enumerate(self.walls.cylinders):
            if w.name == name:
                return float(self.cyl_fn[k].sum())
        raise KeyError(f"no wall named {name!r}; walls: {self.walls.names}")

    # ------------------------------------------------------------ fluid
    def set_fluid(self, u: np.ndarray, porosity: np.ndarray, static_force: np.ndarray,
                  *, density: float, viscosity: float, drag: str = "di_felice") -> None:
        """Freeze the fluid seen by each grain until the next exchange.

        ``u`` interstitial velocity [m s-1] (n, 3), ``porosity`` (n,),
        ``static_force`` pressure-gradient + buoyancy force [N] (n, 3); ``drag`` a
        registered drag law (:data:`erodem.coupling.drag.DRAG_LAWS`).
        """
        n = self.state.n
        drag_law(drag)  # a registered name, or ValueError naming the allowed ones
        self.fluid_u = np.ascontiguousarray(np.asarray(u, np.float64).reshape(n, 3))
        self.fluid_n = np.ascontiguousarray(np.asarray(porosity, np.float64).reshape(n))
        self.f_ext = np.ascontiguousarray(np.asarray(static_force, np.float64).reshape(n, 3))
        self.fluid_density = float(density)
        self.fluid_viscosity = float(viscosity)
        self.drag_law = drag
        self._beta_fresh = False  # a held drag coefficient is taken afresh at the next step

    # -------------------------------------------------------- diagnostics
    def energy(self) -> dict[str, float]:
        """Energies [J] at the time of the last force evaluation t (leapfrog-synchronised).

        ``kinetic`` with v(t) = v(t+dt/2) - F dt/(2m) (F the resultant before local
        damping, so exact without it); ``elastic`` stored in the
        normal and shear springs (exact for the linear model); ``gravitational``
        m g . x(t) relative to the origin, of the unwrapped position in a periodic cell
        (continuous across a face when gravity has a lateral part).
        """
        s, nb = self.state, self.neighbors
        mass, inertia = self._masses()
        v_t = s.v - 0.5 * self.dt * s.force / mass[:, None]
        w_t = s.omega - 0.5 * self.dt * s.torque / inertia[:, None]
        v_t[s.fixed != 0] = 0.0
        w_t[s.fixed != 0] = 0.0
        x_t = s.x - self.dt * s.v
        if self.cell is not None:
            x_t += s.image * self._period
        pkn, pks, wkn, wks = self._stiffness()
        elastic = _elastic_energy(nb.half_overlap, nb.shear, pkn, pks, wkn, wks, self.plane_fn,
                                  self.plane_shear, self.cyl_fn, self.cyl_shear)
        return {
            "kinetic": s.kinetic_energy(v_t, w_t),
            "elastic": float(elastic),
            "gravitational": float(-np.sum(mass * (x_t @ self.gravity))),
        }

    def unbalanced_force_ratio(self) -> float:
        """Mean |resultant force| over mean contact normal force [-] (PFC's 'mean ratio')."""
        nb = self.neighbors
        active = nb.normal_force[nb.half_overlap > 0]
        walls = np.concatenate([self.plane_fn.ravel(), self.cyl_fn.ravel()])
        contact = np.concatenate([active, walls[walls > 0]])
        if contact.size == 0:
            return math.inf
        free = self.state.fixed == 0
        resultant = np.linalg.norm(self.state.force[free], axis=1).mean() if free.any() else 0.0
        return float(resultant / contact.mean())


def _copied(parts: dict) -> dict:
    """``parts`` with its arrays copied (scalars as they are)."""
    return {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in parts.items()}


def _elastic_energy(half_overlap, shear, pkn, pks, wkn, wks, plane_fn, plane_shear, cyl_fn,
                    cyl_shear):
    """Spring energy 1/2 k_n delta^2 + |F_s|^2/(2 k_s) over pairs and walls [J]."""
    on = half_overlap > 0
    delta = 2.0 * half_overlap[on]
    total = float(np.sum(0.5 * pkn[on] * delta**2 + 0.5 * np.sum(shear[on] ** 2, axis=1) / pks[on]))
    for fn_w, sh_w in ((plane_fn, plane_shear), (cyl_fn, cyl_shear)):
        for w in range(fn_w.shape[0]):
            i = fn_w[w] > 0
            total += float(np.sum(0.5 * fn_w[w, i] ** 2 / wkn[i] + 0.5 * np.sum(sh_w[w, i] ** 2, axis=1) / wks[i]))
    return total
