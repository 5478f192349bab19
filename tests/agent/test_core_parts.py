"""The agent core's parts declare what they read, write and call (``READS``, ``WRITES``, ``CALLS``
on each rule class of agent/core_*.py), and the code keeps to it: every constructor argument is
declared once, and no method assigns to, deletes from or augments a piece it only reads — through
``self.piece`` or a local bound to it. (Mutating calls such as ``set.add`` are not seen by this
check; the docstrings name them.)"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

from swarm_mission.agent import core as ac
from swarm_mission.agent.core_sequence import SequenceRules
from swarm_mission.agent.core_sharing import SharingRules
from swarm_mission.agent.core_startup import StartUpRules
from swarm_mission.agent.core_transit import TargetSender, TransitRules
from swarm_mission.config import load_config
from test_agent_core import CASE1

PARTS = [StartUpRules, TargetSender, TransitRules, SharingRules, SequenceRules]


def _root(node) -> ast.AST:
    while isinstance(node, (ast.Attribute, ast.Subscript)):
        node = node.value
    return node


def _piece(node, aliases: dict[str, str]) -> str | None:
    """The state piece an assignment target belongs to: ``self.piece...`` or ``alias...``."""
    chain = node
    while isinstance(chain, (ast.Attribute, ast.Subscript)):
        inner = chain.value
        if isinstance(inner, ast.Name) and inner.id == "self" and isinstance(chain, ast.Attribute):
            return chain.attr if chain is not node else None  # ``self.x = ...`` itself: the part's own field
        chain = inner
    if isinstance(chain, ast.Name) and chain.id in aliases and chain is not node:
        return aliases[chain.id]
    return None


def _writes(cls) -> dict[str, set[str]]:
    """piece -> the methods that write to it."""
    tree = ast.parse(Path(inspect.getsourcefile(cls)).read_text())
    klass = next(n for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and n.name == cls.__name__)
    found: dict[str, set[str]] = {}
    for fn in (n for n in klass.body if isinstance(n, ast.FunctionDef) and n.name != "__init__"):
        aliases: dict[str, str] = {}
        for node in ast.walk(fn):  # locals bound to a piece: ``q = self.seq``, ``t = self.seq.turn``
            if isinstance(node, ast.Assign):
                for target in node.targets:
                    names = target.elts if isinstance(target, ast.Tuple) else [target]
                    values = node.value.elts if isinstance(node.value, ast.Tuple) else [node.value] * len(names)
                    for name, value in zip(names, values):
                        root = _root(value)
                        if isinstance(name, ast.Name) and isinstance(value, ast.Attribute) and \
                                isinstance(root, ast.Name) and root.id == "self":
                            first = value
                            while isinstance(first.value, ast.Attribute):
                                first = first.value
                            aliases[name.id] = first.attr
        for node in ast.walk(fn):
            targets = []
            if isinstance(node, ast.Assign):
                for t in node.targets:
                    targets.extend(t.elts if isinstance(t, ast.Tuple) else [t])
            elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
                targets.append(node.target)
            elif isinstance(node, ast.Delete):
                targets.extend(node.targets)
            for t in targets:
                piece = _piece(t, aliases)
                if piece is not None:
                    found.setdefault(piece, set()).add(fn.name)
    return found


@pytest.mark.parametrize("cls", PARTS, ids=lambda c: c.__name__)
def test_each_argument_is_declared_once(cls):
    declared = [*cls.READS, *cls.WRITES, *cls.CALLS]
    assert len(declared) == len(set(declared))
    params = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
    assert sorted(declared) == sorted(params)


@pytest.mark.parametrize("cls", PARTS, ids=lambda c: c.__name__)
def test_a_part_writes_only_what_it_declares(cls):
    own = {"counts"} if cls is SequenceRules else set()  # a field the part makes itself
    undeclared = {piece: methods for piece, methods in _writes(cls).items()
                  if piece not in set(cls.WRITES) | own}
    assert undeclared == {}


def test_the_check_sees_a_write_through_an_alias():
    class Bad:
        READS, WRITES, CALLS = ("mission",), (), ()

        def rule(self):
            m = self.mission
            m.finished = True

    source = inspect.getsource(Bad)
    tree = ast.parse(source.replace("\n    ", "\n").lstrip())
    fn = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef))
    alias = {"m": "mission"}
    assign = next(n for n in ast.walk(fn) if isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Attribute))
    assert _piece(assign.targets[0], alias) == "mission"


def test_the_core_hands_each_part_its_pieces():
    core = ac.AgentCore(load_config(CASE1), 1)
    assert core.startup.autopilot is core.autopilot and core.sharing.barrier is core.startup.barrier
    assert core.transit.aim is core.targets.aim is core.aim and core.sequence.seq is core.seq
    assert all(part.fx is core.fx for part in (core.startup, core.targets, core.transit, core.sharing, core.sequence))
