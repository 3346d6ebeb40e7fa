"""Ending a ramp once the soil has failed (``loading.stop_after_failure``).

A ramp of gradient steps is run to find where the skeleton gives way (SPEC section 8); the
steps after it add nothing to the two critical gradients and can cost hours (the
experiment's element runs ~10 h a simulated second). :class:`FailureWatch` reads the series
each time a gradient step ends, classifies the completed steps as the run's summary will
(:func:`erodem.report.critical.conclude`, today's thresholds), and says when the run has gone
``steps_after`` steps past the first step whose skeleton deforms.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from erodem.io.outputs import read_series
from erodem.report.critical import StageThresholds, conclude

__all__ = ["FailureWatch"]


class FailureWatch:
    """Watches the series file ``path`` for the end of the ramp's failure.

    Tell it each time a gradient step ends (:meth:`step_ended`, the driver does after the
    exchange that ends it, once the series row there is written); :attr:`reached` is
    ``None`` until the ramp has completed ``steps_after`` steps after the first with the
    skeleton deforming, then the sentence the run's log and summary give. It keeps no state
    but the series file, so a resumed run needs nothing restored.
    """

    def __init__(self, path: str | Path, steps_after: int, thresholds: StageThresholds | None = None):
        self.path = Path(path)
        self.steps_after = int(steps_after)
        self.thresholds = thresholds if thresholds is not None else StageThresholds()
        self.reached: str | None = None

    def step_ended(self, completed: float) -> None:
        """The step at gradient ``completed`` has ended: classify the steps up to it."""
        if self.reached is not None:
            return
        series = read_series(self.path)
        g = np.asarray(series["gradient"], float)
        ends = np.flatnonzero(g == completed)
        if ends.size == 0:
            return
        n = int(ends[-1]) + 1  # up to the completed step's last row (any later row left out)
        done = conclude({k: np.asarray(v)[:n] for k, v in series.items()}, self.thresholds)
        failed = done.skeleton_deformation.first_with
        if failed is None:
            return
        gradients = [st.gradient for st in done.steps]
        after = len(gradients) - 1 - gradients.index(failed)
        if after >= self.steps_after:
            self.reached = (f"skeleton-deformation gradient {done.skeleton_deformation.describe()}; "
                            f"the ramp ended {self.steps_after} step(s) after it, at the end of "
                            f"i = {completed:g} (loading.stop_after_failure = {self.steps_after})")
