"""The paper's experiments as sweeps: Table 1 (Experiment 1) and the swarm-size study (Experiment 2).

Each experiment is: build ``MissionSpec``s, run them with ``sweep.run_sweep`` on any executor,
then summarise the per-mission rows into cells and write CSV, Markdown and PNG files.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from swarm_mission.config import VARIANTS

from .metrics import interquartile, median, success_rate
from .result import MissionResult
from .sweep import MissionSpec, run_sweep

CASES = ("case1", "case2")
VARIANT_LABELS = {
    "bayes-swarm": "Bayes-Swarm",
    "sync": "Bayes-Swarm-Sync",
    "explorative": "Bayes-Explorative",
    "no-penalty": "No penalty (Γ ≡ 1)",
    "exhaustive": "Exhaustive search",
}
# Table 1 of the paper (5 robots): (τ, δ); None where the paper prints none.
PAPER_TABLE1 = {
    ("case1", "bayes-swarm"): (0.22, 0.009), ("case1", "sync"): (0.16, 0.008),
    ("case1", "explorative"): (0.50, 0.007), ("case1", "exhaustive"): (6.55, None),
    ("case2", "bayes-swarm"): (0.41, 0.102), ("case2", "sync"): (0.71, 0.066),
    ("case2", "explorative"): (6.11, 0.054), ("case2", "exhaustive"): (31.36, None),
}
# What the paper says in words about the variant without the penalty factor (Section V-B).
PAPER_NOTES = {
    ("case1", "no-penalty"): "stuck at the local mode",
    ("case2", "no-penalty"): "1.5 × Bayes-Swarm's time, poorer δ",
}
CSV_KEYS = ("label", *MissionResult.SUMMARY_KEYS)


@dataclass(frozen=True)
class Cell:
    """One (case, variant[, robots]) cell summarised over its seeds."""

    case: str
    variant: str
    robots: int
    missions: int
    success: float | None
    tau_median: float | None
    tau_iqr: tuple[float, float] | None
    delta_median: float | None
    delta_iqr: tuple[float, float] | None
    delta_finder_median: float | None
    planning_ms_median: float | None
    planning_ms_p95: float | None
    max_samples: int
    wall_s_median: float | None


def summarize(rows: Sequence[dict], case: str, variant: str, robots: int) -> Cell:
    """τ statistics over successful missions only: a timeout is a failure, never a number."""
    found = [r for r in rows if r["found"]]
    taus = [r["tau"] for r in found]
    deltas = [r["mapping_rmse"] for r in rows if r["mapping_rmse"] is not None]
    finder_deltas = [r["mapping_rmse_finder"] for r in found if r["mapping_rmse_finder"] is not None]
    p50 = [r["planning_ms_median"] for r in rows if r["planning_ms_median"] is not None]
    p95 = [r["planning_ms_p95"] for r in rows if r["planning_ms_p95"] is not None]
    return Cell(case, variant, robots, len(rows), success_rate([r["found"] for r in rows]), median(taus),
                interquartile(taus), median(deltas), interquartile(deltas), median(finder_deltas), median(p50),
                median(p95), max((r["max_samples"] for r in rows), default=0),
                median([r["wall_s"] for r in rows if r.get("wall_s") is not None]))


def group(rows: Iterable[dict], *keys: str) -> dict[tuple, list[dict]]:
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(row[k] for k in keys), []).append(row)
    return groups


def write_csv(rows: Sequence[dict], path: Path) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_KEYS, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in CSV_KEYS})


# --- Experiment 1: Table 1 ---------------------------------------------------------------------

def table1_specs(config_dir: str | Path, seeds: int, *, robots: int = 5, cases: Sequence[str] = CASES,
                 variants: Sequence[str] = VARIANTS, overrides: Sequence[str] = (), first_seed: int = 0) -> list[MissionSpec]:
    """Every (case, variant, seed). The lawnmower is deterministic (no seed reaches it), so it runs once."""
    specs = []
    for case in cases:
        path = str(Path(config_dir) / f"{case}.toml")
        for variant in variants:
            chosen = [first_seed] if variant == "exhaustive" else range(first_seed, first_seed + seeds)
            for seed in chosen:
                specs.append(MissionSpec(path, variant, seed, robots, tuple(overrides), label=case))
    return specs


def table1_cells(rows: Sequence[dict]) -> list[Cell]:
    cells = []
    for (case, variant, robots), members in group(rows, "label", "variant", "robots").items():
        cells.append(summarize(members, case, variant, robots))
    order = {v: i for i, v in enumerate(VARIANTS)}
    return sorted(cells, key=lambda c: (c.case, order.get(c.variant, 99)))


def _num(value, digits=3) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _iqr(bounds, digits=3) -> str:
    return "" if bounds is None else f" [{bounds[0]:.{digits}f}, {bounds[1]:.{digits}f}]"


def table1_markdown(cells: Sequence[Cell], *, seeds: int, command: str = "") -> str:
    lines = [
        "# Table 1, measured (fast simulator) beside the paper",
        "",
        f"{seeds} seed(s) per Bayes-Swarm cell; the exhaustive baseline is deterministic and runs once. "
        "τ: median [interquartile range] over the missions that found the source; a timeout counts "
        "only against the success rate. δ: swarm mean (the mean over robots of each robot's RMSE on "
        "the 100 × 100 grid at the mission's end), median [IQR] over all missions; δ_finder: the "
        "finder's model, median over successful missions.",
        "",
    ]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += [
        "| Case | Algorithm | missions | success | τ median [IQR] | paper τ | δ median [IQR] | δ_finder | paper δ | planning ms median / p95 | max samples |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cells:
        paper_tau, paper_delta = PAPER_TABLE1.get((c.case, c.variant), (None, None))
        note = PAPER_NOTES.get((c.case, c.variant))
        paper_tau_text = note if note else _num(paper_tau, 2)
        planning = f"{_num(c.planning_ms_median, 1)} / {_num(c.planning_ms_p95, 1)}" if c.planning_ms_median is not None else "–"
        lines.append(
            f"| {c.case[-1]} | {VARIANT_LABELS.get(c.variant, c.variant)} | {c.missions} | "
            f"{_num(c.success * 100 if c.success is not None else None, 0)} % | {_num(c.tau_median, 2)}{_iqr(c.tau_iqr, 2)} | "
            f"{paper_tau_text} | {_num(c.delta_median)}{_iqr(c.delta_iqr)} | {_num(c.delta_finder_median)} | "
            f"{_num(paper_delta)} | {planning} | {c.max_samples} |"
        )
    return "\n".join(lines) + "\n"


def run_table1(executor, *, out: Path, seeds: int, config_dir: str | Path = "configs", robots: int = 5,
               cases: Sequence[str] = CASES, variants: Sequence[str] = VARIANTS, overrides: Sequence[str] = (),
               progress: bool = True, plots: bool = True, command: str = "") -> list[Cell]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs = table1_specs(config_dir, seeds, robots=robots, cases=cases, variants=variants, overrides=overrides)
    rows = run_sweep(specs, executor, description="table1", progress=progress)
    write_csv(rows, out / "results.csv")
    cells = table1_cells(rows)
    (out / "table1.md").write_text(table1_markdown(cells, seeds=seeds, command=command))
    if plots:
        from . import plots as plotting

        plotting.tau_by_variant(rows, out / "tau_by_variant.png", paper=PAPER_TABLE1, labels=VARIANT_LABELS)
        for case in cases:
            examples = [r for r in rows if r["label"] == case and r["seed"] == min(s.seed for s in specs)]
            if examples:
                plotting.trajectories(str(Path(config_dir) / f"{case}.toml"), overrides, examples,
                                      out / f"trajectories_{case}.png", labels=VARIANT_LABELS)
    return cells


# --- Experiment 2: scalability -----------------------------------------------------------------

def scaling_specs(config_path: str | Path, sizes: Sequence[int], seeds: int, *, variant: str = "bayes-swarm",
                  overrides: Sequence[str] = (), mapping_robots: int | None = 10, first_seed: int = 0) -> list[MissionSpec]:
    return [MissionSpec(str(config_path), variant, seed, n, tuple(overrides), mapping_robots=mapping_robots,
                        label=Path(config_path).stem, keep_paths=False)
            for n in sizes for seed in range(first_seed, first_seed + seeds)]


def scaling_cells(rows: Sequence[dict]) -> list[Cell]:
    cells = [summarize(members, case, variant, robots)
             for (case, variant, robots), members in group(rows, "label", "variant", "robots").items()]
    return sorted(cells, key=lambda c: c.robots)


def scaling_markdown(cells: Sequence[Cell], *, seeds: int, command: str = "") -> str:
    lines = ["# Scalability (Experiment 2), measured", "",
             f"{seeds} seed(s) per size. τ over successful missions; δ: swarm mean over up to 10 robots' models "
             "(evenly spread indices); planning time per model-based decision.", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += ["| robots | missions | success | τ median [IQR] | δ median [IQR] | planning ms median / p95 | max samples | wall s (median) |",
              "|---|---|---|---|---|---|---|---|"]
    for c in cells:
        lines.append(f"| {c.robots} | {c.missions} | {_num(c.success * 100 if c.success is not None else None, 0)} % | "
                     f"{_num(c.tau_median, 2)}{_iqr(c.tau_iqr, 2)} | {_num(c.delta_median)}{_iqr(c.delta_iqr)} | "
                     f"{_num(c.planning_ms_median, 1)} / {_num(c.planning_ms_p95, 1)} | {c.max_samples} | {_num(c.wall_s_median, 1)} |")
    return "\n".join(lines) + "\n"


def run_scaling(executor, *, out: Path, sizes: Sequence[int], seeds: int, config_path: str | Path = "configs/case2.toml",
                overrides: Sequence[str] = (), mapping_robots: int | None = 10, progress: bool = True,
                plots: bool = True, command: str = "") -> list[Cell]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs = scaling_specs(config_path, sizes, seeds, overrides=overrides, mapping_robots=mapping_robots)
    rows = run_sweep(specs, executor, description="scaling", progress=progress)
    write_csv(rows, out / "scaling.csv")
    cells = scaling_cells(rows)
    (out / "scaling.md").write_text(scaling_markdown(cells, seeds=seeds, command=command))
    if plots:
        from . import plots as plotting

        plotting.scaling(cells, out / "scaling.png")
    return cells
