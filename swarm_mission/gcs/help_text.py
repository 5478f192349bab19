"""What the ground station's ``--help`` and ``--version`` show: the metric legend and the installed
version (the default mission's values in help texts: ``swarm_mission.config.help``)."""

from __future__ import annotations

# What a mission's one-line summary reports (fastsim --help and its output, docs/experiments.md).
METRIC_LEGEND = ("t_found: mission time (s, simulated) when a robot first came within the detection radius ε "
                 "of the source; tau (τ) = (t_found − t_idealized) / t_idealized, t_idealized = "
                 "‖source − start‖ / speed, the paper's relative completion time (lower is better, ≈ 0 a "
                 "straight flight); delta (δ): RMSE of the robots' GP mean against the true field on a "
                 "100 × 100 grid, the mapping error (mean over the scored robots)")


def version_text(prog: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"{prog} {version('swarm-mission')}"
    except PackageNotFoundError:  # pragma: no cover - running from a tree that was never installed
        return f"{prog} (not installed)"
