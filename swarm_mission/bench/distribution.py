"""Two ways to fly compared as distributions (``bench consistency --runs``): pure statistics.

A mission whose first decisions turn on 5 cm of sample position (docs/performance.md, "The first
decision") cannot agree with itself seed by seed: the full stack's copter samples about 0.15 m
behind the fast simulator's ideal robot, and from that decision on the two fly different missions.
What can agree is the distribution over seeds: the full stack's found rate and τ over seeds ×
runs, against the fast simulator's over the same seeds with every start moved by the copter's lag
(``sim.sensitivity.moved_homes``, draw 0 the unmoved mission).

The tests: Fisher's exact test on the two found counts, and the Mann–Whitney U test (two-sided) on
the τ of the found missions — neither assumes a shape for τ's distribution, which is skewed and,
for the literal optimizer, bimodal. The acceptance rule: found rates within ``FOUND_POINTS`` (20
points) and the full stack's median τ within ``MEDIAN_SHARE`` (25 %) of the fast simulator's.
"""

from __future__ import annotations

import statistics
from typing import Iterable

FOUND_POINTS = 20.0
MEDIAN_SHARE = 0.25


def quartiles(values: Iterable[float]) -> list[float] | None:
    """[q1, median, q3] (the inclusive method: defined for one value too); None for no values."""
    vals = sorted(values)
    if not vals:
        return None
    if len(vals) == 1:
        return [vals[0]] * 3
    q1, q2, q3 = statistics.quantiles(vals, n=4, method="inclusive")
    return [q1, q2, q3]


def side(missions: list[dict]) -> dict:
    """Found rate and τ quartiles of one way to fly; ``missions`` are {"found", "tau"} dicts."""
    found = [m for m in missions if m.get("found")]
    taus = [float(m["tau"]) for m in found if m.get("tau") is not None]
    q = quartiles(taus)
    return {"missions": len(missions), "found": len(found),
            "found_rate": len(found) / len(missions) if missions else None,
            "tau_quartiles": None if q is None else [round(x, 4) for x in q],
            "tau_median": None if q is None else q[1], "taus": [round(t, 4) for t in taus]}


def compare(full: list[dict], fast: list[dict], found_points: float = FOUND_POINTS,
            median_share: float = MEDIAN_SHARE) -> dict:
    """The full stack's missions against the fast simulator's: both sides, the two tests, and the
    verdict (found rates within ``found_points`` points, median τ within ``median_share``)."""
    from scipy.stats import fisher_exact, mannwhitneyu

    a, b = side(full), side(fast)
    report = {"full_stack": a, "fast": b, "found_points_apart": None, "median_tau_ratio": None,
              "fisher_found_p": None, "mannwhitney_tau_p": None}
    if a["missions"] and b["missions"]:
        report["found_points_apart"] = round(100.0 * (a["found_rate"] - b["found_rate"]), 1)
        table = [[a["found"], a["missions"] - a["found"]], [b["found"], b["missions"] - b["found"]]]
        report["fisher_found_p"] = round(float(fisher_exact(table).pvalue), 4)
    if a["taus"] and b["taus"]:
        report["median_tau_ratio"] = round(a["tau_median"] / b["tau_median"], 4) if b["tau_median"] else None
        report["mannwhitney_tau_p"] = round(float(mannwhitneyu(a["taus"], b["taus"],
                                                                 alternative="two-sided").pvalue), 4)
    found_ok = report["found_points_apart"] is not None and abs(report["found_points_apart"]) <= found_points
    if a["taus"] and b["taus"]:
        median_ok = report["median_tau_ratio"] is not None and abs(report["median_tau_ratio"] - 1) <= median_share
    else:
        median_ok = not a["taus"] and not b["taus"]  # neither found anything: nothing to compare, both agree
    report["within_acceptance"] = bool(found_ok and median_ok)
    report["rule"] = f"found rates within {found_points:g} points, median τ within {100 * median_share:g} %"
    return report


def markdown_row(label: str, report: dict) -> str:
    """One row of docs/performance.md's distribution table (tests/test_docs.py checks it)."""
    a, b = report["full_stack"], report["fast"]

    def q(side_: dict) -> str:
        qs = side_["tau_quartiles"]
        return "—" if qs is None else f"{qs[1]:.3f} [{qs[0]:.3f}, {qs[2]:.3f}]"

    def p(x) -> str:
        return "—" if x is None else f"{x:.2f}"

    ratio = report["median_tau_ratio"]
    return (f"| {label} | {a['found']}/{a['missions']} | {b['found']}/{b['missions']} | {q(a)} | {q(b)} | "
            f"{'—' if ratio is None else f'{ratio:.2f}'} | {p(report['fisher_found_p'])} | "
            f"{p(report['mannwhitney_tau_p'])} | {'yes' if report['within_acceptance'] else 'no'} |")
