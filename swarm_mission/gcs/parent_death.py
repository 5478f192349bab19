"""A child that dies with its parent (Linux ``PR_SET_PDEATHSIG``): the last resort should the
ground station die without stopping its children (docs/cli.md). ``die_with_parent`` is the
``preexec`` of ``ProcessSet.start`` for the stub, the agents, the SITL binaries and the relay: it
runs in the child between fork and exec, so it only calls into the libc loaded here beforehand.
"""

from __future__ import annotations

import ctypes
import signal
import sys

try:
    _LIBC = ctypes.CDLL(None, use_errno=True)  # loaded here: the child between fork and exec only calls it
except OSError:  # pragma: no cover - not Linux/glibc
    _LIBC = None
PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    if _LIBC is not None and sys.platform.startswith("linux"):
        _LIBC.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))
