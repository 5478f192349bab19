"""docs/cli.md documents every command and option the parsers take (``swarm-mission``, ``sitl-stub``).

Each command's section (``## `swarm-mission X` ``) names every subcommand of X and every option
string (long and short) and every fixed choice the parsers accept for X and its subcommands.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from sitl_stub.cli import build_parser as stub_parser
from swarm_mission.gcs.cli import build_parser

CLI_MD = Path(__file__).resolve().parents[2] / "docs" / "cli.md"


def commands(parser: argparse.ArgumentParser, path: tuple[str, ...]):
    """(command path, its parser) for the parser and every subcommand under it."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from commands(sub, (*path, name))


def sections() -> dict[str, str]:
    """{program or "swarm-mission X": the text of its ## section}; "" is the text before the first."""
    out, name, lines = {}, "", []
    for line in CLI_MD.read_text().splitlines():
        heading = re.match(r"^## `([^`]+)`", line)
        if heading:
            out[name] = "\n".join(lines)
            name, lines = heading.group(1), []
        lines.append(line)
    out[name] = "\n".join(lines)
    return out


def all_commands():
    yield from commands(build_parser(), ("swarm-mission",))
    yield from commands(stub_parser(), ("sitl-stub",))


def section_of(path: tuple[str, ...]) -> str:
    docs = sections()
    key = " ".join(path[:2])
    if key not in docs:
        pytest.fail(f"docs/cli.md has no section '## `{key}`'")
    return docs[key] if len(path) > 1 or path == ("sitl-stub",) else docs[""]


def mentions(text: str, word: str) -> bool:
    return re.search(rf"(?<![\w-]){re.escape(word)}(?![\w-])", text) is not None


CASES = [(path, parser) for path, parser in all_commands()]


@pytest.mark.parametrize("path,parser", CASES, ids=[" ".join(p) for p, _ in CASES])
def test_every_command_option_and_choice_is_in_docs_cli_md(path, parser):
    text = section_of(path) if path not in {("swarm-mission",)} else CLI_MD.read_text()
    if len(path) > 2:  # a subcommand: named in its command's section, e.g. "experiment perturb"
        assert mentions(text, " ".join(path[1:])), f"docs/cli.md: {' '.join(path)} is not documented"
    missing = []
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        missing += [o for o in action.option_strings if not mentions(text, o)]
        if action.choices and not isinstance(action.choices, range):
            missing += [f"{(action.option_strings or [action.dest])[0]} {c}" for c in action.choices
                        if not mentions(text, str(c))]
    assert not missing, f"docs/cli.md, {' '.join(path[:2])}: not documented: {', '.join(missing)}"
