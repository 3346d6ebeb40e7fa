"""A run does not start silently on a specimen that is not at rest (issue 26): the console
says so and summary.json records it under ``specimen``."""

import dataclasses
import logging

import pytest

from erodem.config.scenario import parse_scenario_text
from erodem.simulation import Simulation
from tests.conftest import tiny_specimen
from tests.examples.small_runs import FILE_SCENARIO

#: two exchanges: enough to write a summary
SHORT = 4e-5


@pytest.fixture(scope="module")
def tiny():
    return tiny_specimen()


def _run(specimen, run_dir):
    scenario = parse_scenario_text(FILE_SCENARIO.replace("DURATION", repr(SHORT)).replace(
        'file = "tiny.h5"', 'file = "unused.h5"'))
    sim = Simulation(scenario, run_dir, specimen=specimen)
    return sim.run(progress=False)


@pytest.mark.parametrize("at_rest", [True, False])
def test_the_summary_and_the_console_say_whether_the_specimen_is_at_rest(tiny, tmp_path, caplog, at_rest):
    specimen = dataclasses.replace(tiny, report=dataclasses.replace(
        tiny.report, converged=at_rest, note="" if at_rest else "the ratio stalled at 2.0e-03"))
    with caplog.at_level(logging.WARNING, logger="erodem"):
        summary = _run(specimen, tmp_path / "run")
    record = summary["specimen"]
    assert record["at_rest"] is at_rest
    assert record["unbalanced_force_ratio"] == tiny.report.unbalanced_force_ratio
    warned = [r for r in caplog.records if "NOT at rest" in r.getMessage()]
    if at_rest:
        assert not warned and "note" not in record
    else:
        assert len(warned) == 1 and "2.0e-03" in warned[0].getMessage()
        assert record["note"] == "the ratio stalled at 2.0e-03"


def test_the_summary_gives_the_specimens_stress_partition(tiny, tmp_path):
    """summary.json ``stress_partition``: the specimen's alpha and gradients (issue 22): one
    fraction carries all of p', so alpha = 1 and Skempton-Brogan's gradient is Terzaghi's."""
    summary = _run(tiny, tmp_path / "run")
    sp = summary["stress_partition"]
    assert sp["stress_share_by_fraction"] == {"grain": pytest.approx(1.0, abs=1e-12)}
    assert sp["alpha"] == pytest.approx(1.0, abs=1e-12)
    assert sp["skempton_brogan_gradient"] == pytest.approx(sp["terzaghi_gradient"], rel=1e-12)
    # the packing report holds the same partition
    assert tiny.report.stress_partition["alpha"] == pytest.approx(sp["alpha"], rel=1e-12)
    assert sp["free_fines"] is None  # one fraction: no fines to float
