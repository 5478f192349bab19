"""docs/config.md documents every key of every config section (the docs stay true to the code)."""

import dataclasses
import re
from pathlib import Path

import pytest

from swarm_mission.config.schema import (FaultSpec, GeoSection, MissionConfig, MissionSection, Peak, PlannerSection,
                                         RadioSection, WorldConfig)

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "config.md").read_text()
NESTED = {"world.peaks": Peak}


def section_text(name: str) -> str:
    """The part of config.md under the heading that names ``[name]`` or ``[[name]]``."""
    match = re.search(r"^## `\[{1,2}" + re.escape(name) + r"\]{1,2}`.*?(?=^## |\Z)", DOC, re.S | re.M)
    assert match, f"docs/config.md has no section for [{name}]"
    return match.group(0)


SECTIONS = [(f.name, f.type) for f in dataclasses.fields(MissionConfig) if f.name not in ("name", "source_path")]


@pytest.mark.parametrize("name", [n for n, _ in SECTIONS])
def test_every_key_is_documented_in_its_section(name):
    hints = {f.name: f for f in dataclasses.fields(MissionConfig)}
    cls = {"world": WorldConfig, "mission": MissionSection, "planner": PlannerSection, "radio": RadioSection,
           "geo": GeoSection, "faults": FaultSpec}.get(name)
    if cls is None:
        cls = hints[name].default_factory().__class__
    text = section_text(name)
    missing = [f.name for f in dataclasses.fields(cls) if f"`{f.name}`" not in text]
    assert missing == [], f"[{name}] keys missing from docs/config.md: {missing}"


def test_peak_keys_are_documented():
    text = section_text("world")
    assert all(f"`{f.name}`" in text for f in dataclasses.fields(Peak))


def test_performance_tables_come_from_the_committed_results():
    """docs/performance.md's consistency rows are what ``bench consistency --markdown`` prints for the
    committed results files: the figures cannot drift from the measurements they quote."""
    import json

    from swarm_mission.bench.consistency_bench import distribution_rows, markdown_rows

    text = (ROOT / "docs" / "performance.md").read_text()
    results = sorted((ROOT / "docs" / "results").rglob("consistency-*.json"))  # history/ too
    assert results
    for path in results:
        report = json.loads(path.read_text())
        for row in markdown_rows(report) + distribution_rows(report):
            assert row in text, f"{path.name}: {row}"


EXPERIMENTS = ("table1.json", "scaling.json", "table1-robust.json", "table1-case2-40-seeds.json")


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_experiment_tables_and_headlines_come_from_the_committed_results(name):
    """docs/experiments.md's Table 1, scaling table and headline figures are what the committed results
    file (docs/results/) gives, with its command and commit: the docs cannot go stale silently."""
    import json

    from swarm_mission.sim.experiments import cell_from_dict, headline_lines, scaling_lines, table1_lines

    text = (ROOT / "docs" / "experiments.md").read_text()
    record = json.loads((ROOT / "docs" / "results" / name).read_text())
    cells = [cell_from_dict(c) for c in record["cells"]]
    assert cells
    lines = table1_lines(cells) + headline_lines(cells) if record["experiment"] == "table1" else scaling_lines(cells)
    for line in lines:
        assert line in text, f"{name}: {line}"
    assert f"`{record['command']}`" in text and str(record["commit"]) in text and record["date"] in text
    # the cells are the missions' summary: recount the found rate from the per-mission rows
    for cell in cells:
        members = [m for m in record["missions"] if m["label"] == cell.case and m["row"] == cell.row
                   and m["robots"] == cell.robots]
        assert len(members) == cell.missions
        assert sum(bool(m["found"]) for m in members) == round((cell.success or 0) * cell.missions)


KERNEL_RECORDS = ("table1-robust.json", "table1-kernel-sandybridge.json", "table1-kernel-nehalem.json",
                  "table1-kernel-prescott.json")


def test_openblas_kernel_table_comes_from_the_committed_results():
    """docs/experiments.md's table of Table 1's two Bayes-Swarm rows under forced OpenBLAS kernels quotes
    each record's medians, with its command and commit."""
    import json

    text = (ROOT / "docs" / "experiments.md").read_text()
    for name in KERNEL_RECORDS:
        record = json.loads((ROOT / "docs" / "results" / name).read_text())
        median = {(c["case"], c["row"]): c["tau_median"] for c in record["cells"]}
        line = (f"| `{name}` | {median['case1', 'bayes-swarm']:.3f} / {median['case2', 'bayes-swarm']:.3f} | "
                f"{median['case1', 'bayes-swarm/robust']:.3f} / {median['case2', 'bayes-swarm/robust']:.3f} |")
        assert line in text, f"{name}: {line}"
        assert f"`{record['command']}`" in text and record["commit"] in text


def stall_escape_line(row: dict) -> str:
    """One row of docs/algorithm.md's stall-escape table, from docs/results/stall-escape.json."""
    def tau(value):
        return "–" if value is None else f"{value:.3f}"

    seeds = row["per_seed"]
    return (f"| {row['case']} | {row['robots']} | {row['optimizer']} | {row['t_max']:g} | {row['found']}/{len(seeds)} | "
            f"{tau(row['tau_median'])} | {', '.join(tau(s['tau'] if s['found'] else None) for s in seeds)} | "
            f"{', '.join(str(s['decisions']) for s in seeds)} | {', '.join(str(s['escapes']) for s in seeds)} |")


def test_stall_escape_table_comes_from_the_committed_results():
    """docs/algorithm.md's measurement of planner.optimizer = "algorithm1-escape" is the committed record,
    with every command that produced it; the record's medians are its per-seed figures'."""
    import json
    import statistics

    text = (ROOT / "docs" / "algorithm.md").read_text()
    record = json.loads((ROOT / "docs" / "results" / "stall-escape.json").read_text())
    assert {r["optimizer"] for r in record["rows"]} == {"algorithm1", "algorithm1-escape", "global"}
    for row in record["rows"]:
        assert stall_escape_line(row) in text, row["optimizer"]
        assert f"`{row['command']}`" in text
        taus = [s["tau"] for s in row["per_seed"] if s["found"]]
        assert row["tau_median"] == (statistics.median(taus) if taus else None)
        assert row["found"] == len(taus) and [s["seed"] for s in row["per_seed"]] == row["seeds"]
    assert record["commit"] in text and record["date"] in text


def test_tie_order_table_comes_from_the_committed_results():
    """docs/algorithm.md's choice 11 (simultaneous arrivals) quotes docs/results/tie-order.json row by row."""
    import json

    text = (ROOT / "docs" / "algorithm.md").read_text()
    record = json.loads((ROOT / "docs" / "results" / "tie-order.json").read_text())
    assert record["rows"] and record["commit"] in text

    def fmt(tau):
        return "–" if tau is None else f"{tau:.3f}"

    for r in record["rows"]:
        line = (f"| {r['case']} | {r['robots']} | {r['optimizer']} | {r['radio_latency_s']:g} | "
                f"{'yes' if r['sequence'] else 'no'} | {r['found']} | "
                + ", ".join(fmt(x["tau"]) for x in r["runs"]) + f" | **{fmt(r['tau_median'])}** | "
                + ", ".join(str(x["decisions"]) for x in r["runs"]) + " |")
        assert line in text, line
        assert "radio.latency_s" in r["command"] and r["command"].startswith("swarm-mission fastsim")
        assert f"agent.decide_in_sequence={str(r['sequence']).lower()}" in r["command"]


def test_sequence_lossy_table_comes_from_the_committed_results():
    """docs/algorithm.md's choice 11 quotes docs/results/sequence-lossy.json row by row."""
    import json

    text = (ROOT / "docs" / "algorithm.md").read_text()
    record = json.loads((ROOT / "docs" / "results" / "sequence-lossy.json").read_text())
    assert record["rows"] and record["commit"] in text

    def fmt(tau):
        return "–" if tau is None else f"{tau:.3f}"

    for r in record["rows"]:
        line = (f"| {r['case']} | {r['robots']} | `{r['radio']}` | {'yes' if r['sequence'] else 'no'} | {r['found']} | "
                + ", ".join(fmt(x["tau"]) for x in r["runs"]) + f" | **{fmt(r['tau_median'])}** | "
                + ", ".join(str(x["decisions"]) for x in r["runs"]) + " |")
        assert line in text, line
        assert f"agent.decide_in_sequence={str(r['sequence']).lower()}" in r["command"]
        assert all(f"--set {kv}" in r["command"] for kv in r["radio"].split())



@pytest.mark.parametrize("doc", ["algorithm.md", "experiments.md", "performance.md"])
def test_world_suite_table_comes_from_the_committed_results(doc):
    """The world suite's table (docs/results/worlds.json) is quoted line by line, with its command and
    commit; the record's summary is recounted from its missions."""
    import json

    from swarm_mission.sim.world_suite import markdown_rows, summarize

    text = (ROOT / "docs" / doc).read_text()
    record = json.loads((ROOT / "docs" / "results" / "worlds.json").read_text())
    for line in markdown_rows(record):
        assert line in text, f"{doc}: {line}"
    assert f"`{record['command']}`" in text and record["commit"] in text
    suite = record["suite"]
    assert record["summary"] == summarize(record["missions"], suite["optimizers"], suite["robots"])


# ---------------------------------------------------------------- docs name features, and their records
RESULTS = ROOT / "docs" / "results"
RESULTS_INDEX = RESULTS / "README.md"
# An index line: "- `NAME` — what; command; commit; cited by", NAME relative to docs/results/.
INDEX_LINE = re.compile(r"^- `([^`]+)`", re.M)


def citing_texts() -> str:
    """Every doc but the index (docs/**/*.md, README.md), the package's and the tests' sources."""
    paths = [ROOT / "README.md", *(ROOT / "docs").rglob("*.md"), *(ROOT / "swarm_mission").rglob("*.py"),
             *(ROOT / "tests").rglob("*.py")]
    return "\n".join(p.read_text(errors="replace") for p in paths if p != RESULTS_INDEX and p != Path(__file__))


def test_every_results_file_is_cited_or_indexed_and_every_index_line_names_a_file():
    indexed = INDEX_LINE.findall(RESULTS_INDEX.read_text())
    files = sorted(str(p.relative_to(RESULTS)) for p in RESULTS.rglob("*") if p.is_file() and p != RESULTS_INDEX)
    text = citing_texts()
    unaccounted = [f for f in files if f not in indexed and f not in text]
    assert unaccounted == [], (f"results files no doc cites and docs/results/README.md does not name: {unaccounted}; "
                               "add a line '- `NAME` — what; command; commit; cited by' there")
    missing = [n for n in indexed if not (RESULTS / n).is_file()]
    assert missing == [], f"docs/results/README.md names files that are not there: {missing}"


ISSUE_NUMBER = re.compile(r"\bissues? ?#?\d+", re.I)


def test_docs_and_docstrings_name_features_not_issue_numbers():
    """A reader of the project has no issue tracker: docs, docstrings and comments say what the
    feature is ("the firmware-like start-up"), not which issue asked for it ("issue 14")."""
    paths = [ROOT / "README.md", *(ROOT / "docs").rglob("*"), *(ROOT / "swarm_mission").rglob("*.py"),
             *(ROOT / "sitl_stub").rglob("*.py")]
    hits = [f"{p.relative_to(ROOT)}:{i}: {line.strip()[:100]}"
            for p in paths if p.is_file() and p.suffix in (".md", ".py", ".json", ".toml", ".txt", "")
            for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1) if ISSUE_NUMBER.search(line)]
    assert hits == [], "\n".join(hits)


def test_the_issue_number_pattern_catches_its_forms():
    for text in ("issue 14's firmware rules", "(Issue 10)", "issues 6 and 14", "issue #3", "issue14"):
        assert ISSUE_NUMBER.search(text), text
    assert not ISSUE_NUMBER.search("before_issue14") and not ISSUE_NUMBER.search("the issue: 14 m")
