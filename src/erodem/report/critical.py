"""What a run concludes (SPEC section 8): the two critical gradients and the stage
reached at each gradient step, from the recorded time series.

All thresholds are explicit fields of :class:`StageThresholds`.

- **initiation gradient**: the lowest applied gradient at which the fine fraction
  starts to migrate: the fine mass loss gained during that gradient step exceeds
  the fine loss of the first step (surface grains) by ``fines_rise`` percentage
  points, or the mean fine speed exceeds ``fine_speed`` [m/s].
- **skeleton-deformation (critical) gradient**: the lowest gradient at which the
  coarse skeleton moves (mean tracked coarse speed above ``coarse_speed``) *and* the
  outlet velocity departs from the linear Darcy trend by more than ``darcy_departure``
  (relative), the trend being fitted through the origin on the first steps (SPEC section
  8: both), or at which the bed expands (mean porosity up by more than
  ``expansion_porosity``: a skeleton that takes more room has deformed, whatever the
  tracked grains show; measured on the skeleton's own porosity, :func:`expansion_column`). After the steps the trend is fitted on, either sign alone is not
  enough: coarse grains also move when a specimen rearranges under a gradient step, and
  the outlet velocity also leaves the trend when migrating fines open or clog the pores
  of a standing skeleton. On the fitted steps themselves no departure can be told (a run
  at one gradient is its own trend), so the coarse motion alone decides there.
- **stage per step** (first that applies, in order of severity): overall heave (mean
  skeleton porosity increase > ``heave_porosity``), volume expansion (> ``expansion_porosity``),
  skeleton loosening (coarse moving), fine-particle loss (fines migrating),
  consolidation (porosity decreasing or unchanged).

A leading hold at i = 0 (the rest of a ``"steps"`` load, ``loading.gradient.rest``) is not
a step: no gradient acts there, so no critical gradient can lie in it. The steps are read
from its end: their porosity change from the porosity at the rest's end, the first step's
fine loss from the loss there. The Darcy trend is then fitted with an intercept through the
rest's end velocity and the first steps' (:func:`darcy_line_with_offset`): a specimen still
settling when the ramp starts drags the water down, an offset to the gradient's flow (the
experiment's element: −1.9 mm/s at i = 0, against 0.42 mm/s of Darcy flow at i = 0.1,
docs/soil-element.md), and a line forced through the origin would slope the wrong way; the
departure is measured against the gradient's part of the trend, k i. What the rest did is
:attr:`Conclusion.rest`.

A gradient step only brackets a critical gradient: if the event first shows at step k > 0,
the critical gradient lies between the last step without it, ``g[k-1]``, and the first
with it, ``g[k]`` (reported as ``g[k]``, the SPEC's "lowest applied gradient at which",
with that bracket). If it shows at the first step it lies at or below ``g[0]`` and the run
does not resolve it; if it never shows it is above the last gradient (not reached). So a
run at one gradient resolves neither, and a specimen that heaves at the first step is
reported as that (:func:`conclude`), not as two equal gradients.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

STAGES = ("consolidation", "fine-particle loss", "skeleton loosening", "volume expansion",
          "overall heave")


@dataclass(frozen=True)
class StageThresholds:
    fines_rise: float = 0.05  # percentage points of fine mass lost within a step
    fine_speed: float = 5e-3  # m/s, mean speed of the tracked fines
    coarse_speed: float = 1e-3  # m/s, mean speed of the tracked coarse grains
    darcy_departure: float = 0.10  # relative departure of the outlet velocity from Darcy
    darcy_fit_steps: int = 2  # steps used to fit the Darcy line
    expansion_porosity: float = 0.01  # increase of the mean region porosity
    heave_porosity: float = 0.05


@dataclass(frozen=True)
class StepSummary:
    gradient: float
    fine_loss_percent: float  # fine mass lost during this step, % of the initial fine mass
    mean_fine_speed: float
    mean_coarse_speed: float
    outlet_velocity: float  # at the end of the step
    darcy_velocity: float  # the Darcy trend at this gradient
    porosity_change: float  # mean region porosity, end of step - start of the run
    stage: str


@dataclass(frozen=True)
class RestSummary:
    """The leading hold at i = 0 (``loading.gradient.rest``): how the specimen settled there.

    Attributes
    ----------
    duration_s : float
        From the first row to the rest's last row [s].
    fine_loss_percent : float
        Fine mass lost in the rest, % of the initial fine mass.
    mean_fine_speed, mean_coarse_speed : float
        Mean over the rest's rows of the tracked fines' and coarse grains' mean speed [m/s].
    end_fine_speed : float
        The tracked fines' mean speed at the rest's end [m/s]: near 0 where the settling has ended.
    outlet_velocity : float
        At the rest's end [m/s], upward positive: the water that settling fines drag down.
    porosity_change : float
        The porosity the steps are measured on (:func:`expansion_column`), rest's end - start.
    """

    duration_s: float
    fine_loss_percent: float
    mean_fine_speed: float
    mean_coarse_speed: float
    end_fine_speed: float
    outlet_velocity: float
    porosity_change: float


#: How a critical gradient came out of a run (:class:`CriticalGradient`).
RESOLVED = "resolved"  # first seen at a step after the first: bracketed by the ramp
BELOW_FIRST_STEP = "below_first_step"  # already at the first gradient: <= it, not resolved
NOT_REACHED = "not_reached"  # never seen: above the last gradient
CRITICAL_STATUSES = (RESOLVED, BELOW_FIRST_STEP, NOT_REACHED)


@dataclass(frozen=True)
class CriticalGradient:
    """One critical gradient as a run determines it.

    Attributes
    ----------
    status : str
        One of :data:`CRITICAL_STATUSES`.
    gradient : float or None
        The first applied gradient [-] at which the event shows, where the run resolves it
        (``status == "resolved"``); ``None`` otherwise.
    last_without : float or None
        Gradient [-] of the step before the first with the event (the bracket's low end);
        for ``"not_reached"`` the last gradient applied; ``None`` when no step was without.
    first_with : float or None
        Gradient [-] of the first step with the event (the bracket's high end; for
        ``"below_first_step"`` the upper bound); ``None`` when not reached.
    """

    status: str
    gradient: float | None
    last_without: float | None
    first_with: float | None

    @classmethod
    def from_steps(cls, gradients: list[float], first: int | None) -> "CriticalGradient":
        """From the step gradients and the index of the first step with the event (or None)."""
        if first is None:
            return cls(NOT_REACHED, None, gradients[-1] if gradients else None, None)
        if first == 0:
            return cls(BELOW_FIRST_STEP, None, None, gradients[0])
        return cls(RESOLVED, gradients[first], gradients[first - 1], gradients[first])

    def describe(self) -> str:
        """How an engineer reads it: ``2 (bracket: 1 without, 2 with)``, ``not resolved:
        below the first step (already at i = 4)``, ``not reached (up to i = 8)``."""
        if self.status == RESOLVED:
            return f"{self.gradient:g} (bracket: {self.last_without:g} without, {self.first_with:g} with)"
        if self.status == BELOW_FIRST_STEP:
            return f"not resolved: below the first step (already at i = {self.first_with:g})"
        return "not reached" + (f" (up to i = {self.last_without:g})" if self.last_without is not None else "")

    def as_dict(self) -> dict:
        """The fields and :meth:`describe` as ``text`` (for summary.json)."""
        return {"status": self.status, "gradient": self.gradient, "last_without": self.last_without,
                "first_with": self.first_with, "text": self.describe()}


@dataclass(frozen=True)
class Conclusion:
    """What a run concludes: the stage per step, the two critical gradients, a headline.

    Attributes
    ----------
    steps : list of StepSummary
        One per gradient step, in the order applied.
    initiation, skeleton_deformation : CriticalGradient
        The initiation and the skeleton-deformation (critical) gradient.
    headline : str
        One sentence: ``heave at the first step (i = 4); initiation not resolved``, or the two
        gradients as :meth:`CriticalGradient.describe` writes them.
    rest : RestSummary or None
        The leading hold at i = 0, where the series has one.
    """

    steps: list
    initiation: CriticalGradient
    skeleton_deformation: CriticalGradient
    headline: str
    rest: "RestSummary | None" = None

    def summary_fields(self) -> dict:
        """The summary.json fields: ``initiation_gradient`` and ``skeleton_deformation_gradient``
        (numbers where resolved, else null), ``initiation`` and ``skeleton_deformation``
        (:meth:`CriticalGradient.as_dict`), ``conclusion`` (the headline) and ``stages``."""
        return {
            "initiation_gradient": self.initiation.gradient,
            "skeleton_deformation_gradient": self.skeleton_deformation.gradient,
            "initiation": self.initiation.as_dict(),
            "skeleton_deformation": self.skeleton_deformation.as_dict(),
            "conclusion": self.headline,
            "stages": [{"gradient": st.gradient, "stage": st.stage, "fine_loss_percent": st.fine_loss_percent}
                       for st in self.steps],
            **({"rest": asdict(self.rest)} if self.rest is not None else {}),
        }


def conclude(series: dict[str, np.ndarray], th: StageThresholds = StageThresholds()) -> Conclusion:
    """Classify the steps (:func:`summarise_steps`) and state the critical gradients.

    A specimen whose first step is already "overall heave" is reported as heaving at the
    first step, both gradients at or below it: the whole bed moves, so no migration of the
    fines through a standing skeleton can be told apart.
    """
    steps, first_migrating, first_skeleton, rest = _classify(series, th)
    gradients = [st.gradient for st in steps]
    if not steps:
        none = CriticalGradient(NOT_REACHED, None, None, None)
        return Conclusion([], none, none, "no gradient step: nothing to conclude" if rest is not None
                          else "no rows: nothing to conclude", rest)
    if steps[0].stage == "overall heave":
        below = CriticalGradient.from_steps(gradients, 0)
        return Conclusion(steps, below, below,
                          f"heave at the first step (i = {gradients[0]:g}); initiation not resolved", rest)
    ini = CriticalGradient.from_steps(gradients, first_migrating)
    ske = CriticalGradient.from_steps(gradients, first_skeleton)
    headline = (f"initiation gradient {ini.describe()}; "
                f"skeleton-deformation gradient {ske.describe()}")
    if ini.status == RESOLVED and first_migrating == first_skeleton:
        headline += "; both in the same step: the ramp does not separate them"
    if len(steps) == 1:
        headline += f" (one gradient, i = {gradients[0]:g}: a critical gradient is below it or not reached)"
    return Conclusion(steps, ini, ske, headline, rest)


def summarise_steps(series: dict[str, np.ndarray], th: StageThresholds = StageThresholds()):
    """Group the rows by applied gradient and classify each group.

    ``series`` needs ``gradient``, ``mass_loss_fine_percent``, ``outlet_velocity``,
    ``skeleton_porosity_mean`` (or ``porosity_mean``: :func:`expansion_column`) and the speed columns ``speed_C*``, ``speed_F*`` (NaN allowed).
    Returns (steps, initiation_gradient, critical_gradient), each gradient where the run
    resolves it (:func:`conclude`), else ``None``.
    """
    c = conclude(series, th)
    return c.steps, c.initiation.gradient, c.skeleton_deformation.gradient


def _classify(series, th):
    """(steps, index of the first step with fines migrating, ... with the skeleton moving,
    the rest's :class:`RestSummary` or None)."""
    g = np.asarray(series["gradient"], float)
    if g.size == 0:
        return [], None, None, None
    groups = step_groups(g)
    fine_loss = np.asarray(series["mass_loss_fine_percent"], float)
    outlet = np.asarray(series["outlet_velocity"], float)
    por = np.asarray(series[expansion_column(series)], float)
    coarse = mean_speed(series, "speed_C")
    fine = mean_speed(series, "speed_F")
    time = np.asarray(series["time"], float) if "time" in series else np.arange(g.size, dtype=float)
    rest = None
    por0 = por[0]
    if g[0] == 0.0 and len(groups) >= 1:  # the leading hold at i = 0: not a step (module doc)
        held = groups.pop(0)
        end = held[-1]
        rest = RestSummary(float(time[end] - time[held[0]]), float(fine_loss[end]),
                           _finite_mean(fine[held]), _finite_mean(coarse[held]),
                           _finite_mean(fine[end:end + 1]), float(outlet[end]), float(por[end] - por[0]))
        por0 = por[end]
    # Darcy trend from the first steps' end velocities: through the origin, or, after a rest,
    # through the rest's end as well, with an intercept (module docstring)
    ends = [grp[-1] for grp in groups]
    fit = ends[: max(1, th.darcy_fit_steps)]
    gg, vv = g[fit], outlet[fit]
    k = float(np.sum(gg * vv) / np.sum(gg * gg)) if np.sum(gg * gg) > 0 else 0.0
    intercept = 0.0
    if rest is not None and len(fit) > 0:
        k, intercept = darcy_line_with_offset(gg, vv, rest.outlet_velocity)
    first_step_loss = None
    steps = []
    initiation = critical = None
    for grp in groups:
        start_loss = fine_loss[grp[0] - 1] if grp[0] > 0 else 0.0
        loss = float(fine_loss[grp[-1]] - start_loss)
        if first_step_loss is None:
            first_step_loss = loss
        gi = float(g[grp[0]])
        fspeed = _finite_mean(fine[grp])
        cspeed = _finite_mean(coarse[grp])
        v_end = float(outlet[grp[-1]])
        v_darcy = intercept + k * gi
        v_drive = k * gi  # the part of the trend the gradient drives
        dpor = float(por[grp[-1]] - por0)
        migrating = (loss - first_step_loss > th.fines_rise and len(steps) > 0) or fspeed > th.fine_speed
        darcy_off = v_drive > 0 and abs(v_end - v_darcy) / v_drive > th.darcy_departure
        # SPEC section 8: the skeleton moves and the flow leaves Darcy; a bed that expands
        # has a deformed skeleton, whatever the tracked grains show
        fitted = len(steps) < len(fit)  # a step the trend is fitted on: no departure to tell
        skeleton = (cspeed > th.coarse_speed and (darcy_off or fitted)) or dpor > th.expansion_porosity
        if dpor > th.heave_porosity:
            stage = "overall heave"
        elif dpor > th.expansion_porosity:
            stage = "volume expansion"
        elif skeleton:
            stage = "skeleton loosening"
        elif migrating:
            stage = "fine-particle loss"
        else:
            stage = "consolidation"
        if migrating and initiation is None:
            initiation = len(steps)
        if skeleton and critical is None:
            critical = len(steps)
        steps.append(StepSummary(gi, loss, fspeed, cspeed, v_end, v_darcy, dpor, stage))
    return steps, initiation, critical, rest


def step_groups(gradient) -> list[np.ndarray]:
    """The row indices of each contiguous run of one applied gradient, in order (the steps,
    a leading rest at i = 0 among them)."""
    g = np.asarray(gradient, float)
    return np.split(np.arange(g.size), np.flatnonzero(np.diff(g) != 0) + 1)


def darcy_line_with_offset(gradients, velocities, rest_velocity: float) -> tuple[float, float]:
    """Least-squares line v = a + k i [m/s] through the rest's end (i = 0, ``rest_velocity``)
    and the first steps' end velocities; returns (k, a). A specimen at rest gives a ~ 0, the
    line through the origin; one still settling gives the settling's flow as the offset a
    (negative while its fines drag the water down), so the slope is the gradient's own."""
    x = np.concatenate([[0.0], np.asarray(gradients, float)])
    y = np.concatenate([[float(rest_velocity)], np.asarray(velocities, float)])
    if not np.any(x > 0.0):  # no step with a gradient: no slope to fit, the rest's flow alone
        return 0.0, float(np.mean(y))
    k, a = np.polyfit(x, y, 1)
    return float(k), float(a)


#: the outlet velocity as measured, kept beside the column a baseline was taken out of
MEASURED_OUTLET = "outlet_velocity_measured"


class BaselineError(ValueError):
    """A baseline run that cannot be taken out of a run's series (not at i = 0, no overlap)."""


def subtract_baseline(series: dict[str, np.ndarray], baseline: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``series`` with a still run's outlet velocity taken out: the flow the gradient drives.

    ``baseline`` is the series of a run of the same specimen from the same state at i = 0
    throughout (the still twin: ``erodem run --from-rest`` with a ``"steps"`` ramp of start 0
    and step 0, docs/outputs.md, "A rest before the ramp"). A specimen still settling drags
    the water down by a flow that drifts while the steps run; by superposition (Darcy flow
    is linear in its driving force) the gradient's own flow is the run's outlet velocity
    less the still run's at the same time, interpolated linearly in time [m/s]. Only the rows
    the baseline covers are kept (the still run may lag behind); the measured velocity stays
    as ``outlet_velocity_measured``. Superposition holds while the two runs' grains are where
    they were at the branch: once the gradient rearranges the skeleton, the difference reads
    the rearranged soil's flow less the unrearranged one's, which is what the departure from
    Darcy's line is meant to show anyway.
    """
    t = np.asarray(series["time"], float)
    tb = np.asarray(baseline["time"], float)
    gb = np.asarray(baseline["gradient"], float)
    if tb.size == 0:
        raise BaselineError("the baseline has no rows")
    if np.any(gb != 0.0):
        k = int(np.flatnonzero(gb != 0.0)[0])
        raise BaselineError(f"the baseline applies i = {gb[k]:g} at t = {tb[k]:.6g} s: a baseline holds i = 0 "
                            "throughout (the run continued at zero gradient from the same state)")
    slack = 1e-9 * max(1.0, float(np.abs(tb).max()))
    keep = (t >= tb[0] - slack) & (t <= tb[-1] + slack)
    if not np.any(keep):
        raise BaselineError(f"the baseline covers t = {tb[0]:.6g}-{tb[-1]:.6g} s, the run "
                            f"t = {t[0]:.6g}-{t[-1]:.6g} s: no time in common")
    out = {name: np.asarray(col)[keep] for name, col in series.items()}
    measured = np.asarray(series["outlet_velocity"], float)[keep]
    out[MEASURED_OUTLET] = measured
    out["outlet_velocity"] = measured - np.interp(t[keep], tb, np.asarray(baseline["outlet_velocity"], float))
    return out


def expansion_column(series) -> str:
    """The column the bed's expansion is measured on: ``skeleton_porosity_mean`` (the coarse
    skeleton's porosity in the three regions) where the series has it, else ``porosity_mean``
    (runs before it was added), which also rises as fines leave: a suffusing specimen that
    loses 40 % of its 20 % fines gains ~0.05 of porosity with a skeleton that stands still."""
    col = "skeleton_porosity_mean"
    return col if col in series and np.all(np.isfinite(np.asarray(series[col], float))) else "porosity_mean"


def mean_speed(series, prefix):
    """Row-wise mean of the finite values of the columns starting with ``prefix`` (NaN where
    none is finite): the tracked grains' mean speed [m/s] per row, ``prefix`` ``"speed_C"``
    for the coarse, ``"speed_F"`` for the fines (an eroded grain's empty cells do not count)."""
    cols = [np.asarray(v, float) for k, v in series.items() if k.startswith(prefix)]
    if not cols:
        return np.full(len(series["gradient"]), np.nan)
    stack = np.vstack(cols)
    ok = np.isfinite(stack)
    count = ok.sum(axis=0)
    total = np.where(ok, stack, 0.0).sum(axis=0)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def _finite_mean(a):
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else 0.0


def thresholds_dict(th: StageThresholds) -> dict:
    return asdict(th)
