"""The two ways a sweep stops: bad input, or the sweep machinery itself failing."""

from __future__ import annotations


class SweepError(ValueError):
    """A sweep file, key, value or output folder that cannot be used.

    Raised before any task starts; the message names the field, the value and what is
    allowed (an unknown dotted key names the nearest valid one).
    """


class SweepFailed(RuntimeError):
    """The sweep itself failed (its scheduler was lost, its folder cannot be written).

    Runs recorded so far stay in ``results.csv``; ``--resume`` continues.
    """
