"""Numba thread counts: set for the length of a run or a packing, then restored.

Nothing in erodem changes the process's thread count for longer than the call that
asked for it: :func:`numba_threads` sets the count on entry and gives the caller's back
on exit (also when the call raises), so a script that runs a simulation and then its
own Numba code finds the count it had.

:func:`warn_if_oversubscribed` says when the machine is too busy for the run's threads.
"""

from __future__ import annotations

import logging
import os
from contextlib import contextmanager

import numba

log = logging.getLogger("erodem")

#: Free cores below the run's Numba threads by at least this much (1-minute load average)
#: trigger the oversubscription warning of :func:`warn_if_oversubscribed`.
OVERSUBSCRIPTION_MARGIN = 0.5


@contextmanager
def numba_threads(threads: int | None):
    """Run the block on ``threads`` Numba threads (``None``: leave the count as it is).

    Raises ``ValueError`` (from Numba) for a count outside 1..``numba.config.NUMBA_NUM_THREADS``.
    """
    if threads is None:
        yield numba.get_num_threads()
        return
    previous = numba.get_num_threads()
    numba.set_num_threads(int(threads))
    try:
        yield int(threads)
    finally:
        numba.set_num_threads(previous)


def warn_if_oversubscribed(threads: int) -> str | None:
    """Warn when the machine has fewer free cores than the run has Numba threads.

    The DEM launches several parallel regions per step; each waits at its barrier for every
    thread, so a thread that the scheduler has parked behind another process costs a time
    slice (milliseconds) per region. Measured on the 2-core machine (docs/fluid.md section
    8.4): the test model at 1,270-1,290 DEM steps/s alone, 54-350 with a second 2-thread run.
    Returns the message (also logged), or ``None``.
    """
    try:
        load = os.getloadavg()[0]
    except OSError:  # not available on this platform
        return None
    cores = os.cpu_count() or 1
    free = cores - load
    if threads <= 1 or free >= threads - OVERSUBSCRIPTION_MARGIN:
        return None
    msg = (f"the machine is busy (load {load:.1f} on {cores} cores) and this run uses {threads} "
           f"Numba threads: parallel DEM kernels slow down many-fold when threads exceed the free "
           f"cores (docs/fluid.md section 8.4); set dem.threads = {max(1, int(free))} or run one job at a time")
    log.warning("%s", msg)
    return msg
