"""The time loop: coupling cycles, with the output events on their schedules.

:func:`run_exchanges` advances the coupled model one cycle at a time (an exchange and
``interval`` DEM steps) up to a total count of exchanges, and after each cycle fires
every :class:`Event` whose :class:`~erodem.schedules.TimeInterval` is due. Time is
the exchange count times the fluid step, so the last cycle of a run of duration T ends
at T.

:data:`INTERRUPTS` turns SIGTERM and SIGINT into a request to stop at the next exchange
(the run then writes a checkpoint there and its summary says "interrupted"); a second
signal gets the handler the process had before, which ends it at once.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass

from erodem.interrupts import INTERRUPTS, STOP_SIGNALS, Interrupts  # noqa: F401  (the names loop.py had)
from erodem.schedules import TimeInterval


@dataclass
class Event:
    """An output event: ``action()`` when ``schedule`` is due.

    Attributes
    ----------
    schedule : TimeInterval
        When (in exchanges).
    action : callable
        What; called with no argument, returns anything.
    at_end : bool
        Fire after the last cycle too (the series' last row, the last snapshot).
    before : bool
        Advance the schedule before the action (a checkpoint saves the schedule moved
        past itself, so that a resumed run does not repeat it); such an event never
        fires after the last cycle.
    """

    schedule: TimeInterval
    action: Callable[[], object]
    at_end: bool = True
    before: bool = False

    def poll(self, n: int, last: bool):
        """Fire if due at exchange ``n`` (``last``: the run's last); the action's result or None."""
        if self.before:
            if last or not self.schedule.due(n):
                return None
            self.schedule.advance(n)
            return self.action()
        if not (self.schedule.due(n) or (last and self.at_end)):
            return None
        result = self.action()
        self.schedule.advance(n)
        return result




def run_exchanges(model, n_total: int, events: list[Event], *, progress: bool = True,
                  describe: Callable[[object], str] | None = None,
                  stop: Callable[[], bool] | None = None) -> bool:
    """Cycle ``model`` from its exchange count to ``n_total``, polling ``events`` after
    each cycle (in order); returns False when ``stop()`` (asked after each cycle's
    events) ended it early, True when it reached ``n_total``.

    ``describe(result)`` of the first event's result, if given, is shown on the progress
    bar with the DEM speed.
    """
    eng = model.engine
    n_done = model.n_exchanges
    steps0, wall0 = eng.steps, _time.perf_counter()
    bar = _progress(progress, n_total, n_done)
    try:
        while n_done < n_total:
            model.advance(n_exchanges=1)
            n_done += 1
            results = [ev.poll(n_done, n_done == n_total) for ev in events]
            if describe is not None and results and results[0] is not None:
                speed = (eng.steps - steps0) / max(_time.perf_counter() - wall0, 1e-9)
                bar.set_postfix_str(f"{describe(results[0])} {speed:.3g} steps/s", refresh=False)
            bar.update(1)
            if stop is not None and n_done < n_total and stop():
                return False
    finally:
        bar.close()
    return True


def _progress(enabled: bool, total: int, initial: int):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, unit="exch",
                desc="seepage", dynamic_ncols=True, mininterval=1.0)
