"""The specimen request of a scenario, checked against this machine before anything is
allocated: what ``erodem check``, ``erodem pack`` and ``erodem run`` all do first."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from erodem.config.scenario import Scenario
from erodem.specimen.pack import Estimate, check_resources, estimate
from erodem.specimen.spec import DemSettings, SampleSpec


@dataclass(frozen=True)
class SpecimenRequest:
    """What packing a scenario's specimen takes.

    Attributes
    ----------
    spec : SampleSpec
        Container, grading, porosity, seed, packing parameters.
    dem : DemSettings
        The run's step, stiffness and friction.
    grains : (x, radius, fraction) or None
        Grains of a grain CSV in ``sample.file`` (settled, not placed).
    estimate : Estimate
        Grain count, memory and packing time.
    """

    spec: SampleSpec
    dem: DemSettings
    grains: tuple | None
    estimate: Estimate


def specimen_request(scenario: Scenario, base_dir: str | Path | None = None, *,
                     threads: int | None = None, force: bool = False) -> SpecimenRequest:
    """The request of ``scenario`` (relative paths from ``base_dir``), refused with a
    :class:`~erodem.config.errors.ScenarioError` when this machine cannot hold it (unless
    ``force``). Nothing is allocated."""
    scenario.require("pack", base_dir)
    grains = None
    if scenario.sample.file is not None:
        from erodem.specimen.io import read_grain_csv

        grains = read_grain_csv(scenario.sample.resolved_file(base_dir).resolve())
    spec = SampleSpec.from_scenario(scenario, grains=grains)
    est = estimate(spec, threads=threads or scenario.dem.threads)
    check_resources(est, force)
    return SpecimenRequest(spec, DemSettings.from_scenario(scenario.dem), grains, est)
