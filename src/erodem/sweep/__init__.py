"""Ensembles and sweeps of scenarios on Dask, with bootstrap intervals (``erodem sweep``).

Three lines from a sweep file to the table of critical gradients::

    from erodem.sweep import load_sweep, run_sweep
    outcome = run_sweep(load_sweep("sweep.toml"), "sweep-out", workers=2)
    print(outcome.summary.read_text())

Modules: :mod:`~erodem.sweep.spec` (the sweep file, its points and runs),
:mod:`~erodem.sweep.keys` (dotted scenario keys), :mod:`~erodem.sweep.tasks` (what a
worker runs), :mod:`~erodem.sweep.runner` (the Dask graph), :mod:`~erodem.sweep.results`
(``results.csv``), :mod:`~erodem.sweep.stats` (mean, standard deviation, bootstrap
interval), :mod:`~erodem.sweep.report` (``report.md`` and figures). See docs/sweeps.md.
"""

from erodem.sweep.errors import SweepError, SweepFailed
from erodem.sweep.spec import Point, SweepSpec, Task, load_sweep
from erodem.sweep.stats import bootstrap_ci, describe


def run_sweep(*args, **kwargs):
    """:func:`erodem.sweep.runner.run_sweep` (imported on first use: it imports Dask)."""
    from erodem.sweep.runner import run_sweep as _run

    return _run(*args, **kwargs)


__all__ = ["Point", "SweepError", "SweepFailed", "SweepSpec", "Task", "bootstrap_ci", "describe",
           "load_sweep", "run_sweep"]
