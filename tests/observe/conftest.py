"""A small recorded fast-simulator mission (Case 1, 3 robots), shared by the observe tests.

(Fixtures only: test modules never import from ``conftest``; several test folders have one.)
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

ROOT = Path(__file__).resolve().parents[2]
CASE1 = ROOT / "configs" / "case1.toml"
SMALL = ["--set", "mission.robots=3"]


@pytest.fixture(scope="session")
def case1_config():
    from swarm_mission.config import load_config

    return load_config(CASE1, ["mission.robots=3"])


@pytest.fixture(scope="session")
def fastsim_recording(tmp_path_factory):
    """``swarm-mission fastsim configs/case1.toml --set mission.robots=3 --rrd ... --json ...``."""
    from swarm_mission.gcs.cli import main

    folder = tmp_path_factory.mktemp("fastsim")
    rrd, summary = folder / "mission.rrd", folder / "summary.json"
    assert main(["fastsim", str(CASE1), *SMALL, "--mapping", "none", "--rrd", str(rrd), "--json", str(summary)]) == 0
    return SimpleNamespace(folder=folder, rrd=rrd, result=json.loads(summary.read_text()))


@pytest.fixture(scope="session")
def recording(fastsim_recording):
    from swarm_mission.observe.rrd_reader import Recording

    return Recording(fastsim_recording.rrd)


@pytest.fixture(scope="session")
def per_agent(tmp_path_factory, case1_config):
    """One fast-simulator mission recorded as an agent swarm would: one file per vehicle, one
    recording id: (folder, [paths], recording id, result)."""
    from swarm_mission.observe.fanout import FanOutObserver
    from swarm_mission.observe.rerun_observer import RerunObserver, new_recording_id
    from swarm_mission.sim.engine import simulate

    folder = tmp_path_factory.mktemp("agents")
    recording_id = new_recording_id(case1_config.name)
    observers = [RerunObserver(folder / f"agent{v}.rrd", recording_id=recording_id, vehicles=[v], log_truth=False,
                               log_wall_time=False) for v in (1, 2, 3)]
    result = simulate(case1_config, observer=FanOutObserver(*observers), mapping="none")
    return folder, [o.path for o in observers], recording_id, result
