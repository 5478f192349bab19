"""What the README and docs/cli.md promise a new user, held to what the runs showed.

- One full-stack run is not repeatable (the same seed gave τ 0.154, 0.304, 0.058, 0.181 in four
  runs: the first decisions flip on centimetres); only medians over seeds agree. No doc may say a
  run's result does not depend on the machine.
- The fast simulator and the full stack fly the same configuration, not the same mission: they
  agree as distributions over seeds.
- configs/case1.toml's wall-time comment is the measured figure the README gives.
- sitl-stub's --vehicles row says what its parser does.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", ROOT / "docs" / "cli.md"]

NOT_REPEATABLE = [
    r"does not depend on how fast or busy",
    r"does not depend on X or on the host",
    r"keeps τ independent of the load",
    r"result does not depend on",
]


def flat(path: Path) -> str:
    return re.sub(r"\s+", " ", path.read_text())


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_no_doc_says_one_runs_result_is_independent_of_the_machine(doc):
    text = flat(doc)
    for claim in NOT_REPEATABLE:
        assert not re.search(claim, text), f"{doc.name}: {claim!r}"
    assert "not repeatable" in text  # and each says so where it speaks of lockstep


def test_the_readme_does_not_call_the_two_simulators_one_mission():
    text = flat(ROOT / "README.md")
    assert "the same mission, fast simulator" not in text
    assert "the same configuration, not the same mission" in text
    assert "distributions over seeds, not seed by seed" in text


def test_case1_wall_time_comment_is_the_readmes_measured_range():
    comment = next(line for line in (ROOT / "configs" / "case1.toml").read_text().splitlines()
                   if line.startswith("speedup"))
    assert "~25 s" not in comment
    wall = re.search(r"(\d+)[–-](\d+) s wall", comment)
    assert wall, comment
    assert f"{wall[1]}–{wall[2]} s" in flat(ROOT / "README.md")  # one range, told the same in both


def test_sitl_stub_vehicles_row_says_what_its_parser_does():
    from sitl_stub.cli import MAX_VEHICLES, build_parser

    row = next(line for line in (ROOT / "docs" / "cli.md").read_text().splitlines()
               if line.startswith("| `--vehicles, -n N`") and "vehicles, 1.." in line)
    assert f"1..{MAX_VEHICLES} (anything else is refused, exit 2)" in row
    parser = build_parser()
    for n in (1, MAX_VEHICLES):
        assert parser.parse_args(["-n", str(n)]).vehicles == n
    for n in (0, MAX_VEHICLES + 1):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(["-n", str(n)])
        assert exc.value.code == 2
