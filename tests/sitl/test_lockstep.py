"""Lockstep: the sim clock holds while an agent announces a decision (docs/sitl.md, "Lockstep").

Pure parts (the clock, the hold bookkeeping, mission-time faults) with properties; the stub over
real UDP with a pymavlink companion that announces DECIDING as the mission agent does."""

from __future__ import annotations

import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from sitl_stub.clock import SimClock
from sitl_stub.faults import FaultBook
from sitl_stub.lockstep import RELEASE_DEAD, RELEASE_DONE, RELEASE_SILENT, Lockstep
from swarm_mission.protocol.decision import DECIDING, DECIDING_NAME, DONE, announced_state

M = mavutil.mavlink


# ------------------------------------------------------------------ pure


@settings(deadline=None)  # pure and fast; no wall-time limit on a loaded host
@given(st.lists(st.tuples(st.sampled_from(["hold", "resume", "speed"]), st.floats(0.0, 5.0),
                          st.floats(0.5, 50.0)), max_size=30))
def test_a_held_clock_stands_still_and_never_jumps(ops):
    clock = SimClock(10.0, wall_start=0.0)
    wall, last = 0.0, 0.0
    for op, dt, speed in ops:
        before = clock.sim_at(wall)
        getattr(clock, {"hold": "hold", "resume": "resume"}.get(op, "set_speedup"))(
            *((speed, wall) if op == "speed" else (wall,)))
        assert clock.sim_at(wall) == pytest.approx(before)  # no operation moves sim time at its instant
        wall += dt
        now = clock.sim_at(wall)
        if clock.held:
            assert now == pytest.approx(before)
            assert clock.wall_at(now + 1.0) == float("inf")
        else:
            assert now == pytest.approx(before + dt * clock.speedup)
            assert clock.wall_at(now) == pytest.approx(wall)
        assert now >= last - 1e-9
        last = now


def test_holds_end_when_done_dead_or_silent():
    ls = Lockstep(True, timeout_s=3.0)
    ls.announced(1, True, wall=10.0, sim=5.0, stamp_sim=4.9)
    ls.announced(2, True, wall=10.5, sim=5.0, stamp_sim=None)
    assert ls.held and sorted(ls.holds) == [1, 2]
    assert ls.first_decision_sim == pytest.approx(4.9)  # the agent's own stamp, the earlier instant
    assert ls.stats.late_sim_s_max == pytest.approx(0.1)
    ls.announced(1, False, wall=11.0, sim=5.0, stamp_sim=5.0)
    assert sorted(ls.holds) == [2] and ls.held
    ls.announced(2, True, wall=12.0, sim=5.0, stamp_sim=5.0)  # a refresh, not a new decision
    assert ls.stats.decisions == 2
    assert ls.expire(wall=14.9, sim=5.0) == []
    assert ls.expire(wall=15.1, sim=5.0) == [2] and not ls.held
    assert ls.held_wall_s(15.1) == pytest.approx(5.1)
    ls.announced(3, True, wall=20.0, sim=6.0, stamp_sim=6.0)
    ls.vehicle_dead(3, wall=21.0, sim=6.0)
    ls.vehicle_dead(4, wall=21.0, sim=6.0)  # no hold: nothing happens
    assert not ls.held and ls.held_wall_s(30.0) == pytest.approx(6.1)
    assert ls.stats.released == {RELEASE_DONE: 1, RELEASE_SILENT: 1, RELEASE_DEAD: 1}
    assert [(e["vehicle"], e["reason"]) for e in ls.stats.events] == [(2, RELEASE_SILENT), (3, RELEASE_DEAD)]


def test_lockstep_off_never_holds_but_still_sees_the_mission_start():
    ls = Lockstep(False, timeout_s=3.0)
    ls.announced(1, True, wall=1.0, sim=2.0, stamp_sim=2.0)
    assert not ls.held and ls.first_decision_sim == 2.0
    with pytest.raises(ValueError):
        Lockstep(True, timeout_s=0.5)  # shorter than the agents' refresh: every long decision would be cut


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 4), st.sampled_from(["deciding", "done", "dead", "tick"]),
                          st.floats(0.0, 2.0)), max_size=40))
def test_held_exactly_while_some_hold_is_open(events):
    ls = Lockstep(True, timeout_s=2.5)
    wall = 0.0
    open_ = {}
    for vehicle, what, dt in events:
        wall += dt
        for v in ls.expire(wall, 0.0):
            open_.pop(v)
        if what == "deciding":
            open_[vehicle] = wall
            ls.announced(vehicle, True, wall, 0.0, None)
        elif what == "done":
            open_.pop(vehicle, None)
            ls.announced(vehicle, False, wall, 0.0, None)
        elif what == "dead":
            open_.pop(vehicle, None)
            ls.vehicle_dead(vehicle, wall, 0.0)
        assert set(ls.holds) == set(open_)
        assert ls.held == bool(open_)
        assert 0.0 <= ls.held_wall_s(wall) <= wall + 1e-9
        assert all(wall - t <= 2.5 for t in open_.values())  # no hold outlives its refreshes


def test_announcement_names():
    assert announced_state(DECIDING_NAME.encode() + b"\x00\x00", DECIDING) is True
    assert announced_state(DECIDING_NAME, DONE) is False
    assert announced_state("MSTATE", 1) is None


def test_mission_time_faults_wait_for_the_mission_start():
    book = FaultBook()
    kill = book.add_at_mission("kill", 2, 10.0)
    freeze = book.add_at_mission("freeze", 3, 5.0, duration=2.0)
    assert not book.killed(2, 1e6) and [w["id"] for w in book.waiting()] == [kill, freeze]
    with pytest.raises(ValueError):
        book.add_at_mission("freeze", 1, 1.0)  # the same checks as a fault at a stub time
    scheduled = book.start_mission(30.0)
    assert [(f.id, f.at) for f in scheduled] == [(kill, 40.0), (freeze, 35.0)]
    assert book.start_mission(99.0) == []  # once
    assert not book.killed(2, 39.9) and book.killed(2, 40.0)
    assert book.silenced(3, "swarm", 36.0) and not book.silenced(3, "swarm", 37.0)
    late = book.add_at_mission("kill", 4, 1.0)  # after the start: scheduled at once
    assert [f.at for f in book.all() if f.id == late] == [31.0]
    assert book.clear(fault_id=kill) == 1 and not book.killed(2, 50.0)


# ------------------------------------------------------------------ the stub over UDP


def announce(c, sysid: int, value: int, stamp_ms: int) -> None:
    """What the agent sends (swarm_mission.agent.shell): NAMED_VALUE_INT DECIDING from the companion."""
    c.mav.named_value_int_send(stamp_ms & 0xFFFFFFFF, DECIDING_NAME.encode(), value)


def companion(client, stub, sysid: int):
    c = client(stub.endpoint(sysid).autopilot_url, sysid=sysid, compid=191)
    c.hello()
    return c



@pytest.mark.integration
@pytest.mark.timeout(60)
def test_the_clock_holds_while_a_companion_decides(make_stub, client):
    stub = make_stub(vehicles=2, speedup=20.0, overrides=["sitl.lockstep_timeout_s=30"])
    c1, c2 = companion(client, stub, 1), companion(client, stub, 2)
    assert c1.command(1, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000).result == 0
    time.sleep(0.2)
    announce(c1, 1, DECIDING, int(stub.sim_time() * 1000))
    assert _until(lambda: stub.stats()["lockstep"]["held"], 2.0)
    while c1.conn.recv_match(blocking=False) is not None:  # what left before the hold
        pass
    t_held = stub.sim_time()
    stamps, heartbeats, end = [], 0, time.monotonic() + 0.6
    while time.monotonic() < end:
        m = c1.conn.recv_match(blocking=True, timeout=0.05)
        if m is not None and m.get_type() == "GLOBAL_POSITION_INT":
            stamps.append(m.time_boot_ms)
        heartbeats += m is not None and m.get_type() == "HEARTBEAT"
    assert stub.sim_time() == t_held  # 0.6 s of wall, not a microsecond of sim
    assert stamps == []  # no telemetry is due on a held clock
    assert heartbeats >= 3  # but the link stays alive for the watchdogs
    # a second vehicle deciding as well: the clock waits for both
    announce(c2, 2, DECIDING, int(t_held * 1000))
    announce(c1, 1, DONE, int(t_held * 1000))
    time.sleep(0.2)
    assert stub.sim_time() == t_held
    announce(c2, 2, DONE, int(t_held * 1000))
    assert _until(lambda: stub.sim_time() > t_held + 0.5, 2.0)
    ls = stub.stats()["lockstep"]
    assert ls["decisions"] == 2 and ls["released"]["done"] == 2 and ls["held_wall_s"] >= 0.8
    assert ls["mission_start"] == pytest.approx(t_held, abs=0.05)
    # telemetry resumes where it stopped: no gap in the autopilot's clock is visible to the agent
    m = c1.recv("GLOBAL_POSITION_INT", timeout=2.0, cond=lambda m: m.time_boot_ms >= t_held * 1000)
    assert m is not None and m.time_boot_ms / 1000.0 - t_held < 1.0


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_a_hold_never_outlives_its_agent(make_stub, client):
    stub = make_stub(vehicles=2, speedup=20.0, overrides=["sitl.lockstep_timeout_s=1.5"])
    c1, c2 = companion(client, stub, 1), companion(client, stub, 2)
    # silent: an agent that never says done (it died inside a decision) holds ~1.5 s of wall
    announce(c1, 1, DECIDING, int(stub.sim_time() * 1000))
    assert _until(lambda: stub.stats()["lockstep"]["held"], 2.0)
    t_held, started = stub.sim_time(), time.monotonic()
    assert _until(lambda: not stub.stats()["lockstep"]["held"], 5.0)
    assert 1.3 < time.monotonic() - started < 4.0
    assert stub.sim_time() > t_held
    # a refreshed hold is a live one
    announce(c1, 1, DECIDING, int(stub.sim_time() * 1000))
    for _ in range(6):
        time.sleep(0.5)
        announce(c1, 1, DECIDING, int(stub.sim_time() * 1000))
    assert stub.stats()["lockstep"]["held"]
    announce(c1, 1, DONE, 0)
    assert _until(lambda: not stub.stats()["lockstep"]["held"], 2.0)
    # dead: the vehicle is killed while its agent decides
    announce(c2, 2, DECIDING, int(stub.sim_time() * 1000))
    assert _until(lambda: stub.stats()["lockstep"]["holding"] == [2], 2.0)
    stub.inject_fault("kill", 2)
    ls = stub.stats()["lockstep"]
    assert not ls["held"]
    assert ls["released"] == {"done": 1, "vehicle dead": 1, "silent": 1}
    assert [e["reason"] for e in ls["events"]] == ["silent", "vehicle dead"]


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_lockstep_off_and_mission_time_faults(make_stub, client):
    stub = make_stub(vehicles=2, speedup=20.0, overrides=[
        "sitl.lockstep=false", 'faults=[{kind="kill", vehicle=2, at_mission=2.0}]'])
    c1 = companion(client, stub, 1)
    time.sleep(0.3)
    assert not stub.vehicle_state(2)["dead"]  # waiting for the mission start
    assert [w["at_mission"] for w in stub.stats()["faults_waiting"]] == [2.0]
    t0 = stub.sim_time()
    announce(c1, 1, DECIDING, int(t0 * 1000))
    time.sleep(0.1)
    assert not stub.stats()["lockstep"]["held"] and stub.sim_time() > t0  # off: the clock runs on
    ls = stub.stats()["lockstep"]
    assert ls["mission_start"] == pytest.approx(t0, abs=0.01)
    assert _until(lambda: stub.vehicle_state(2)["dead"], 3.0)
    kill = [f for f in stub.stats()["faults"] if f["kind"] == "kill"]
    assert kill and kill[0]["at"] == pytest.approx(t0 + 2.0, abs=0.01)


def _until(pred, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.02)
    return False
