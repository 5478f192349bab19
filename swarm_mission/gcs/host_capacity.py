"""How many agent processes this host can start: ``sim`` warns past one figure and refuses past another.

Each agent of ``sim`` (without ``--in-process``) is a Python process that imports the planner,
pymavlink and the Rerun SDK, then fits a GP per decision. On a host with few cores a big swarm
spends its start-up importing in turn, and once flying its agents' decisions queue for the CPU:
the clock is held (lockstep) or the vehicles hover (without). The figures are agent processes
per core, measured on a 2-core host (docs/cli.md, "How big a swarm this host can start"):

- past ``WARN_PER_CORE`` the start is slow and the mission falls behind the speedup: one line
  before anything starts, naming what would work (``--in-process``, a lower ``--speedup``);
- past ``LIMIT_PER_CORE`` the start takes minutes (on the 2-core host 60 agents took 116 s until
  each had decided once, about 2 s more per agent) and the swarm flies far behind its clock:
  refused (exit 2) unless ``--force``.

``--in-process`` runs every agent as a task of one process: no process count to limit.
"""

from __future__ import annotations

import os

WARN_PER_CORE = 10
LIMIT_PER_CORE = 30


def host_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def capacity_check(vehicles: int, in_process: bool, speedup: float, cores: int | None = None) -> tuple[str, str] | None:
    """None when the host can start the swarm; ("warn", line) or ("refuse", line) if not."""
    if in_process:
        return None
    cores = cores or host_cores()
    per_core = vehicles / cores
    if per_core <= WARN_PER_CORE:
        return None
    lower = max(1.0, speedup / 2)
    works = (f"--in-process (one process for every agent), or a lower --speedup than {speedup:g} "
             f"(e.g. {lower:g}) would")
    if per_core > LIMIT_PER_CORE:
        return "refuse", (f"--vehicles {vehicles}: {vehicles} agent processes on {cores} cores is past the limit "
                          f"of {LIMIT_PER_CORE} per core ({LIMIT_PER_CORE * cores} here): they would take minutes "
                          f"to start and the clock would run far below the speedup; {works} work; --force starts it anyway")
    return "warn", (f"warning: {vehicles} agent processes on {cores} cores (more than {WARN_PER_CORE} per core): "
                    f"a slow start, and the clock will run well below the speedup; {works} keep up")
