"""``swarm-mission sim``'s lines without a terminal and its final report, on a mission stand-in."""

from __future__ import annotations

from types import SimpleNamespace

from swarm_mission.gcs.commands.sim import _EventLines, _report
from swarm_mission.gcs.groundlink import Fleet
from swarm_mission.gcs.orchestrator import Mission, preflight_phase
from swarm_mission.geo import arena_frame


class StandIn:
    """What _EventLines reads of a Mission: rows, the first detection, notes, the clocks (each
    vehicle's boot clock onto the sim clock: the Mission's own ``sim_of``)."""

    sim_of = Mission.sim_of

    def __init__(self, start_sim_s=None):
        self.start = start_sim_s
        self.rows = []
        self.fleet = SimpleNamespace(first_detection=None)
        self.notes = []
        self.sim_time = 0.0
        self.boot_offsets = {}

    def vehicle_rows(self):
        return self.rows

    def mission_time_at(self, sim_s):
        return None if self.start is None else sim_s - self.start


def row(sysid, state, mode, sim_s, armed=True):
    return {"sysid": sysid, "state": state, "mode": mode, "armed": armed, "sim_s": sim_s}


def test_events_of_one_poll_are_stamped_when_they_happened_and_in_that_order(capsys):
    lines = _EventLines()
    m = StandIn()
    m.rows = [row(1, "preflight", "STABILIZE", 2.0, armed=False)]
    lines(m)
    assert capsys.readouterr().out.strip() == "[sim     2.0 s] vehicle 1: preflight / STABILIZE"  # before the start
    m.start, m.sim_time = 10.0, 60.0
    # the poll sees vehicle 1 returning (at sim 55.3) and the detection that caused it (sim 54.9),
    # stamped on vehicle 4's own boot clock: it booted 2.4 s before the stub's t = 0
    m.rows = [row(1, "returning", "RTL", 55.3)]
    m.boot_offsets = {4: 2.4}
    m.fleet.first_detection = (4, 57.3)
    lines(m)
    out = capsys.readouterr().out.strip().splitlines()
    # after the start each stamp says it is mission time (a bare number would not say which clock)
    assert out == ["[mission    44.9 s] vehicle 4's detector sees the source",
                   "[mission    45.3 s] vehicle 1: returning / RTL armed"]


def test_preflight_phases_say_what_the_vehicle_waits_for():
    """Connected, waiting for the autopilot with the firmware's last reason, armed, taking off; the
    agent is "connected" once the autopilot side heard it (the stub's ap_rx, the relay's to_autopilot)."""
    from pymavlink.dialects.v20 import ardupilotmega as M

    fleet = Fleet(arena_frame(47.0, 8.0, 400.0))
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)

    def sent(packed: bytes):  # a message as the ground link receives it: packed by vehicle 1, decoded
        return mav.decode(bytearray(packed))

    assert preflight_phase(False, None) == "preflight: agent starting, not connected yet"
    assert preflight_phase(True, None) == "preflight: connected"
    fleet.ingest(sent(mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, M.MAV_STATE_BOOT).pack(mav)))
    view = fleet.vehicles[1]
    assert preflight_phase(True, view) == "preflight: connected, waiting for the autopilot (booting)"
    for text in (b"Arm: Motors: Check frame class and type", b"EKF3 IMU0 is using GPS"):  # the last reason stays
        fleet.ingest(sent(mav.statustext_encode(M.MAV_SEVERITY_CRITICAL, text).pack(mav)))
    assert preflight_phase(True, view) == "preflight: connected, waiting for the autopilot (Motors: Check frame class and type)"
    fleet.ingest(sent(mav.statustext_encode(M.MAV_SEVERITY_CRITICAL, b"PreArm: Need Position Estimate").pack(mav)))
    assert preflight_phase(True, view).endswith("(Need Position Estimate)")
    view.armed, view.alt_rel = True, 0.0
    assert preflight_phase(True, view) == "preflight: armed"
    view.alt_rel = 1.2
    assert preflight_phase(True, view) == "preflight: armed, taking off"


def test_the_relays_counters_say_the_agent_is_connected():
    m = Mission.__new__(Mission)
    m.link_counts = {"1": {"to_autopilot": 3, "from_autopilot": 10}, "2": {"ap_rx": 0}}
    assert m._heard_from_agent(1) and not m._heard_from_agent(2) and not m._heard_from_agent(3)


def summary(**kw):
    base = {"found": False, "t_found": None, "tau": None, "finder": None, "mapping_rmse": None, "decisions": 0,
            "wall_s": 3.0, "real_time_factor": None, "speedup": 5.0, "lockstep": {}, "ended_by": "interrupted",
            "interrupted": True, "notes": [], "rrd": None, "per_vehicle": [],
            "rrd_note": "no agent wrote a recording (none had got as far as recording when the run ended)"}
    return {**base, **kw}


def test_ctrl_c_before_the_agents_are_up_says_so(capsys, tmp_path):
    vehicle = {"sysid": 1, "final_state": None, "crashed": False, "exit_code": -15, "success": None, "reason": None,
               "decisions": None, "observations": None, "tunnel_frames_sent": None, "tunnel_frames_received": None,
               "tunnel_frames_dropped": None, "commands_rejected": None, "agent_summary": False,
               "mission_start_sim_s": None}
    _report(summary(per_vehicle=[vehicle], notes=["agent-1 stopped before it reported (status -15), no summary"]),
            SimpleNamespace(run_dir=tmp_path))
    out = capsys.readouterr().out
    assert "sim: interrupted;" in out
    assert "vehicle 1: interrupted before its agent connected and took off (exit -15)" in out
    assert "None" not in out and "--rrd option" not in out and not any(line.endswith(":") for line in out.splitlines())


def test_a_find_states_what_t_found_is(capsys, tmp_path):
    _report(summary(found=True, t_found=46.3, tau=0.5, finder=4, interrupted=False, ended_by="every agent finished",
                    detector_first={"mission_time_s": 45.9}), SimpleNamespace(run_dir=tmp_path))
    out = capsys.readouterr().out
    assert "found by vehicle 4 at t_found=46.3 s" in out
    assert "t_found: mission time, sim s since the swarm's start" in out and "45.9 s" in out


def test_a_stop_before_the_agents_started_is_reported_not_a_keyerror(tmp_path, monkeypatch):
    from gcs_helpers import CASE1
    from swarm_mission.gcs.orchestrator import Mission, SimRequest

    monkeypatch.setenv("SWARM_MISSION_LOCK_DIR", str(tmp_path / "locks"))
    mission = Mission(SimRequest(config_path=CASE1, vehicles=2, out_dir=tmp_path / "run", ground_url=""))

    def interrupted():
        raise KeyboardInterrupt  # Ctrl-C (or SIGTERM) while the stub is up and no agent started yet

    monkeypatch.setattr(mission, "start_agents", interrupted)
    result = mission.run()
    assert result["interrupted"] and result["ended_by"] == "interrupted"
    assert [v["agent_summary"] for v in result["per_vehicle"]] == [False, False]
    assert mission.procs.alive() == []  # the stub was stopped all the same
