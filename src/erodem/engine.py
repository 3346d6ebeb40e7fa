"""The DEM engine: grains, walls, contact law, neighbour lists and the time loop.

:class:`DEMEngine` is orchestration only: it validates, allocates and calls the
compiled kernels of :mod:`erodem.integrate.leapfrog`, rebuilding the Verlet list
(:mod:`erodem.neighbors.multilevel`) when a grain has moved half the skin.

Fluid coupling hooks: :meth:`DEMEngine.set_fluid` freezes, per grain, the
interstitial fluid velocity and porosity (for the drag, re-evaluated every step
from the grain's current velocity) and a static force (pressure gradient and
buoyancy); ``engine.drag`` and ``engine.drag_beta`` return what the grains felt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from erodem.contact.linear import LinearContactModel, pair_stiffness, wall_stiffness
from erodem.coupling.drag import DRAG_DI_FELICE, DRAG_NONE
from erodem.domain.walls import WallSet
from erodem.integrate import leapfrog
from erodem.neighbors.multilevel import VerletList
from erodem.state import ParticleState
from erodem.units import GRAVITY_M_S2

#: default Verlet skin as a fraction of the smallest grain diameter
#: (LAMMPS granular examples and the peers' scripts use 0.1 d)
DEFAULT_SKIN_FRACTION = 0.1
#: an overlap beyond this fraction of the smaller radius is a blow-up: the
#: linear model has no meaning there (typical overlaps are < 1 % of r)
RUNAWAY_OVERLAP_RATIO = 0.5
#: below this many grains the serial kernels are used: a parallel launch costs
#: ~10-50 us per pass, more than the work of a few thousand grains
PARALLEL_MIN_GRAINS = 4000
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


class DEMEngine:
    """Discrete element model of rigid spheres with the linear contact model.

    Parameters
    ----------
    state : ParticleState
        Grains (taken over, updated in place).
    walls : WallSet
        Fixed walls.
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
        Numba threads; default: all Numba sees.
    runaway_overlap_ratio : float
        An overlap above this fraction of the smaller radius stops the run as a blow-up.
    """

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
    ):
        self.state = state
        self.walls = walls if walls is not None else WallSet()
        self.model = model if model is not None else LinearContactModel()
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt = {dt!r}; must be a finite time step > 0 s")
        self.dt = float(dt)
        self.gravity = np.asarray(gravity, dtype=np.float64).reshape(3)
        if not 0.0 <= local_damping < 1.0:
            raise ValueError(f"local_damping = {local_damping!r}; allowed range is [0, 1)")
        self.local_damping = float(local_damping)
        r_min = state.radius.min() if state.n else 1.0
        self.skin = float(skin) if skin is not None else DEFAULT_SKIN_FRACTION * 2.0 * r_min
        if not self.skin > 0:
            raise ValueError(f"skin = {skin!r}; must be > 0 m")
        if threads is not None:
            numba.set_num_threads(int(threads))
        self.force_timestep = bool(force_timestep)
        if not runaway_overlap_ratio > 0:
            raise ValueError(f"runaway_overlap_ratio = {runaway_overlap_ratio!r}; must be > 0")
        self.runaway_overlap_ratio = float(runaway_overlap_ratio)
        self.time = 0.0
        self.steps = 0
        self.n_rebuilds = 0
        self._params = self.model.kernel_params()
        self._status = np.zeros(4, dtype=np.int64)
        self._allocate_per_grain()
        self.neighbors = VerletList(state.x, state.radius, self.skin)
        self.n_rebuilds += 1
        self._derived_dirty = True
        #: (list, dt) that passed the time-step check: checked once per list and step
        self._checked = None

    # ------------------------------------------------------------ allocation
    def _allocate_per_grain(self) -> None:
        n = self.state.n
        self.f_ext = np.zeros((n, 3))
        self.fluid_u = np.zeros((n, 3))
        self.fluid_n = np.ones(n)
        self.drag = np.zeros((n, 3))
        self.drag_beta = np.zeros(n)
        self._drag_model = DRAG_NONE
        self._rho_f = 1000.0
        self._mu_f = 1e-3
        self.kn_grain = np.full(n, self.model.grain_normal_stiffness)
        self.ks_grain = np.full(n, self.model.grain_shear_stiffness)
        self.plane_shear = np.zeros((len(self.walls.planes), n, 3))
        self.plane_fn = np.zeros((len(self.walls.planes), n))
        self.cyl_shear = np.zeros((len(self.walls.cylinders), n, 3))
        self.cyl_fn = np.zeros((len(self.walls.cylinders), n))
        # per-thread force/moment buffers of the pair pass (sized at the next step)
        self._buf_f = np.zeros((0, 0, 3))
        self._buf_t = np.zeros((0, 0, 3))
        self._chunk_rows = np.zeros(1, dtype=np.int64)
        self._chunks_of = None

    def _refresh_derived(self) -> None:
        s = self.state
        self._mass = s.mass
        self._inertia = s.inertia
        self._derived_dirty = False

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
        if self._derived_dirty:
            self._refresh_derived()
        if self._checked != (self.neighbors, self.dt):
            self.check_timestep()
        done = 0
        while done < nsteps:
            if self.state.n == 0:
                self.steps += nsteps - done
                self.time += (nsteps - done) * self.dt
                return
            k = self._advance(min(nsteps - done, MAX_STEPS_PER_CALL))
            done += k
            self.steps += k
            self.time += k * self.dt
            st = self._status
            if st[leapfrog.STATUS_BLOWUP] != leapfrog.BLOWUP_NONE:
                self._raise_blowup()
            if st[leapfrog.STATUS_REBUILD]:
                self.rebuild()
                self.check_timestep()

    def _advance(self, nsteps: int) -> int:
        s, nb = self.state, self.neighbors
        pp, pn, pf, pa = self.walls.plane_arrays()
        cc, cr, cf, ca = self.walls.cylinder_arrays()
        self._status[:] = 0
        parallel = s.n >= PARALLEL_MIN_GRAINS and numba.get_num_threads() > 1
        nthreads = numba.get_num_threads() if parallel else 1
        if self._buf_f.shape[:2] != (nthreads, s.n) or self._chunks_of is not nb:
            self._buf_f = np.zeros((nthreads, s.n, 3))
            self._buf_t = np.zeros((nthreads, s.n, 3))
            self._chunk_rows = nb.chunk_rows(nthreads)
            stiffness = leapfrog.list_stiffness if parallel else leapfrog.list_stiffness_serial
            self._pkn, self._pks = stiffness(
                self._params, s.radius, self.kn_grain, self.ks_grain, nb.first, nb.col
            )
            self._chunks_of = nb
        return leapfrog.advance(
            parallel, nsteps, self.dt, self.gravity,
            s.x, s.v, s.omega, s.radius, self._mass, self._inertia, s.friction, s.fixed,
            self.kn_grain, self.ks_grain, s.force, s.torque,
            nb.row_ptr, nb.col, self._pkn, self._pks, self._chunk_rows, nb.shear, nb.half_overlap, nb.normal_force,
            self._buf_f, self._buf_t, nb.x_build, 0.5 * self.skin,
            self._params, self.local_damping, self.runaway_overlap_ratio,
            pp, pn, pf, pa, self.plane_shear, self.plane_fn,
            cc, cr, cf, ca, self.cyl_shear, self.cyl_fn,
            self.f_ext, self._drag_model, self.fluid_u, self.fluid_n, self._rho_f, self._mu_f,
            self.drag, self.drag_beta, self._status,
        )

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
        """Rebuild the Verlet list now (history carried over)."""
        self.neighbors = VerletList(self.state.x, self.state.radius, self.skin, self.neighbors)
        self.n_rebuilds += 1

    def set_contact_model(self, model) -> None:
        """Use another contact model from the next step on (e.g. a softer one while a
        specimen is packed); the shear-spring histories are kept as they are."""
        self.model = model
        self._params = model.kernel_params()
        # the per-grain springs (series method) and the cached pair stiffnesses of the list
        # follow the new model at once, as the walls do (they read the parameters each step)
        self.kn_grain[:] = model.grain_normal_stiffness
        self.ks_grain[:] = model.grain_shear_stiffness
        self._chunks_of = None

    # ---------------------------------------------------------- time step
    def critical_timestep(self) -> TimestepEstimate:
        """Critical step of the current contacts [s].

        Per grain, dt_i = min(sqrt(m/sum k_n), sqrt(I/(r^2 sum k_s))); a grain
        with no contact is assessed as touching one wall (its stiffest likely contact).
        """
        s, nb = self.state, self.neighbors
        if s.n == 0:
            return TimestepEstimate(math.inf, -1, 0)
        if self._derived_dirty:
            self._refresh_derived()
        kn_sum, ks_sum = leapfrog.contact_stiffness_sums(
            s.radius, self.kn_grain, self.ks_grain, nb.first, nb.col, nb.half_overlap,
            self._params, self.plane_fn, self.cyl_fn,
        )
        lonely = kn_sum == 0.0
        if np.any(lonely):
            kw_n, kw_s = leapfrog.wall_stiffness_array(
                self._params, s.radius[lonely], self.kn_grain[lonely], self.ks_grain[lonely]
            )
            kn_sum[lonely] = kw_n
            ks_sum[lonely] = kw_s
        dt_i = np.minimum(
            np.sqrt(self._mass / kn_sum), np.sqrt(self._inertia / (s.radius**2 * ks_sum))
        )
        dt_i[s.fixed != 0] = np.inf
        i = int(np.argmin(dt_i))
        ncontacts = int(np.count_nonzero(nb.half_overlap[nb.first == i] > 0)) + int(
            np.count_nonzero(nb.half_overlap[nb.col == i] > 0)
        )
        return TimestepEstimate(float(dt_i[i]), i, ncontacts)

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
        """Append grains (fresh ids); returns their slots. The list is rebuilt."""
        old_n = self.state.n
        slots = self.state.append(new)
        self._grow_per_grain(old_n)
        self._derived_dirty = True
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
        for name in ("f_ext", "fluid_u", "fluid_n", "drag", "drag_beta", "kn_grain", "ks_grain"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))
        for name in ("plane_shear", "plane_fn", "cyl_shear", "cyl_fn"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[:, keep]))
        self.neighbors.remap(old_to_new, self.state.x)
        self._derived_dirty = True
        return gone

    def _grow_per_grain(self, old_n: int) -> None:
        add = self.state.n - old_n
        pad = lambda a, fill=0.0: np.concatenate(  # noqa: E731
            [a, np.full((add,) + a.shape[1:], fill, dtype=a.dtype)]
        )
        self.f_ext = pad(self.f_ext)
        self.fluid_u = pad(self.fluid_u)
        self.fluid_n = pad(self.fluid_n, 1.0)
        self.drag = pad(self.drag)
        self.drag_beta = pad(self.drag_beta)
        self.kn_grain = pad(self.kn_grain, self.model.grain_normal_stiffness)
        self.ks_grain = pad(self.ks_grain, self.model.grain_shear_stiffness)
        for name in ("plane_shear", "plane_fn", "cyl_shear", "cyl_fn"):
            a = getattr(self, name)
            extra = np.zeros((a.shape[0], add) + a.shape[2:])
            setattr(self, name, np.ascontiguousarray(np.concatenate([a, extra], axis=1)))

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
        ``static_force`` pressure-gradient + buoyancy force [N] (n, 3).
        """
        n = self.state.n
        self.fluid_u = np.ascontiguousarray(np.asarray(u, np.float64).reshape(n, 3))
        self.fluid_n = np.ascontiguousarray(np.asarray(porosity, np.float64).reshape(n))
        self.f_ext = np.ascontiguousarray(np.asarray(static_force, np.float64).reshape(n, 3))
        self._rho_f = float(density)
        self._mu_f = float(viscosity)
        self._drag_model = {"none": DRAG_NONE, "di_felice": DRAG_DI_FELICE}[drag]

    # -------------------------------------------------------- diagnostics
    def energy(self) -> dict[str, float]:
        """Energies [J] at the time of the last force evaluation t (leapfrog-synchronised).

        ``kinetic`` with v(t) = v(t+dt/2) - F dt/(2m) (F the resultant before local
        damping, so exact without it); ``elastic`` stored in the
        normal and shear springs (exact for the linear model); ``gravitational``
        m g . x(t) relative to the origin.
        """
        s, nb = self.state, self.neighbors
        if self._derived_dirty:
            self._refresh_derived()
        m = self._mass[:, None]
        v_t = s.v - 0.5 * self.dt * s.force / m
        w_t = s.omega - 0.5 * self.dt * s.torque / self._inertia[:, None]
        v_t[s.fixed != 0] = 0.0
        w_t[s.fixed != 0] = 0.0
        x_t = s.x - self.dt * s.v
        elastic = _elastic_energy(
            s.radius, self.kn_grain, self.ks_grain, nb.first, nb.col, nb.half_overlap,
            nb.shear, self._params, self.plane_fn, self.plane_shear, self.cyl_fn, self.cyl_shear,
        )
        return {
            "kinetic": s.kinetic_energy(v_t, w_t),
            "elastic": float(elastic),
            "gravitational": float(-np.sum(self._mass * (x_t @ self.gravity))),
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


def _elastic_energy(radius, kn_grain, ks_grain, first, col, half_overlap, shear, params,
                    plane_fn, plane_shear, cyl_fn, cyl_shear):
    """Spring energy 1/2 k_n delta^2 + |F_s|^2/(2 k_s) over pairs and walls [J]."""
    total = 0.0
    for p in np.nonzero(half_overlap > 0)[0]:
        i, j = first[p], col[p]
        kn, ks = pair_stiffness(params, radius[i], radius[j], kn_grain[i], kn_grain[j],
                                ks_grain[i], ks_grain[j])
        delta = 2.0 * half_overlap[p]
        total += 0.5 * kn * delta**2 + 0.5 * float(shear[p] @ shear[p]) / ks
    for fn_w, sh_w in ((plane_fn, plane_shear), (cyl_fn, cyl_shear)):
        for w in range(fn_w.shape[0]):
            for i in np.nonzero(fn_w[w] > 0)[0]:
                kn, ks = wall_stiffness(params, radius[i], kn_grain[i], ks_grain[i])
                total += 0.5 * fn_w[w, i] ** 2 / kn + 0.5 * float(sh_w[w, i] @ sh_w[w, i]) / ks
    return total
