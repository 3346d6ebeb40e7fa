"""Numba thread counts: set for the length of a run or a packing, then restored.

Nothing in erodem changes the process's thread count for longer than the call that
asked for it: :func:`numba_threads` sets the count on entry and gives the caller's back
on exit (also when the call raises), so a script that runs a simulation and then its
own Numba code finds the count it had.

:func:`prefer_openmp` puts Numba's OpenMP threading layer first for the process, before its
first parallel launch and unless the user chose a layer, and :class:`ExecutionChooser`
runs a step's chunks on parallel threads or one after the other, whichever is faster on the
machine as it is (docs/performance.md, "The threading layer and small runs").

:func:`warn_if_oversubscribed` says when the machine is too busy for the run's threads:
it measures the *other* processes' load (:func:`others_load`), so that erodem's own
packing just before the run, which fills the 1-minute load average, raises no alarm.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from contextlib import contextmanager

import numba
import numpy as np

log = logging.getLogger("erodem")

#: Free cores below the run's Numba threads by at least this much (cores kept busy by the
#: other processes) trigger the oversubscription warning of :func:`warn_if_oversubscribed`.
OVERSUBSCRIPTION_MARGIN = 0.5
#: seconds over which :func:`others_load` samples the CPU time (a run start pays it once,
#: and only when the load average says the machine may be busy)
LOAD_SAMPLE_WINDOW_S = 0.5
#: the kernel's CPU counters (Linux); elsewhere the 1-minute load average is used
PROC_STAT = "/proc/stat"
#: Numba's threading layers in erodem's order of preference. A parallel region on 2 threads
#: costs 3.9 us to launch under OpenMP, 55 us under the workqueue and 500 us under TBB
#: (measured on the 2-core VM, 2026-12-24: benchmarks/RESULTS.md, "The threading layer"),
#: and the DEM launches two regions a step. Numba's own order puts TBB first wherever a TBB
#: library is installed (a Debian machine with YADE or LIGGGHTS has one).
THREADING_LAYER_PRIORITY = ("omp", "tbb", "workqueue")
#: Below this many grains the engine splits a step's work in one chunk (the serial kernels;
#: the same bits on any thread count), from it in one chunk per Numba thread; a packing keeps
#: this bound, so that a specimen of fewer grains is the same on any machine.
PARALLEL_MIN_GRAINS = 4000
#: ... and a seepage run this one: the quick default's 932 grains ran their exchanges up to
#: 1.5 x faster on 2 threads than on one on an idle machine (benchmarks/RESULTS.md, "The
#: threading layer"). Whether the chunks then run on parallel threads or one after the other
#: is :class:`ExecutionChooser`'s choice, which does not change the bits.
RUN_PARALLEL_MIN_GRAINS = 500
#: :class:`ExecutionChooser`: kernel calls in the first mode before the first probe of the
#: other, the calls a probe takes, the most calls between two probes (the interval doubles
#: each time the probe loses), the fewest steps a call must have to be timed (a one-step call
#: carries the fixed costs), and how much faster the other mode must be to be taken
PROBE_FIRST_CALLS = 20
PROBE_CALLS = 4
PROBE_MAX_INTERVAL = 5120
PROBE_MIN_STEPS = 4
SWITCH_RATIO = 0.9


class ExecutionChooser:
    """Whether a step split in several chunks runs them on parallel threads or one after the
    other on one thread, call by call, whichever has been faster.

    Both give the same bits: the chunks, their buffers and the order in which they are
    reduced are the same, only the threads running them differ (the serial twins of
    :mod:`erodem.integrate.leapfrog` loop over the same chunks). So the choice can follow the
    machine: parallel on free cores, serial where other processes keep the second core busy
    and every parallel region waits a time slice at its barrier (docs/fluid.md section 8.4).

    It starts parallel; after :data:`PROBE_FIRST_CALLS` timed calls it runs
    :data:`PROBE_CALLS` in the other mode and takes that mode if its fastest call per step beat
    the fastest of the current mode's last calls by :data:`SWITCH_RATIO`. A probe that loses
    doubles the interval to the next (up to :data:`PROBE_MAX_INTERVAL`), so a machine whose
    speed does not change pays less and less for asking. ``fixed`` True or False pins the mode.
    """

    def __init__(self, fixed: bool | None = None):
        self.fixed = fixed
        self.mode = True if fixed is None else bool(fixed)
        self.interval = PROBE_FIRST_CALLS
        self.calls_left = self.interval
        self.probe_left = 0
        self.recent: list[float] = []
        self.probe: list[float] = []
        #: how many times the mode changed (the run's summary reports it)
        self.switches = 0

    def parallel(self) -> bool:
        """The mode of the next call: True for parallel threads."""
        return self.mode if self.probe_left == 0 else not self.mode

    def record(self, parallel: bool, steps: int, seconds: float) -> None:
        """A call of ``steps`` steps in mode ``parallel`` took ``seconds`` of wall time."""
        if self.fixed is not None or steps < PROBE_MIN_STEPS:
            return
        cost = seconds / steps
        if self.probe_left > 0 and parallel != self.mode:
            self.probe.append(cost)
            self.probe_left -= 1
            if self.probe_left == 0:
                if self.recent and min(self.probe) < SWITCH_RATIO * min(self.recent):
                    self.mode = not self.mode
                    self.switches += 1
                    self.interval = PROBE_FIRST_CALLS
                else:
                    self.interval = min(2 * self.interval, PROBE_MAX_INTERVAL)
                self.calls_left, self.recent = self.interval, []
            return
        if parallel != self.mode:
            return
        self.recent = (self.recent + [cost])[-PROBE_CALLS:]
        self.calls_left -= 1
        if self.calls_left <= 0:
            self.probe_left, self.probe = PROBE_CALLS, []


@contextmanager
def numba_threads(threads: int | None):
    """Run the block on ``threads`` Numba threads (``None``: leave the count as it is).

    Raises ``ValueError`` (from Numba) for a count outside 1..``numba.config.NUMBA_NUM_THREADS``.
    """
    prefer_openmp()  # setting or reading the count starts Numba's layer
    if threads is None:
        yield numba.get_num_threads()
        return
    previous = numba.get_num_threads()
    numba.set_num_threads(int(threads))
    try:
        yield int(threads)
    finally:
        numba.set_num_threads(previous)


def prefer_openmp() -> bool:
    """Put OpenMP first among Numba's threading layers (:data:`THREADING_LAYER_PRIORITY`)
    for this process, unless the user chose a layer (``NUMBA_THREADING_LAYER`` or
    ``NUMBA_THREADING_LAYER_PRIORITY`` in the environment, or Numba's config set by hand) or a
    layer was already started (it is chosen once, at the first parallel launch). Called by
    the engine when it is built; importing erodem sets nothing. Returns whether it set it."""
    from numba.np.ufunc import parallel

    if parallel._is_initialized:
        return False
    if "NUMBA_THREADING_LAYER" in os.environ or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ:
        return False
    if str(numba.config.THREADING_LAYER).lower() != "default":
        return False
    if list(numba.config.THREADING_LAYER_PRIORITY) != ["tbb", "omp", "workqueue"]:  # set by hand
        return False
    numba.config.THREADING_LAYER_PRIORITY = list(THREADING_LAYER_PRIORITY)
    return True


def use_threads(n: int) -> None:
    """A script's start: :func:`prefer_openmp` (before Numba's first parallel launch fixes
    its layer), then ``n`` Numba threads for this process. The benchmarks call it first."""
    prefer_openmp()
    numba.set_num_threads(int(n))


@numba.njit(parallel=True, cache=True)
def _launch(out):
    """A parallel loop over ``out`` (float64[:]): starts Numba's threading layer."""
    for i in numba.prange(out.shape[0]):
        out[i] = i


def threading_layer() -> str:
    """Numba's threading layer in this process ("omp", "tbb" or "workqueue"), started by a
    one-element parallel loop if none was yet (after :func:`prefer_openmp`)."""
    from numba.np.ufunc import parallel

    if not parallel._is_initialized:
        prefer_openmp()
        _launch(np.zeros(1))
    return numba.threading_layer()


def machine_busy_s() -> float | None:
    """CPU seconds the whole machine has been busy since boot (all cores, all processes:
    user, nice, system, irq, softirq, steal of ``/proc/stat``); ``None`` where unreadable."""
    try:
        with open(PROC_STAT) as fh:
            fields = fh.readline().split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu" or len(fields) < 8:
        return None
    user, nice, system, _idle, _iowait, irq, softirq = (int(v) for v in fields[1:8])
    steal = int(fields[8]) if len(fields) > 8 else 0
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def own_cpu_s() -> float:
    """CPU seconds of this process (all its threads) and its waited-for children."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def others_load(window: float = LOAD_SAMPLE_WINDOW_S) -> float | None:
    """Cores kept busy by the other processes over the next ``window`` seconds: the
    machine's busy CPU time minus this process's own, over the wall time; ``None`` where
    the machine's counters cannot be read."""
    busy0, own0, t0 = machine_busy_s(), own_cpu_s(), time.monotonic()
    if busy0 is None:
        return None
    time.sleep(window)
    busy1, own1, t1 = machine_busy_s(), own_cpu_s(), time.monotonic()
    if busy1 is None or t1 <= t0:
        return None
    return max(0.0, ((busy1 - busy0) - (own1 - own0)) / (t1 - t0))


def warn_if_oversubscribed(threads: int, *, sample: Callable[[], float | None] | None = None) -> str | None:
    """Warn when the other processes leave fewer free cores than the run has Numba threads.

    The DEM launches several parallel regions per step; each waits at its barrier for every
    thread, so a thread that the scheduler has parked behind another process costs a time
    slice (milliseconds) per region. Measured on the 2-core machine (docs/fluid.md section
    8.4): the test model at 1,270-1,290 DEM steps/s alone, 54-350 with a second 2-thread run.

    The load is that of the other processes, sampled over :data:`LOAD_SAMPLE_WINDOW_S`
    (``sample()``, default :func:`others_load`), not the 1-minute load average, which
    counts erodem's own packing just before and lags a load that has just begun; where
    the CPU counters cannot be read, the load average is used as it is.
    Returns the message (also logged), or ``None``.
    """
    if threads <= 1:
        return None
    cores = os.cpu_count() or 1
    load = (sample or others_load)()
    whose = " from other processes"
    if load is None:  # no CPU counters: the load average as it is
        try:
            load, whose = os.getloadavg()[0], ""
        except OSError:  # not available on this platform
            return None
    free = cores - load
    if free >= threads - OVERSUBSCRIPTION_MARGIN:
        return None
    msg = (f"the machine is busy (load {load:.1f} on {cores} cores{whose}) and this run uses {threads} "
           f"Numba threads: parallel DEM kernels slow down many-fold when threads exceed the free "
           f"cores (docs/fluid.md section 8.4); set dem.threads = {max(1, int(free))} or run one job at a time")
    log.warning("%s", msg)
    return msg
