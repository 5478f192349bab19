"""The tests' root: puts tests/ on sys.path, so that a test in any folder can import the helpers
kept here by name (tests/ has no packages; ``udp_helpers`` is the one copy of the free-port and
loopback-socket helpers)."""

from __future__ import annotations

import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:  # pytest's default (prepend) import mode has done it; another may not
    sys.path.insert(0, _HERE)
