"""The journal: records replay as written; a torn last line is tolerated and cut before appending."""

from __future__ import annotations

import json
import math

from swarm_mission.agent.journal import Journal, journal_path, replay
from swarm_mission.types import Observation, PeerPlan


def write_some(path):
    j = Journal(path)
    j.append("start", ms=12_345)
    own = [Observation(0.1 * i, 0.2, 0.5 + i, float(i), vehicle=2, seq=i) for i in range(4)]
    for o in own:
        assert j.observation(o)
    peer = Observation(1.0, 1.5, 0.25, 3.5, vehicle=3, seq=7)
    j.observation(peer)
    j.peer_plan(PeerPlan(3, (1.0, 1.5), (1.4, 1.9), 3.5), received=3.7)
    j.append("plan", n=0, wp=[0.4, 0.4], ls=[0.0, 0.0], t=0.0, batch=0)
    j.append("sent", batch=0, seq=1)
    j.append("plan", n=1, wp=[0.8, 0.6], ls=[0.4, 0.4], t=5.2, batch=1)
    j.sync()
    j.close()
    return own, peer


def test_write_and_replay(tmp_path):
    path = journal_path(tmp_path / "run", 2)
    own, peer = write_some(path)
    state = replay(path)
    assert state.mission_start_ms == 12_345
    assert state.observations == own + [peer]
    assert state.peer_plans[3] == (PeerPlan(3, (1.0, 1.5), (1.4, 1.9), 3.5), 3.7)
    assert state.decisions == 2 and state.last_waypoint == (0.8, 0.6) and state.last_batch == 1
    assert state.sent_through_seq == 1
    assert state.ending is None and state.end is None
    assert (state.records, state.torn) == (10, 0)


def test_missing_journal_is_empty(tmp_path):
    state = replay(tmp_path / "nothing.jsonl")
    assert state.empty and state.observations == [] and state.mission_start_ms is None


def test_torn_last_line_is_skipped_and_cut_before_appending(tmp_path):
    path = journal_path(tmp_path, 2)
    own, peer = write_some(path)
    with path.open("ab") as handle:  # the process died in the middle of a write
        handle.write(b'{"k":"obs","x":0.5,"y":0.')
    state = replay(path)
    assert state.torn == 1 and state.observations == own + [peer]
    j = Journal(path)  # a restarted agent appends after the last whole line
    j.observation(Observation(0.9, 0.9, 1.0, 9.0, vehicle=2, seq=4))
    j.close()
    lines = path.read_bytes().split(b"\n")
    assert lines[-1] == b"" and all(json.loads(line) for line in lines[:-1])
    state = replay(path)
    assert state.torn == 0 and len(state.observations) == 6 and state.observations[-1].seq == 4


def test_damaged_lines_in_the_middle_are_skipped(tmp_path):
    path = journal_path(tmp_path, 1)
    path.write_bytes(b'{"k":"start","ms":5}\nnot json\n{"k":"obs","x":1}\n{"k":"weird"}\n'
                     b'{"k":"obs","x":0.1,"y":0.2,"v":0.3,"t":1.0,"veh":1,"seq":0}\n')
    state = replay(path)
    assert state.mission_start_ms == 5 and len(state.observations) == 1 and state.torn == 3


def test_non_finite_records_are_refused_not_written(tmp_path):
    path = journal_path(tmp_path, 1)
    j = Journal(path)
    assert not j.observation(Observation(math.nan, 0.0, 1.0, 1.0, 1, 0))
    assert not j.append("plan", n=0, wp=[math.inf, 0.0], ls=[0.0, 0.0], t=0.0, batch=0)
    assert j.append("start", ms=1)
    j.close()
    assert (j.errors, j.written) == (2, 1)
    assert replay(path).records == 1


def test_ending_and_end_records(tmp_path):
    path = journal_path(tmp_path, 1)
    j = Journal(path)
    j.append("ending", reason="vehicle 2 found the source", by=2, pos=[1.9, 2.3])
    j.append("end", success=True, reason="vehicle 2 found the source", phase="done")
    j.close()
    state = replay(path)
    assert state.ending["by"] == 2 and state.end["phase"] == "done"
