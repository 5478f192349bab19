"""Ctrl-C and SIGTERM for a whole run, its start-up included.

Python runs a signal handler between two bytecodes of the main thread, wherever that is. While
``subprocess`` forks a child with a ``preexec_fn`` that may be inside an at-fork hook (logging
registers one), where an exception is printed as "Exception ignored" and dropped: a Ctrl-C
pressed while a big swarm is being spawned was lost and the children kept coming. So:

- the first SIGINT or SIGTERM raises ``KeyboardInterrupt`` at once, except inside a
  ``spawning()`` block, where it is only noted and raised as the block ends (the child just
  started is recorded by then, so the shutdown reaps it too); ``check()`` raises it at the safe
  points of a loop, should the first raise have been swallowed anyway;
- once the run is closing (``closing()``: the shutdown, the summary, the recording's merge) or
  after the first, a signal is counted and never raised: a second Ctrl-C does not cut the
  shutdown short, nor a SIGTERM the summary.

A SIGINT that was ignored when the run began (a shell's background job, ``nohup``) stays ignored.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager


class StopSignals:
    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None  # the first signal that asked to stop
        self.count = 0  # every stop signal received, the first included
        self._deferred = 0
        self._raised = False
        self._closing = False
        self._previous: dict[int, object] = {}

    # ------------------------------------------------------------------ install / restore
    def install(self) -> "StopSignals":
        if threading.current_thread() is not threading.main_thread():
            return self  # signal handlers belong to the main thread: a caller in a thread keeps its own
        for sig in self.SIGNALS:
            old = signal.getsignal(sig)
            if sig == signal.SIGINT and old == signal.SIG_IGN:
                continue
            self._previous[sig] = old
            signal.signal(sig, self._handle)
        return self

    def restore(self) -> None:
        for sig, old in self._previous.items():
            signal.signal(sig, old)
        self._previous.clear()

    def __enter__(self) -> "StopSignals":
        return self.install()

    def __exit__(self, *exc) -> None:
        self.restore()

    # ------------------------------------------------------------------ the handler and its safe points
    @property
    def requested(self) -> bool:
        return self.signum is not None

    def _handle(self, signum, frame) -> None:
        self.count += 1
        if self.signum is None:
            self.signum = signum
        self.check()

    def check(self) -> None:
        """Raise the pending stop here, once: not while spawning, not while closing."""
        if self.signum is None or self._raised or self._deferred or self._closing:
            return
        self._raised = True
        raise KeyboardInterrupt

    @contextmanager
    def spawning(self):
        """A child is being started: a signal waits until it is (and is recorded), then raises."""
        self._deferred += 1
        try:
            yield
        finally:
            self._deferred -= 1
        self.check()

    def closing(self) -> None:
        """From here on (shutdown, summary) signals are counted, never raised."""
        self._closing = True
