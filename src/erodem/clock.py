"""Exact simulated time: a step count times the step, never a running sum.

A running sum ``t += dt`` drifts by a rounding error per step (a 0.04 s run of
2e-7 s steps ended at 0.039999999999998856 s). :class:`Clock` counts steps instead:
``time = origin + (steps - steps_at_origin) * dt``, one multiplication from the
count, so a run of ``n`` steps of ``dt`` ends at ``n * dt`` to the rounding of one
product. When the step changes (the packer adapts it), the clock starts a new
segment at the current time.
"""

from __future__ import annotations

import math


class Clock:
    """Simulated time [s] of a stepper with a step ``dt`` [s].

    Parameters
    ----------
    dt : float, optional
        Step [s], finite and > 0; ``None``: set before the first step (a stepper told
        its step at each step, such as the fluid solver).
    """

    def __init__(self, dt: float | None = None):
        self._origin = 0.0
        self._origin_steps = 0
        self.steps = 0
        self._dt = None if dt is None else _check_step(dt)

    @property
    def dt(self) -> float | None:
        """The step [s] (``None`` before one is set)."""
        return self._dt

    @dt.setter
    def dt(self, value: float) -> None:
        value = _check_step(value)
        if value != self._dt:
            self._origin = self.time
            self._origin_steps = self.steps
            self._dt = value

    @property
    def time(self) -> float:
        """``origin + (steps - origin steps) * dt`` [s]."""
        if self._dt is None:
            return self._origin
        return self._origin + (self.steps - self._origin_steps) * self._dt

    def advance(self, nsteps: int) -> None:
        """Count ``nsteps`` more steps."""
        if self._dt is None:
            raise ValueError("the clock has no step yet: set dt first")
        self.steps += int(nsteps)

    # ------------------------------------------------------------ checkpoint protocol
    def checkpoint_state(self) -> dict:
        return {"dt": self._dt, "steps": self.steps, "origin": self._origin,
                "origin_steps": self._origin_steps}

    def restore_state(self, state) -> None:
        self._dt = None if state.get("dt") is None else _check_step(float(state["dt"]))
        self.steps = int(state["steps"])
        self._origin = float(state["origin"])
        self._origin_steps = int(state["origin_steps"])


def _check_step(dt) -> float:
    dt = float(dt)
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt = {dt!r}; must be a finite time step > 0 s")
    return dt
