"""The one input error of erodem.

Every reader of user input (scenario files and their tables, the Python API's specimen
requests, sieve tables, grain files) raises :class:`ScenarioError`, whose message names
each problem as ``section.key = value: rule`` (``sample.porosity = 1.2: allowed range is
(0, 1)``), and for an unknown key the nearest valid one. ``erodem.specimen.SpecimenError``
and ``erodem.assess.GradingError`` are other names of the same class.
"""

from __future__ import annotations


class ScenarioError(ValueError):
    """Invalid input; the message names each bad key (``section.key``), its value and the rule."""


def problem(key: str, value, rule: str) -> str:
    """``key = value: rule`` (the value as Python writes it)."""
    return f"{key} = {value!r}: {rule}"
