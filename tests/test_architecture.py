"""Layering rules of docs/architecture.md, enforced by reading every module's imports."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "swarm_mission"

# Pure cores: no sockets, threads, asyncio, clocks, files, Rerun, pymavlink connections.
PURE_FORBIDDEN = {"socket", "asyncio", "threading", "time", "rerun", "pymavlink", "selectors",
                  "subprocess", "multiprocessing", "sitl_stub", "swarm_mission.sim", "swarm_mission.gcs",
                  "swarm_mission.observe", "swarm_mission.agent.shell"}
PURE_PATHS = ["planning", "estimation", "geo.py", "types.py", "mission", "agent/state_machine.py", "agent/core.py",
              "agent/core_events.py", "agent/core_startup.py", "agent/core_transit.py", "agent/core_sharing.py", "agent/core_sequence.py",
              "agent/arming.py", "agent/speed.py"]
# The tunnel codec uses pymavlink's generated classes at most as a codec, never a connection.
CODEC_FORBIDDEN = PURE_FORBIDDEN - {"pymavlink"} | {"pymavlink.mavutil"}
# Only sim/ and gcs/ may know ground truth.
GROUND_TRUTH_FREE = ["planning", "estimation", "protocol", "agent", "observe", "geo.py", "types.py", "config"]


def modules_under(rel: str) -> list[Path]:
    path = PKG / rel
    if path.is_file():
        return [path]
    return sorted(path.rglob("*.py")) if path.exists() else []


def imported_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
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
    """The ArduPilot backend's payload sensor (sitl_stub/payload.py: reports in, readings out) and
    the world it reads (sitl_stub/world.py): no I/O, and within sitl_stub only pure modules."""
    paths = [ROOT / "sitl_stub" / "payload.py", ROOT / "sitl_stub" / "world.py"]
    assert violations(paths, PURE_FORBIDDEN - {"sitl_stub"}) == []
    assert "from .server" not in paths[0].read_text() and "from .relay" not in paths[0].read_text()


@pytest.mark.parametrize("rel", GROUND_TRUTH_FREE)
def test_only_simulators_know_ground_truth(rel):
    assert violations(modules_under(rel), {"sitl_stub"}) == []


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


def test_sitl_stub_uses_the_mission_core_for_detection_and_noise():
    stub = ROOT / "sitl_stub"
    names = set().union(*(imported_names(p) for p in sorted(stub.glob("*.py"))))
    assert "swarm_mission.mission.detection" in names and "swarm_mission.mission.sensing" in names
