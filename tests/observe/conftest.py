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
