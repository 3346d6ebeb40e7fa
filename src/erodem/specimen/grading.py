"""Grading of a specimen: the one grading type (:mod:`erodem.config.grading`), and the
grading of grains brought from a file.

:class:`Fraction` and :class:`Grading` are the scenario's own (``sample.grading``);
they are named here too for the specimen's Python API. ``SpecimenError`` is
:class:`~erodem.config.errors.ScenarioError` (one error type for every input).
"""

from __future__ import annotations

import numpy as np

from erodem.config.errors import ScenarioError
from erodem.config.grading import (  # noqa: F401  (the specimen's names for them)
    DEFAULT_DISTRIBUTION,
    DISTRIBUTIONS,
    MASS_FRACTION_SUM_TOL,
    Fraction,
    Grading,
)

#: the specimen's name for the one input error
SpecimenError = ScenarioError


def grading_from_grains(radius: np.ndarray, fraction: np.ndarray) -> Grading:
    """The grading of given grains: per fraction index, its diameter range [m] (a single
    diameter where all its grains are equal) and mass share (equal density), for grains
    brought from a file."""
    radius = np.asarray(radius, dtype=np.float64)
    fraction = np.asarray(fraction)
    vol = radius**3
    total = vol.sum()
    spans, shares = [], []
    for k in range(int(fraction.max()) + 1):
        mine = fraction == k
        if not mine.any():
            raise ScenarioError(f"sample.file: fraction {k} has no grain; number fractions 0, 1, ...")
        d = 2.0 * radius[mine]
        spans.append((float(d.min()), float(d.max())))
        shares.append(float(vol[mine].sum() / total))
    shares[-1] = 1.0 - sum(shares[:-1])  # make the shares sum to 1 exactly
    return Grading([Fraction.single(lo, w) if lo == hi else Fraction.range(lo, hi, w, "uniform")
                    for (lo, hi), w in zip(spans, shares)])
