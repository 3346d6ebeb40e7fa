"""Stop requests of this process: SIGTERM and SIGINT (a batch scheduler's time limit,
``kill``, Ctrl-C) turned into a request that a long job - a seepage run
(:mod:`erodem.simulation.loop`) or a packing (:mod:`erodem.specimen.resume`) - honours at its
next checkpointable point: it writes its checkpoint there and stops. A second signal gets
the handler the process had before, which ends it at once. Imports nothing of erodem.
"""

from __future__ import annotations

import os
import signal
import threading
from contextlib import contextmanager

__all__ = ["INTERRUPTS", "STOP_SIGNALS", "Interrupts"]

#: the signals that ask a run to stop at its next exchange (a batch scheduler's time limit,
#: ``kill``, Ctrl-C)
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


class Interrupts:
    """Stop requests of this process: the first SIGTERM or SIGINT while a run watches
    asks it to stop at its next exchange; a second one gets the process's previous
    handler (Python's KeyboardInterrupt for SIGINT, termination for SIGTERM).

    Signals are a property of the process, so there is one instance, :data:`INTERRUPTS`.
    Handlers can only be installed from the main thread: :meth:`watching` installs them
    there for the length of a run; a process whose runs go on in other threads (a Dask
    worker) installs them once with :meth:`install` from its main thread. Outside a
    run the handlers pass every signal on to the previous handler.
    """

    def __init__(self):
        #: the signal that asked the runs to stop (None: none asked)
        self.signum: int | None = None
        self._active = 0
        self._previous: dict[int, object] = {}
        self._lock = threading.Lock()

    @property
    def installed(self) -> bool:
        return bool(self._previous)

    def install(self) -> bool:
        """Install the handlers (from the main thread; elsewhere nothing); whether they are in place."""
        if self.installed:
            return True
        if threading.current_thread() is not threading.main_thread():
            return False
        for sig in STOP_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return True

    def uninstall(self) -> None:
        """Give the previous handlers back (main thread)."""
        for sig, old in self._previous.items():
            signal.signal(sig, old)
        self._previous = {}

    def request(self, signum: int = signal.SIGTERM) -> None:
        """Ask the runs of this process to stop at their next exchange (as a signal would)."""
        if self.signum is None:
            self.signum = int(signum)

    def _handle(self, signum, frame) -> None:
        # nothing here logs or prints: a handler may run in the middle of a write
        if self._active and self.signum is None:
            self.signum = int(signum)
            return
        self._pass_on(signum, frame)

    def _pass_on(self, signum, frame) -> None:
        old = self._previous.get(signum, signal.SIG_DFL)
        if callable(old):
            old(signum, frame)
        elif old != signal.SIG_IGN:  # the default action: end the process by the signal itself
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)

    @contextmanager
    def watching(self):
        """The block is a run that stops when asked (the handlers are installed for it
        where this is the main thread and none are). Yields self; :attr:`signum` tells."""
        mine = not self.installed and self.install()
        with self._lock:
            self._active += 1
        try:
            yield self
        finally:
            with self._lock:
                self._active -= 1
                idle = self._active == 0
            if mine:
                self.uninstall()
                if idle:
                    self.signum = None


#: the stop requests of this process (see :class:`Interrupts`)
INTERRUPTS = Interrupts()
