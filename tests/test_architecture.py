"""Layering rules of docs/architecture.md, enforced by reading every module's imports."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "swarm_mission"
STUB = ROOT / "sitl_stub"

# Pure cores: no sockets, threads, asyncio, clocks, files, Rerun, pymavlink connections.
PURE_FORBIDDEN = {"socket", "asyncio", "threading", "time", "rerun", "pymavlink", "selectors",
                  "subprocess", "multiprocessing", "sitl_stub", "swarm_mission.sim", "swarm_mission.gcs",
                  "swarm_mission.observe", "swarm_mission.agent.shell"}
PURE_PATHS = ["planning", "estimation", "geo.py", "types.py", "mission", "world", "agent/state_machine.py", "agent/core.py",
              "agent/core_events.py", "agent/core_startup.py", "agent/core_transit.py", "agent/core_sharing.py", "agent/core_sequence.py",
              "agent/core_state.py", "agent/handoff.py", "agent/arming.py", "agent/speed.py"]
# The tunnel codec uses pymavlink's generated classes at most as a codec, never a connection.
CODEC_FORBIDDEN = PURE_FORBIDDEN - {"pymavlink"} | {"pymavlink.mavutil"}
# The scenario's ground truth (swarm_mission/world/: field, source, detector's and sensor's truth,
# starts) and the vehicle simulator (sitl_stub/): the agent side never imports either.
GROUND_TRUTH = {"swarm_mission.world", "sitl_stub"}
AGENT_SIDE = ["agent", "planning", "estimation", "protocol", "mission", "observe", "geo.py", "types.py", "config"]
# The ground station imports the truth only where it scores a run against it (δ in summary.json),
# adds it to the recording, or sends it to a live viewer.
GCS_TRUTH_USERS = {"gcs/run_summary.py", "gcs/recording.py", "gcs/orchestrator.py"}


def modules_under(rel: str) -> list[Path]:
    path = PKG / rel
    if path.is_file():
        return [path]
    return sorted(path.rglob("*.py")) if path.exists() else []


def module_name(path: Path) -> str:
    """``swarm_mission/world/field.py`` -> ``swarm_mission.world.field`` (a package: its __init__'s)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _absolute(path: Path, node: ast.ImportFrom) -> str:
    """The module an ``ImportFrom`` names, relative imports resolved against ``path``'s package."""
    if node.level == 0:
        return node.module or ""
    package = module_name(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    package = package[:len(package) - (node.level - 1)]
    return ".".join(package + ([node.module] if node.module else []))


def imported_names(path: Path) -> set[str]:
    """Every name ``path`` imports, anywhere in the file (module level or inside a function), as an
    absolute dotted name: ``from x import y`` gives both ``x`` and ``x.y``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            module = _absolute(path, node)
            if module:
                names.add(module)
                names.update(f"{module}.{alias.name}" for alias in node.names)
    return names


def violations(paths: list[Path], forbidden: set[str]) -> list[str]:
    found = []
    for path in paths:
        for name in imported_names(path):
            for bad in forbidden:
                if name == bad or name.startswith(bad + "."):
                    found.append(f"{path.relative_to(ROOT)} imports {name}")
    return found


@pytest.mark.parametrize("rel", PURE_PATHS)
def test_pure_cores_do_no_io(rel):
    paths = modules_under(rel)
    if not paths:
        pytest.skip(f"{rel} not present yet")
    assert violations(paths, PURE_FORBIDDEN) == []


def test_every_part_of_the_agent_core_is_pure():
    """The agent core's parts (agent/core*.py) and the firmware hand-offs are listed pure; the
    parts take their state in their constructors, so none imports the facade (agent/core.py)."""
    listed = {p for rel in PURE_PATHS for p in modules_under(rel)}
    parts = sorted((PKG / "agent").glob("core_*.py"))
    assert [p.name for p in [*parts, PKG / "agent" / "handoff.py"] if p not in listed] == []
    assert violations(parts, {"swarm_mission.agent.core"}) == []


def test_agent_shell_is_thin():
    assert len((PKG / "agent" / "shell.py").read_text().splitlines()) <= 400


def test_planning_core_exists_and_is_pure():
    paths = modules_under("planning")
    assert any(p.name == "planner.py" for p in paths)
    assert violations(paths, PURE_FORBIDDEN) == []


def test_tunnel_codec_is_sans_io():
    paths = modules_under("protocol")
    if not paths:
        pytest.skip("protocol not present yet")
    assert violations(paths, CODEC_FORBIDDEN) == []


def test_payload_sensor_core_is_pure():
    """The ArduPilot backend's payload sensor (sitl_stub/payload.py: reports in, readings out): no
    I/O, and within sitl_stub only pure modules."""
    paths = [STUB / "payload.py"]
    assert violations(paths, PURE_FORBIDDEN - {"sitl_stub"}) == []
    assert "from .server" not in paths[0].read_text() and "from .relay" not in paths[0].read_text()


@pytest.mark.parametrize("rel", AGENT_SIDE)
def test_the_agent_side_never_knows_ground_truth(rel):
    assert modules_under(rel), f"{rel} is missing"
    assert violations(modules_under(rel), GROUND_TRUTH) == []


def test_the_ground_station_knows_ground_truth_only_where_it_scores_a_run():
    users = {str(p.relative_to(PKG)) for p in modules_under("gcs") if violations([p], {"swarm_mission.world"})}
    assert users <= GCS_TRUTH_USERS, f"new importers of the truth: {sorted(users - GCS_TRUTH_USERS)}"


def test_ground_truth_lives_in_its_own_room():
    """The truth is swarm_mission/world/, built on the config and the mission core's legs only."""
    paths = modules_under("world")
    assert {p.name for p in paths} >= {"field.py", "detection.py", "sensing.py", "starts.py"}
    assert not (STUB / "world.py").exists()
    agent_side = {"swarm_mission.agent", "swarm_mission.planning", "swarm_mission.estimation", "swarm_mission.protocol"}
    assert violations(paths, PURE_FORBIDDEN | agent_side) == []


@pytest.mark.parametrize("rel", ["sim/engine.py", "gcs/run_summary.py"])
def test_simulator_and_scoring_take_the_truth_from_the_world(rel):
    assert "swarm_mission.world" in imported_names(PKG / rel)


def test_sitl_stub_stands_on_its_own():
    """The vehicle simulator never imports the ground station that talks to it."""
    assert violations(sorted(STUB.rglob("*.py")), {"swarm_mission.gcs"}) == []


# The two ways to fly share the mission core and nothing else: sim/ and agent/ never import each
# other; both import mission/; mission/ imports neither (nor the ground station, nor ground truth).
MISSION_FORBIDDEN = PURE_FORBIDDEN | {"swarm_mission.agent", "os", "io", "pathlib"}


def test_mission_core_imports_neither_way_to_fly():
    paths = modules_under("mission")
    assert paths, "the mission core is missing"
    assert violations(paths, MISSION_FORBIDDEN) == []


@pytest.mark.parametrize("rel, other", [("sim", "swarm_mission.agent"), ("agent", "swarm_mission.sim")])
def test_the_ways_to_fly_do_not_import_each_other(rel, other):
    assert violations(modules_under(rel), {other}) == []


@pytest.mark.parametrize("rel", ["sim/engine.py", "agent"])
def test_both_ways_to_fly_use_the_mission_core(rel):
    names = set().union(*(imported_names(p) for p in modules_under(rel)))
    assert any(n == "swarm_mission.mission" or n.startswith("swarm_mission.mission.") for n in names)


def test_sitl_stub_uses_the_world_for_detection_and_noise():
    names = set().union(*(imported_names(p) for p in sorted(STUB.glob("*.py"))))
    assert "swarm_mission.world.detection" in names and "swarm_mission.world.SignalField" in names
    # the stub's sensor reads through the world's sensor model (SignalField.sample)
    assert "swarm_mission.world.sensing" in imported_names(PKG / "world" / "field.py")


# ---------------------------------------------------------------- no import cycles
# The graph: one node per module of swarm_mission/ and sitl_stub/; an edge for every import of
# another of these modules anywhere in the file — at module level and inside functions alike (a
# function-level import that closes a circle only hides it from the interpreter, not from a
# reader). ``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to
# ``pkg``; importing a submodule does not count as an import of its parent packages (Python runs
# their __init__ first, but a package's own submodules importing each other is no circle).
def _project_modules() -> dict[str, Path]:
    return {module_name(p): p for root in (PKG, STUB) for p in sorted(root.rglob("*.py"))}


def import_graph() -> dict[str, set[str]]:
    modules = _project_modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                edges.update(alias.name for alias in node.names if alias.name in modules)
            elif isinstance(node, ast.ImportFrom):
                module = _absolute(path, node)
                for alias in node.names:
                    target = f"{module}.{alias.name}"
                    if target in modules:
                        edges.add(target)
                    elif module in modules:
                        edges.add(module)
        edges.discard(name)
        graph[name] = edges
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iteratively)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    cycles.append(sorted(component))
    return cycles


def test_the_cycle_finder_finds_cycles():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"f"}, "f": {"e"}, "g": set()}
    assert sorted(import_cycles(graph)) == [["a", "b", "c"], ["e", "f"]]


def test_the_graph_sees_function_level_and_relative_imports():
    graph = import_graph()
    assert "swarm_mission.observe.rrd_merge" in graph["swarm_mission.observe.rerun_observer"]  # inside a method
    assert "sitl_stub.radio" in graph["sitl_stub.server"]  # from .radio import Radio


def test_no_import_cycles():
    cycles = import_cycles(import_graph())
    assert cycles == [], "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)
