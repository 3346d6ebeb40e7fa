"""Schedules: the hydraulic-gradient loading i(t) and output intervals.

Output writers and monitors run on :class:`TimeInterval` objects rather than
``if step % n`` tests scattered through the loop. A schedule counts in steps (the
run's coupling exchanges), never in accumulated time: its k-th firing is at the step
nearest to ``k x interval``, computed from k, so it fires at the same steps however
long the run and wherever it was resumed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import Decimal

import numpy as np

from erodem.config.scenario import ConstantGradient, StepGradient, TableGradient, longer_hold_step


#: t / period within this of an integer counts as that step (t is accumulated in floating point)
STEP_INDEX_TOLERANCE = 1e-9


@dataclass(frozen=True)
class GradientSchedule:
    """Hydraulic gradient i(t) [-] of SPEC section 6."""

    kind: str
    params: tuple

    @classmethod
    def from_config(cls, cfg) -> "GradientSchedule":
        if isinstance(cfg, ConstantGradient):
            return cls("constant", (cfg.value,))
        if isinstance(cfg, StepGradient):
            if cfg.hold_from is None:
                return cls("steps", (cfg.start, cfg.step, cfg.period, cfg.rest))
            k = longer_hold_step(cfg.start, cfg.step, cfg.hold_from)
            return cls("steps", (cfg.start, cfg.step, cfg.period, cfg.rest, k, cfg.hold_period))
        if isinstance(cfg, TableGradient):
            return cls("table", (tuple(cfg.time), tuple(cfg.value)))
        raise TypeError(f"unknown gradient config {cfg!r}")

    def __call__(self, t: float) -> float:
        if self.kind == "constant":
            return float(self.params[0])
        if self.kind == "steps":
            return self.step_value(self.step_index(t))
        times, values = self.params
        return float(np.interp(t, times, values))

    def step_index(self, t: float) -> int:
        """Index of the loading step holding time t (0 for constant and table loads; -1 in the
        rest of a ``"steps"`` load, its hold at i = 0 before the first step). With a longer
        hold (``hold_from``, step k0 on), the steps from k0 last ``hold_period`` each."""
        if self.kind == "steps":
            period, rest, k0, hold = self._timing()
            # a small tolerance keeps t = rest + k * period (accumulated in floating point) in step k
            k = int(math.floor((t - rest) / period + STEP_INDEX_TOLERANCE))
            if k0 is not None and k >= k0:
                k = k0 + int(math.floor((t - rest - k0 * period) / hold + STEP_INDEX_TOLERANCE))
            return k
        return 0

    def step_start(self, k: int) -> float:
        """The time [s] at which step k >= 0 of a ``"steps"`` load starts (after the rest; with
        a longer hold from step k0 on, its steps ``hold_period`` apart)."""
        if self.kind != "steps":
            raise ValueError(f"a {self.kind!r} load has no steps")
        period, rest, k0, hold = self._timing()
        if k0 is not None and k > k0:
            return rest + k0 * period + (k - k0) * hold
        return rest + k * period

    def _timing(self) -> tuple:
        """(period, rest, k0, hold) of a ``"steps"`` load, whose params are (start, step, period[,
        rest[, k0, hold]]): k0 and hold None without a longer hold."""
        p = self.params
        return p[2], (p[3] if len(p) > 3 else 0.0), (p[4] if len(p) > 4 else None), (p[5] if len(p) > 5 else None)

    def same_history(self, other: "GradientSchedule", until: float) -> str | None:
        """None where ``other`` applies the same gradients as this load at every time up to
        ``until`` [s] (the same rest, the same steps starting at the same times); else where
        they first differ, in words. Both must be ``"steps"`` loads."""
        if self.kind != "steps" or other.kind != "steps":
            return f"only ramps of steps can be compared (a {self.kind!r} and a {other.kind!r} load)"
        rest_a, rest_b = self._timing()[1], other._timing()[1]
        if min(rest_a, rest_b) < until and rest_a != rest_b:
            return f"the rest: {rest_a:g} s against {rest_b:g} s"
        k = 0
        # a step that starts at ``until`` (to round-off: times are accumulated) is compared too
        until = until + STEP_INDEX_TOLERANCE * max(abs(until), 1.0)
        while min(self.step_start(k), other.step_start(k)) <= until:
            ta, tb = self.step_start(k), other.step_start(k)
            if not math.isclose(ta, tb, rel_tol=1e-12, abs_tol=1e-12):
                return f"step {k} starts at t = {ta:g} s against {tb:g} s"
            if self.step_value(k) != other.step_value(k):
                return f"step {k} (from t = {ta:g} s): i = {self.step_value(k):g} against {other.step_value(k):g}"
            k += 1
        return None

    def step_value(self, k: int) -> float:
        """The gradient of the k-th step of a ``"steps"`` load, as the user wrote it (0 for
        k < 0, the rest).

        ``start + k step`` in decimal arithmetic on the numbers as written, then the float
        nearest to that: a ramp 0.1, 0.2, ... gives 0.3 at k = 2, where the float sum
        ``0.1 + 2 x 0.1`` is 0.30000000000000004 (issue 25).
        """
        if k < 0:
            return 0.0
        start, step = self.params[0], self.params[1]
        return float(Decimal(repr(float(start))) + int(k) * Decimal(repr(float(step))))


class TimeInterval:
    """Fires at the steps nearest to t = 0, interval, 2 interval, ... (simulated time [s]).

    Parameters
    ----------
    interval : float
        Time between firings [s], > 0.
    step : float
        The step [s] the schedule is polled at (the fluid step of a run).

    Notes
    -----
    The k-th firing is at step ``n_k = floor(k interval / step + 1/2)``; :meth:`due` is
    true from that step on, until :meth:`advance` moves past it. An interval shorter
    than the step fires at every step.
    """

    def __init__(self, interval: float, step: float):
        if not (interval > 0.0 and step > 0.0 and math.isfinite(interval) and math.isfinite(step)):
            raise ValueError(f"interval = {interval!r} s, step = {step!r} s: both must be finite and > 0")
        self.interval = float(interval)
        self.step = float(step)
        #: firings so far (the next one is the k-th, counting from 0)
        self.k = 0

    def step_of(self, k: int) -> int:
        """Step of the k-th firing."""
        return int(math.floor(k * self.interval / self.step + 0.5))

    def fires_at(self, n: int) -> bool:
        """Whether one of the firings is at step ``n``."""
        k = max(0, int(math.floor(n * self.step / self.interval)) - 1)
        while self.step_of(k) < n:
            k += 1
        return self.step_of(k) == n

    @property
    def next_step(self) -> int:
        """Step of the next firing."""
        return self.step_of(self.k)

    def due(self, n: int) -> bool:
        """Whether step ``n`` is at or past the next firing."""
        return n >= self.next_step

    def advance(self, n: int) -> None:
        """Move the next firing past step ``n``."""
        while self.step_of(self.k) <= n:
            self.k += 1

    # ------------------------------------------------------------ checkpoint protocol
    def checkpoint_state(self) -> dict:
        return {"k": self.k}

    def restore_state(self, saved) -> None:
        self.k = int(saved["k"])
