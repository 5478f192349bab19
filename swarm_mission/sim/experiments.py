"""The paper's experiments as sweeps: Table 1 (Experiment 1) and the swarm-size study (Experiment 2).

Each experiment is: build ``MissionSpec``s, run them with ``sweep.run_sweep`` on any executor,
then summarise the per-mission rows into cells and write CSV, Markdown and PNG files.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict, dataclass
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
CSV_KEYS = ("label", "row", *MissionResult.SUMMARY_KEYS, "noise_floor", "lipschitz")
TAU_DECIMALS = 6  # τ values equal to this many decimals count as one mission when counting distinct τ


@dataclass(frozen=True)
class Row:
    """One row of Table 1: a variant and the config overrides that distinguish the row."""

    name: str  # unique key, e.g. "bayes-swarm/global"
    variant: str
    overrides: tuple[str, ...] = ()
    label: str = ""  # what the table prints (default: the variant's label)


# The variants named after the paper, each with Algorithm 1's line 8 read literally (planner.optimizer =
# algorithm1, the paper's reading; the configs fly "robust").
PAPER_ROWS = tuple(Row(v, v, ("planner.optimizer=algorithm1",)) for v in VARIANTS)
# Beside them: the global optimizer, the GP noise floor at two more values, and L estimated (docs/algorithm.md);
# the literal optimizer with its stall escape (docs/algorithm.md, "The optimizer").
SENSITIVITY_ROWS = (
    Row("bayes-swarm/robust", "bayes-swarm", ("planner.optimizer=robust",),
        "Bayes-Swarm, robust optimizer (the default for flying)"),
    Row("bayes-swarm/global", "bayes-swarm", ("planner.optimizer=global",), "Bayes-Swarm, global optimizer"),
    Row("bayes-swarm/algorithm1-escape", "bayes-swarm", ("planner.optimizer=algorithm1-escape",),
        "Bayes-Swarm, line 8 + stall escape"),
    Row("bayes-swarm/noise_floor=1e-8", "bayes-swarm", ("planner.noise_floor=1e-8",), "Bayes-Swarm, σ_n² ≥ 1e-8"),
    Row("bayes-swarm/noise_floor=1e-4", "bayes-swarm", ("planner.noise_floor=1e-4",), "Bayes-Swarm, σ_n² ≥ 1e-4"),
    Row("bayes-swarm/lipschitz=estimate", "bayes-swarm", ("planner.lipschitz=estimate",),
        "Bayes-Swarm, L = max ‖∇μ‖"),
)


@dataclass(frozen=True)
class Cell:
    """One (case, row[, robots]) cell summarised over its seeds."""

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
    row: str = ""
    optimizer: str = ""  # the optimizer(s) the missions ran ("algorithm1", "global", "lawnmower")
    noise_floor: float | None = None
    lipschitz: float | str | None = None
    distinct_tau: int = 0  # how many different τ the successful missions produced (TAU_DECIMALS)


def distinct_taus(rows: Sequence[dict]) -> int:
    """How many distinct missions (by τ) the seeds produced: seeds that repeat one mission count once."""
    return len({round(r["tau"], TAU_DECIMALS) for r in rows if r["found"] and r["tau"] is not None})


def summarize(rows: Sequence[dict], case: str, variant: str, robots: int, row: str = "") -> Cell:
    """τ statistics over successful missions only: a timeout is a failure, never a number."""
    found = [r for r in rows if r["found"]]
    taus = [r["tau"] for r in found]
    deltas = [r["mapping_rmse"] for r in rows if r["mapping_rmse"] is not None]
    finder_deltas = [r["mapping_rmse_finder"] for r in found if r["mapping_rmse_finder"] is not None]
    p50 = [r["planning_ms_median"] for r in rows if r["planning_ms_median"] is not None]
    p95 = [r["planning_ms_p95"] for r in rows if r["planning_ms_p95"] is not None]
    floors = {r.get("noise_floor") for r in rows}
    lipschitz = {r.get("lipschitz") for r in rows}
    return Cell(case, variant, robots, len(rows), success_rate([r["found"] for r in rows]), median(taus),
                interquartile(taus), median(deltas), interquartile(deltas), median(finder_deltas), median(p50),
                median(p95), max((r["max_samples"] for r in rows), default=0),
                median([r["wall_s"] for r in rows if r.get("wall_s") is not None]),
                row=row or variant, optimizer="/".join(sorted({r.get("optimizer") or "" for r in rows})),
                noise_floor=floors.pop() if len(floors) == 1 else None,
                lipschitz=lipschitz.pop() if len(lipschitz) == 1 else None, distinct_tau=distinct_taus(rows))


def cell_from_dict(data: dict) -> Cell:
    """A Cell back from its JSON form (the committed results files)."""
    data = dict(data)
    for key in ("tau_iqr", "delta_iqr"):
        if data.get(key) is not None:
            data[key] = tuple(data[key])
    return Cell(**data)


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


def write_results_json(path: Path, experiment: str, cells: Sequence[Cell], rows: Sequence[dict], *, seeds,
                       command: str = "", commit: str | None = None, date: str | None = None) -> None:
    """The record docs/experiments.md quotes: the command, the commit, the date, every cell and every
    mission's flat metrics (tests/test_docs.py checks the documented tables against it)."""
    record = {
        "experiment": experiment, "command": command, "commit": commit, "date": date, "seeds": seeds,
        "cells": [asdict(c) for c in cells],
        "missions": [{k: row.get(k) for k in CSV_KEYS} for row in rows],
    }
    path.write_text(json.dumps(record, indent=1) + "\n")


# --- Experiment 1: Table 1 ---------------------------------------------------------------------

ROW_NAMES = tuple(r.name for r in (*PAPER_ROWS, *SENSITIVITY_ROWS))


def table1_rows(variants: Sequence[str] = VARIANTS, sensitivity: bool = True,
                names: Sequence[str] | None = None) -> list[Row]:
    """The rows to run: the paper's for ``variants`` (and, with ``sensitivity``, their sensitivity
    rows); ``names`` instead picks rows by name, in the table's order."""
    if names is not None:
        return [r for r in (*PAPER_ROWS, *SENSITIVITY_ROWS) if r.name in names]
    rows = [r for r in PAPER_ROWS if r.variant in variants]
    if sensitivity:
        rows += [r for r in SENSITIVITY_ROWS if r.variant in variants]
    return rows


def table1_specs(config_dir: str | Path, seeds: int, *, robots: int = 5, cases: Sequence[str] = CASES,
                 variants: Sequence[str] = VARIANTS, overrides: Sequence[str] = (), first_seed: int = 0,
                 rows: Sequence[Row] | None = None) -> list[MissionSpec]:
    """Every (case, row, seed). The lawnmower is deterministic (no seed reaches it), so it runs once."""
    specs = []
    for case in cases:
        path = str(Path(config_dir) / f"{case}.toml")
        for row in (rows if rows is not None else table1_rows(variants, sensitivity=False)):
            chosen = [first_seed] if row.variant == "exhaustive" else range(first_seed, first_seed + seeds)
            for seed in chosen:
                specs.append(MissionSpec(path, row.variant, seed, robots, (*overrides, *row.overrides), label=case,
                                         row=row.name))
    return specs


def _with_row(rows: Iterable[dict]) -> list[dict]:
    """Missions without a row name (older results) belong to their variant's row."""
    return [row if row.get("row") else {**row, "row": row["variant"]} for row in rows]


def table1_cells(rows: Sequence[dict], row_order: Sequence[str] = ()) -> list[Cell]:
    cells = []
    for (case, name, variant, robots), members in group(_with_row(rows), "label", "row", "variant", "robots").items():
        cells.append(summarize(members, case, variant, robots, row=name))
    order = {name: i for i, name in enumerate(row_order or [r.name for r in (*PAPER_ROWS, *SENSITIVITY_ROWS)])}
    return sorted(cells, key=lambda c: (c.case, order.get(c.row, 99)))


def _num(value, digits=3) -> str:
    return "–" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.{digits}f}"


def _iqr(bounds, digits=3) -> str:
    return "" if bounds is None else f" [{bounds[0]:.{digits}f}, {bounds[1]:.{digits}f}]"


def _row_label(cell: Cell) -> str:
    for row in (*PAPER_ROWS, *SENSITIVITY_ROWS):
        if row.name == cell.row:
            return row.label or VARIANT_LABELS.get(row.variant, row.variant)
    return cell.row or VARIANT_LABELS.get(cell.variant, cell.variant)


def _floor(value) -> str:
    return "–" if value is None else f"{value:.0e}"


def _lipschitz(value) -> str:
    return "–" if value is None else (value if isinstance(value, str) else f"{value:g}")


TABLE1_HEADER = (
    "| Case | Algorithm | optimizer | σ_n² floor | L | missions | distinct τ | success | τ median [IQR] | paper τ "
    "| δ median [IQR] | δ_finder | paper δ | planning ms median / p95 | max samples |"
)


def table1_lines(cells: Sequence[Cell]) -> list[str]:
    """The table's rows, one per cell (what tests/test_docs.py looks for in docs/experiments.md)."""
    lines = []
    for c in cells:
        paper_tau, paper_delta = PAPER_TABLE1.get((c.case, c.variant), (None, None))
        note = PAPER_NOTES.get((c.case, c.variant))
        paper_tau_text = note if note else _num(paper_tau, 2)
        planning = f"{_num(c.planning_ms_median, 1)} / {_num(c.planning_ms_p95, 1)}" if c.planning_ms_median is not None else "–"
        exhaustive = c.variant == "exhaustive"
        lines.append(
            f"| {c.case[-1]} | {_row_label(c)} | {c.optimizer or '–'} | {'–' if exhaustive else _floor(c.noise_floor)} | "
            f"{'–' if exhaustive else _lipschitz(c.lipschitz)} | {c.missions} | {c.distinct_tau} | "
            f"{_num(c.success * 100 if c.success is not None else None, 0)} % | {_num(c.tau_median, 2)}{_iqr(c.tau_iqr, 2)} | "
            f"{paper_tau_text} | {_num(c.delta_median)}{_iqr(c.delta_iqr)} | {_num(c.delta_finder_median)} | "
            f"{_num(paper_delta)} | {planning} | {c.max_samples} |"
        )
    return lines


def table1_markdown(cells: Sequence[Cell], *, seeds: int, command: str = "") -> str:
    lines = [
        "# Table 1, measured (fast simulator) beside the paper",
        "",
        f"{seeds} seed(s) per Bayes-Swarm cell; the exhaustive baseline is deterministic and runs once. "
        "τ: median [interquartile range] over the missions that found the source; a timeout counts "
        "only against the success rate. distinct τ: how many different missions (by τ) the seeds gave. "
        "δ: swarm mean (the mean over robots of each robot's RMSE on "
        "the 100 × 100 grid at the mission's end), median [IQR] over all missions; δ_finder: the "
        "finder's model, median over successful missions.",
        "",
    ]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += [TABLE1_HEADER, "|" + "---|" * (TABLE1_HEADER.count("|") - 1)]
    lines += table1_lines(cells)
    return "\n".join(lines) + "\n"


def run_table1(executor, *, out: Path, seeds: int, config_dir: str | Path = "configs", robots: int = 5,
               cases: Sequence[str] = CASES, variants: Sequence[str] = VARIANTS, overrides: Sequence[str] = (),
               progress: bool = True, plots: bool = True, command: str = "", sensitivity: bool = True,
               row_names: Sequence[str] | None = None, commit: str | None = None, date: str | None = None
               ) -> list[Cell]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table_rows = table1_rows(variants, sensitivity, row_names)
    specs = table1_specs(config_dir, seeds, robots=robots, cases=cases, overrides=overrides, rows=table_rows)
    rows = run_sweep(specs, executor, description="table1", progress=progress)
    write_csv(rows, out / "results.csv")
    cells = table1_cells(rows, [r.name for r in table_rows])
    (out / "table1.md").write_text(table1_markdown(cells, seeds=seeds, command=command))
    write_results_json(out / "table1.json", "table1", cells, rows, seeds=seeds, command=command, commit=commit,
                       date=date)
    if plots:
        from . import plots as plotting

        paper_rows = [r for r in rows if r["row"] == r["variant"]]  # the plots show the paper's variants
        plotting.tau_by_variant(paper_rows, out / "tau_by_variant.png", paper=PAPER_TABLE1, labels=VARIANT_LABELS)
        for case in cases:
            examples = [r for r in paper_rows if r["label"] == case and r["seed"] == min(s.seed for s in specs)]
            if examples:
                plotting.trajectories(str(Path(config_dir) / f"{case}.toml"), overrides, examples,
                                      out / f"trajectories_{case}.png", labels=VARIANT_LABELS)
    return cells


# --- Experiment 2: scalability -----------------------------------------------------------------

def scaling_specs(config_path: str | Path, sizes: Sequence[int], seeds: int, *, variant: str = "bayes-swarm",
                  overrides: Sequence[str] = (), mapping_robots: int | None = 10, first_seed: int = 0,
                  optimizers: Sequence[str] = ("algorithm1",), seeds_at: dict[int, int] | None = None
                  ) -> list[MissionSpec]:
    """Every (optimizer, size, seed); ``seeds_at`` gives some sizes fewer (or more) seeds than ``seeds``."""
    seeds_at = seeds_at or {}
    return [MissionSpec(str(config_path), variant, seed, n, (*overrides, f"planner.optimizer={optimizer}"),
                        mapping_robots=mapping_robots, label=Path(config_path).stem, keep_paths=False, row=optimizer)
            for optimizer in optimizers for n in sizes
            for seed in range(first_seed, first_seed + seeds_at.get(n, seeds))]


def scaling_cells(rows: Sequence[dict]) -> list[Cell]:
    cells = [summarize(members, case, variant, robots, row=name)
             for (case, name, variant, robots), members in group(_with_row(rows), "label", "row", "variant",
                                                                  "robots").items()]
    return sorted(cells, key=lambda c: (c.row, c.robots))


SCALING_HEADER = ("| optimizer | robots | missions | distinct τ | success | τ median [IQR] | δ median [IQR] "
                  "| planning ms median / p95 | max samples | wall s (median) |")


def scaling_lines(cells: Sequence[Cell]) -> list[str]:
    return [f"| {c.optimizer} | {c.robots} | {c.missions} | {c.distinct_tau} | "
            f"{_num(c.success * 100 if c.success is not None else None, 0)} % | "
            f"{_num(c.tau_median, 2)}{_iqr(c.tau_iqr, 2)} | {_num(c.delta_median)}{_iqr(c.delta_iqr)} | "
            f"{_num(c.planning_ms_median, 1)} / {_num(c.planning_ms_p95, 1)} | {c.max_samples} | {_num(c.wall_s_median, 1)} |"
            for c in cells]


def scaling_markdown(cells: Sequence[Cell], *, seeds: int, command: str = "") -> str:
    lines = ["# Scalability (Experiment 2), measured", "",
             f"{seeds} seed(s) per size unless the command says otherwise. τ over successful missions; δ: swarm "
             "mean over up to 10 robots' models (evenly spread indices); planning time per model-based decision.", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += [SCALING_HEADER, "|" + "---|" * (SCALING_HEADER.count("|") - 1)]
    lines += scaling_lines(cells)
    return "\n".join(lines) + "\n"


def run_scaling(executor, *, out: Path, sizes: Sequence[int], seeds: int, config_path: str | Path = "configs/case2.toml",
                overrides: Sequence[str] = (), mapping_robots: int | None = 10, progress: bool = True,
                plots: bool = True, command: str = "", optimizers: Sequence[str] = ("algorithm1",),
                seeds_at: dict[int, int] | None = None, commit: str | None = None, date: str | None = None) -> list[Cell]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs = scaling_specs(config_path, sizes, seeds, overrides=overrides, mapping_robots=mapping_robots,
                          optimizers=optimizers, seeds_at=seeds_at)
    rows = run_sweep(specs, executor, description="scaling", progress=progress)
    write_csv(rows, out / "scaling.csv")
    cells = scaling_cells(rows)
    (out / "scaling.md").write_text(scaling_markdown(cells, seeds=seeds, command=command))
    write_results_json(out / "scaling.json", "scaling", cells, rows, seeds={"default": seeds, **(seeds_at or {})},
                       command=command, commit=commit, date=date)
    if plots:
        from . import plots as plotting

        for optimizer in optimizers:
            plotting.scaling([c for c in cells if c.row == optimizer], out / f"scaling_{optimizer}.png")
    return cells


# --- headlines: the sentences docs/experiments.md quotes (tests/test_docs.py keeps them true) ----

def headline_lines(cells: Sequence[Cell]) -> list[str]:
    """One line per Table 1 cell with a success: found rate, median τ, distinct τ, the paper's τ."""
    lines = []
    for c in cells:
        if c.variant == "exhaustive" or c.success is None:
            continue
        found = round(c.success * c.missions)
        paper = PAPER_TABLE1.get((c.case, c.variant), (None, None))[0]
        lines.append(f"- Case {c.case[-1]}, {_row_label(c)} ({c.optimizer}): found {found}/{c.missions}, "
                     f"median τ {_num(c.tau_median, 3)}, {c.distinct_tau} distinct τ"
                     + (f"; paper {paper:.2f}" if paper is not None else ""))
    return lines
