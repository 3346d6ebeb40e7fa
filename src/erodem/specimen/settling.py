"""Packing stages run to equilibrium: the stage runner, its stage-end rules and its log.

Every preparation (:mod:`erodem.specimen.pack`) cycles its engine through stages with a
:class:`StageRunner`: each stage runs until the equilibrium criterion holds (the
unbalanced-force ratio of ``unbalanced_force_measure`` below its tolerance and the largest
overlap below its bound), until the ratio stalls (:func:`ratio_plateaued`), or at its
budget; each is logged as a :class:`StageRecord` (docs/specimen.md, "Stage log").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from erodem.engine import DEMEngine, TimestepError
from erodem.specimen import measure
from erodem.specimen.grading import SpecimenError
from erodem.specimen.resume import Journal, PackingCheckpoint, journaled
from erodem.units import GRAVITY_M_S2

__all__ = ["PLATEAU_GAIN", "PLATEAU_GRAVITY_TIMES", "REST_COARSE_SPEED", "REST_CONTACT_DRIFT",
           "REST_HOLD_ROUNDS", "REST_HOLD_S", "ProgressEvent", "StageRecord", "StageRunner",
           "capped_plateau_window", "plateau_window", "ratio_plateaued"]

#: issue 22: a specimen is at rest when seepage starts if, held as the run loads it for
#: this long [s], its coarse grains stay below REST_COARSE_SPEED [m s-1] (0.1 mm/s) and its
#: grain-grain contact count within REST_CONTACT_DRIFT of its first value
#: (:meth:`StageRunner.hold`; the run's own check: erodem.simulation.rest)
REST_HOLD_S = 0.02
REST_COARSE_SPEED = 1e-4
REST_CONTACT_DRIFT = 0.02
#: undamped holds tried, each after a damped resettling, before the preparation reports
#: the specimen not at rest
REST_HOLD_ROUNDS = 5


@dataclass(frozen=True)
class ProgressEvent:
    """Passed to the ``progress`` callback after each check."""

    stage: str  # "growth", "settling", "final", "lid"
    steps: int
    radius_scale: float
    unbalanced_force_ratio: float
    max_overlap_ratio: float
    lid_height: float
    gravity_factor: float = 1.0
    #: simulated time [s] and step [s] at the check
    time: float = 0.0
    dt: float = 0.0


@dataclass
class StageRecord:
    """What one packing stage cost and reached (docs/specimen.md, "Stage log").

    Attributes
    ----------
    name : str
        Stage ("deposition", "growth", "compaction", "settling", "final", "lid", ...).
    steps : int
    simulated_time : float
        Steps x step [s].
    wall_time : float
        [s].
    timestep : float
        Step of the stage's last segment [s].
    gravity_factor, stiffness_factor : float
        Gravity / g and E* / the run's E* [-].
    first_ratio, last_ratio : float
        Unbalanced-force ratio at the stage's first and last check [-].
    ended : str
        "criterion" (met), "plateau" (the ratio stopped falling), "budget" (step limit).
    """

    name: str
    steps: int
    simulated_time: float
    wall_time: float
    timestep: float
    gravity_factor: float
    stiffness_factor: float
    first_ratio: float
    last_ratio: float
    ended: str

    def line(self) -> str:
        return (f"{self.name:<11s} g x {self.gravity_factor:<5.3g} E* x {self.stiffness_factor:<5.3g} "
                f"{self.steps:>9,d} steps {self.simulated_time:9.4f} s sim {self.wall_time:8.1f} s wall "
                f"dt {self.timestep:.3g} s ratio {self.first_ratio:.2e} -> {self.last_ratio:.2e} "
                f"({self.ended})")


class StageRunner:
    """Runs the engine at the packing step, checks equilibrium and logs each stage."""

    def __init__(self, engine: DEMEngine, run_dt: float, pk, progress, *,
                 checkpoint: PackingCheckpoint | None = None, fingerprint: str = ""):
        self.engine = engine
        self.run_dt = run_dt
        self.pk = pk
        self.progress = progress
        self.scale = 1.0
        self.gravity_factor = 1.0
        self.stiffness_factor = 1.0
        #: packing step / critical step of the stage under way (:meth:`choose_timestep`)
        self.safety = pk.timestep_safety
        self.stages: list[StageRecord] = []
        #: the operations' journal, checkpoints and replay (:mod:`erodem.specimen.resume`)
        self.journal = Journal(self, checkpoint, fingerprint)

    def record(self, name: str, compute, rng=None):
        """``compute()``, kept in the journal (:meth:`Journal.record`): for what a
        preparation reads from the grains between operations and uses later."""
        return self.journal.record(name, compute, rng)

    def choose_timestep(self, safety: float | None = None) -> None:
        """Packing step (``timestep_bound``): ``safety`` (default ``timestep_safety``) x the
        critical step of the current contacts, within [run, factor x run] ("contacts"); or
        of every contact the Verlet list allows, at most factor x run, re-chosen at every
        rebuild ("list"). The safety holds for the stage (:meth:`run`'s halving too)."""
        e, pk = self.engine, self.pk
        self.safety = pk.timestep_safety if safety is None else safety
        if pk.timestep_bound == "list":
            e.set_auto_timestep(self.safety, largest=pk.timestep_factor * self.run_dt)
            return
        e.auto_timestep = None
        critical = e.critical_timestep().critical
        e.dt = max(self.run_dt, min(pk.timestep_factor * self.run_dt, self.safety * critical))

    def use_run_timestep(self) -> None:
        """The run's own step from now on (the final cycles)."""
        self.engine.auto_timestep = None
        self.engine.dt = self.run_dt

    def run(self, nsteps: int) -> None:
        e = self.engine
        target = e.steps + nsteps
        while e.steps < target:
            try:
                e.run(target - e.steps)
            except TimestepError as exc:
                critical = e.critical_timestep().critical
                if e.dt <= self.run_dt:
                    raise SpecimenError(f"dem.timestep: {exc}") from exc
                e.dt = max(self.run_dt, min(0.5 * e.dt, self.safety * critical))

    def report(self, stage: str, scale: float) -> None:
        self.scale = scale
        if self.progress is not None and not self.journal.replaying:
            e = self.engine
            self.progress(ProgressEvent(stage, e.steps, scale, e.unbalanced_force_ratio(),
                                        measure.max_overlap_ratio(e), e.walls["lid"].point[2],
                                        self.gravity_factor, e.time, e.dt))

    def begin(self) -> tuple[int, float, float]:
        """(steps, simulated time [s], wall clock [s]) at the start of a stage."""
        e = self.engine
        return e.steps, e.time, time.perf_counter()

    @staticmethod
    def saved_start(start) -> tuple[int, float, float]:
        """A stage's :meth:`begin` as a checkpoint keeps it: the wall clock as seconds spent."""
        return int(start[0]), float(start[1]), time.perf_counter() - start[2]

    @staticmethod
    def resumed_start(saved) -> tuple[int, float, float]:
        """:meth:`saved_start` back: the stage's wall time counts what it spent before."""
        return int(saved[0]), float(saved[1]), time.perf_counter() - float(saved[2])

    def end(self, name: str, start, first: float, last: float, ended: str) -> None:
        """Log the stage begun at ``start`` (:meth:`begin`)."""
        e = self.engine
        self.stages.append(StageRecord(name, int(e.steps - start[0]), float(e.time - start[1]),
                                       time.perf_counter() - start[2], float(e.dt),
                                       float(self.gravity_factor), float(self.stiffness_factor),
                                       float(first), float(last), ended))

    @journaled
    def settle(self, stage: str, *, limit: int, minimum: int = 0, gravity_factor: float = 1.0,
               tol: float | None = None, check_overlap: bool | None = None,
               plateau: bool = False, overlap_bound: float | None = None,
               capped_window: bool = False) -> bool:
        """Cycle until equilibrium (after at least ``minimum`` steps); False at ``limit``.

        Equilibrium: the unbalanced-force ratio (``unbalanced_force_measure``) below
        ``tol`` (default ``unbalanced_force_tol``) and, if ``check_overlap`` (default:
        under plain gravity), the largest overlap below ``overlap_bound`` (default
        ``max_overlap_ratio``). With
        ``plateau`` the stage also ends (returning False) once the ratio has not
        reached a new low of ``PLATEAU_GAIN`` x the previous one for
        :func:`plateau_window` steps (:func:`ratio_plateaued`); ``capped_window``: that
        window at most half of ``max_steps`` (the layered preparation's rests, whose
        20-gravity-time window can outlast the budget).
        """
        e, pk = self.engine, self.pk
        self.gravity_factor = gravity_factor
        start = self.begin()
        if check_overlap is None:
            check_overlap = gravity_factor == 1.0
        history: list[tuple[int, float]] = []
        window = plateau_window(pk.plateau_steps, e.dt, 2.0 * float(e.state.radius.max()),
                                gravity_factor, budget=pk.max_steps if capped_window else None) if plateau else 0
        resumed = self.journal.resume_loop()
        if resumed is not None:  # a resumed packing: the loop goes on where it was saved
            start, history, window = self.resumed_start(resumed["start"]), resumed["history"], resumed["window"]
            if plateau and capped_window:  # saved before the window was capped
                window = capped_plateau_window(window, pk.plateau_steps, pk.max_steps)
        ended = "budget"
        while e.steps - start[0] < limit:
            self.run(pk.check_interval)
            ratio = measure.equilibrium_ratio(e, pk.unbalanced_force_measure)
            overlap = measure.max_overlap_ratio(e)
            history.append((e.steps, ratio))
            if self.progress is not None:
                self.progress(ProgressEvent(stage, e.steps, self.scale, ratio, overlap,
                                            e.walls["lid"].point[2], gravity_factor, e.time, e.dt))
            overlap_ok = overlap < (overlap_bound or pk.max_overlap_ratio) or not check_overlap
            if e.steps - start[0] >= minimum and ratio < (tol or pk.unbalanced_force_tol) and overlap_ok:
                ended = "criterion"
                break
            if plateau and e.steps - start[0] >= minimum and ratio_plateaued(history, window):
                ended = "plateau"
                break
            self.journal.maybe_save(stage, lambda: {"start": self.saved_start(start),
                                                    "history": list(history), "window": window})
        first = history[0][1] if history else float("nan")
        last = history[-1][1] if history else float("nan")
        self.end(stage, start, first, last, ended)
        return ended == "criterion"

    @journaled
    def hold(self, stage: str, *, duration: float = REST_HOLD_S, gravity_factor: float,
             coarse_speed: float = REST_COARSE_SPEED, contact_drift: float = REST_CONTACT_DRIFT
             ) -> tuple[bool, float, float]:
        """Hold the specimen undamped (local damping off, velocities zeroed) for ``duration``
        [s] at the current step and gravity, as a seepage run at i = 0 loads it, reading every
        ``check_interval`` steps the fastest grain of the coarsest fraction and the grain-grain
        contact count. Returns (at rest, fastest coarse speed [m s-1], contact drift [-]: the
        count at the end against the first); logged as a stage ("criterion" or "moved"). The grains keep where the hold
        left them (a grain that slipped has found another seat)."""
        e, pk = self.engine, self.pk
        self.gravity_factor = gravity_factor
        s = e.state
        coarse = s.fraction == s.fraction[int(np.argmax(s.radius))]
        s.v[:] = 0.0
        s.omega[:] = 0.0
        damping, e.local_damping = e.local_damping, 0.0
        start = self.begin()
        first_ratio = measure.equilibrium_ratio(e, pk.unbalanced_force_measure)
        fastest, n0, n = 0.0, None, 0
        nsteps = max(1, int(math.ceil(duration / e.dt)))
        try:
            while e.steps - start[0] < nsteps:
                self.run(min(pk.check_interval, nsteps - (e.steps - start[0])))
                fastest = max(fastest, float(np.linalg.norm(s.v[coarse], axis=1).max(initial=0.0)))
                n = int(np.count_nonzero(e.neighbors.half_overlap > 0.0))
                if n0 is None:
                    n0 = n
        finally:
            e.local_damping = damping
        # the drift: the count at the end against the first (a fine on a contact loaded by
        # its own weight alone, 5e-11 m of overlap for 1 mm, opens and closes it with every
        # elastic wave: excursions are not rearrangement)
        drift = abs(n - n0) / max(n0, 1) if n0 is not None else 0.0
        at_rest = fastest < coarse_speed and drift <= contact_drift
        self.end(stage, start, first_ratio, measure.equilibrium_ratio(e, pk.unbalanced_force_measure),
                 "criterion" if at_rest else "moved")
        return at_rest, fastest, drift


#: a stage "plateaus" when its ratio has not fallen below this x its lowest value of
#: ``plateau_steps`` earlier within the last ``plateau_steps`` (docs/specimen.md)
PLATEAU_GAIN = 0.9
#: a stage stalls only after this many gravity times sqrt(d_max / (f g)) without a new low
#: (docs/specimen.md, "Stage-end rule"): a settling bed reaches rest through events - a grain
#: rolls off an unstable seat and finds a stable one, the ratio leaps and falls back lower -
#: and the longest wait between two new lows of PLATEAU_GAIN x, measured on six seeds of the
#: 2 + 1 mm specimen settled without the rule, was 17.7 gravity times (at 10 g; 16 at 3.2 g,
#: 5.8 under g), in stages that then reached 1e-4. The 50k steps of ``plateau_steps`` were
#: 1.3 gravity times at that specimen's step under g, and cut such stages at 2e-3.
PLATEAU_GRAVITY_TIMES = 20.0


def plateau_window(steps: int, dt: float, largest_diameter: float, gravity_factor: float,
                   budget: int | None = None) -> int:
    """Steps without a new low after which a stage stalls: ``steps`` (``plateau_steps``), or
    ``PLATEAU_GRAVITY_TIMES`` gravity times of the largest grain if longer, but no longer
    than half of ``budget`` (``max_steps``, the settling budget a stage), when given.

    The gravity time sqrt(d / (f g)) [s] is the time scale of the rearrangements that bring a
    bed to rest (a grain rolling off a seat one diameter across under f x g), so the window is
    a physical time, not a step count: the step of a stage moves with the grains' stiffness
    and size (the final stage runs at the run's step, a fraction of the packing step).
    ``gravity_factor`` 0 (gravity off): ``steps``.

    The cap: a window longer than the stage's budget can never end it, and a stage that has
    made no new low for half its budget is read as stalled (the experiment's element,
    10 mm grains at a 2e-7 s step, has a 20-gravity-time window of 4.0M steps against a 2M
    budget: its settling under g' sat at a ratio of 8.4e-3, held there by loose fines raining
    through a skeleton at rest, with no way to end but the budget; docs/specimen.md,
    "Stage log and the stage-end rule").
    """
    g = gravity_factor * float(np.linalg.norm(GRAVITY_M_S2))
    if g <= 0.0 or dt <= 0.0 or largest_diameter <= 0.0:
        return int(steps)
    gravity_time = math.sqrt(largest_diameter / g)
    window = max(int(steps), int(math.ceil(PLATEAU_GRAVITY_TIMES * gravity_time / dt)))
    return window if budget is None else capped_plateau_window(window, steps, budget)


def capped_plateau_window(window: int, steps: int, budget: int) -> int:
    """A stall ``window`` [steps] at most half of ``budget`` (``max_steps``), never below
    ``steps`` (``plateau_steps``): :func:`plateau_window`'s cap, also applied to a window
    saved uncapped in a packing checkpoint."""
    return max(int(steps), min(int(window), int(budget) // 2))


def ratio_plateaued(history: list[tuple[int, float]], window: int) -> bool:
    """Whether the unbalanced-force ratio stopped falling: ``history`` is
    [(step, ratio)] of the checks; True when it spans more than ``window`` steps and
    the lowest ratio of the last ``window`` steps is not below ``PLATEAU_GAIN`` x the
    lowest before them."""
    if len(history) < 2 or history[-1][0] - history[0][0] <= window:
        return False
    cut = history[-1][0] - window
    before = min(r for s, r in history if s <= cut)
    recent = min(r for s, r in history if s > cut)
    return not recent < PLATEAU_GAIN * before
