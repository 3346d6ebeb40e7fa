"""Grading assessment: internal-stability criteria from a sieve curve, before any simulation.

Three lines from a scenario or a sieve table to the verdicts::

    from erodem.assess import GradingCurve, assess
    a = assess(GradingCurve.from_csv("sieve.csv"), porosity=0.35)
    print(a.table())          # or a.to_dict(), a.verdicts

A packed specimen (``erodem assess SPECIMEN.h5``): the partition of its effective stress
by fraction and alpha, from :func:`erodem.specimen.stress.stress_partition`, with the
criteria of its grading (:func:`assess_specimen`).

Sizes are in metres internally (CSV files in mm); percentages in percent. See
docs/assessment.md for each criterion's formula, reference and range of validity.
"""

from erodem.assess.assessment import (
    CRITERIA,
    D_VALUE_PERCENTS,
    Assessment,
    SpecimenAssessment,
    assess,
    assess_specimen,
)
from erodem.assess.criteria import NOT_COVERED, STABLE, UNSTABLE
from erodem.assess.grading import (
    DEFAULT_SPECIFIC_GRAVITY,
    GradingCurve,
    GradingError,
    ScenarioSample,
    read_scenario_sample,
    scenario_sample,
)

__all__ = [
    "CRITERIA",
    "DEFAULT_SPECIFIC_GRAVITY",
    "D_VALUE_PERCENTS",
    "NOT_COVERED",
    "STABLE",
    "UNSTABLE",
    "Assessment",
    "GradingCurve",
    "GradingError",
    "ScenarioSample",
    "SpecimenAssessment",
    "assess",
    "assess_specimen",
    "read_scenario_sample",
    "scenario_sample",
]
