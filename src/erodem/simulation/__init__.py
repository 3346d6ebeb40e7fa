"""The run driver, one module a job.

- :mod:`~erodem.simulation.driver`: :class:`Simulation`, the scripting API
  (``Simulation.from_config(path).run()``), which puts the parts together;
- :mod:`~erodem.simulation.build`: scenario -> specimen -> coupled model;
- :mod:`~erodem.simulation.loop`: the time loop and its scheduled events;
- :mod:`~erodem.simulation.rows`: monitor-row assembly (:data:`COLUMNS`);
- :mod:`~erodem.simulation.outputs`: the files of a run folder;
- :mod:`~erodem.simulation.checkpoint`: save and restore through each object's own
  ``checkpoint_state``/``restore_state``;
- :mod:`~erodem.simulation.errors`: :class:`RunError`.
"""

from erodem.simulation.driver import DEFAULT_SCENARIO, Simulation
from erodem.simulation.errors import RunError
from erodem.simulation.rows import BASE_COLUMNS, COLUMNS, TRACKED
from erodem.threads import warn_if_oversubscribed

__all__ = ["BASE_COLUMNS", "COLUMNS", "DEFAULT_SCENARIO", "RunError", "Simulation", "TRACKED",
           "warn_if_oversubscribed"]
