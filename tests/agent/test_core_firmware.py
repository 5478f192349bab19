"""Issue 14's rules in the agent core, without a socket: the autopilot that never finishes booting,
the mission speed V commanded once per GUIDED session after its first target (again after a
refusal or a new GUIDED entry), each leg's flown speed judged against V, and the refused-ARM
back-off (ArmRefused / StatusText in, RetryArm or the state machine's CommandRejected out)."""

from __future__ import annotations

import math

import pytest

from swarm_mission.agent import core as ac
from swarm_mission.agent import state_machine as sm
from swarm_mission.geo import to_e7

from test_agent_core import Drive, config, of


def speed_commands(actions) -> list:
    return of(actions, ac.CommandSpeed)


def test_an_autopilot_that_never_boots_ends_the_mission_as_a_failure():
    d = Drive(config("agent.arm_ready_timeout_s=30"))
    out = d.feed(ac.AutopilotNotReady(30.0))
    assert d.core.finished and not d.core.summary.success
    assert "did not finish booting within 30 s" in d.core.summary.reason
    assert of(out, ac.Finished) and not of(out, ac.Command)


def test_v_is_commanded_after_the_first_target_of_each_guided_session():
    cfg = config("mission.robots=1", "agent.start_barrier_s=0")
    d = Drive(cfg)
    d.searching()
    sent = speed_commands(d.actions)
    assert len(sent) == 1 and sent[0].speed_m_s == cfg.mission.speed and sent[0].speed_type == 1.0
    # the SendTarget it follows left first: DO_CHANGE_SPEED before the session's first target does not take
    kinds = [type(a) for a in d.actions]
    assert kinds.index(ac.SendTarget) < kinds.index(ac.CommandSpeed)
    d.feed(ac.SpeedCommanded())
    assert not speed_commands(d.core.send_waypoint((0.3, 0.3), d.core.rules.altitude_m))  # same session: kept
    d.feed(ac.SpeedCommanded("DO_CHANGE_SPEED rejected: FAILED"))  # refused: the next target tries again
    assert any("not commanded" in e for e in d.core.summary.events)
    assert len(speed_commands(d.core.send_waypoint((0.4, 0.3), d.core.rules.altitude_m))) == 1
    assert not speed_commands(d.core.send_waypoint((0.5, 0.3), d.core.rules.altitude_m))
    # leaving GUIDED and coming back resets the firmware's speed: a new session, V again
    d.feed(ac.AutopilotHeartbeat("LOITER", True))
    d.feed(ac.AutopilotHeartbeat("GUIDED", True))
    assert d.core.speed_command.session == 2
    assert len(speed_commands(d.core.send_waypoint((0.6, 0.3), d.core.rules.altitude_m))) == 1


def fly_leg(d: Drive, speed_m_s: float, dt_ms: int = 100, limit: int = 400) -> None:
    """Fixes along the straight line to the core's target at ``speed_m_s`` until it has arrived."""
    x, y = d.core.tracker.position()
    alt = d.core.rules.altitude_m
    for _ in range(limit):
        tx, ty, _ = d.core.target
        left = math.dist((x, y), (tx, ty))
        step = min(left, speed_m_s * dt_ms / 1000.0)
        ux, uy = ((tx - x) / left, (ty - y) / left) if left > 0 else (0.0, 0.0)
        x, y = x + ux * step, y + uy * step
        d.ms += dt_ms
        d.wall += dt_ms / 1000.0
        g = d.core.frame.arena_to_geo(x, y, alt)
        vn, ve = (0, 0) if step == 0 else (round(uy * speed_m_s * 100), round(ux * speed_m_s * 100))
        d.feed(ac.PositionFix(d.ms, to_e7(g.lat), to_e7(g.lon), int(round(g.alt * 1000)), int(round(alt * 1000)),
                              vn, ve, d.wall))
        if d.core.leg_speeds.legs:
            return
    raise AssertionError("the leg never arrived")


def test_a_leg_flown_off_v_is_an_event_and_one_at_v_is_not():
    cfg = config("mission.robots=1", "agent.start_barrier_s=0")
    v = cfg.mission.speed
    d = Drive(cfg)
    d.searching()
    leg_length = d.core.leg_speeds._open[1]
    assert leg_length >= d.core.leg_speeds.min_length_m  # long enough to be judged
    fly_leg(d, 1.5 * v)  # WPNAV_SPEED-like: 50 % fast
    leg = d.core.leg_speeds.legs[0]
    assert leg.judged and leg.off and abs(leg.vmax_m_s - 1.5 * v) < 0.01
    assert any(f"leg {leg.index} flown at" in e for e in d.core.summary.events)
    summary = d.core.fill_summary(1.0)
    assert summary.leg_speed["off_speed_legs"] == 1 and summary.leg_speed["judged"] == 1
    assert summary.arming == {"refusals": 0, "reasons": [], "timeout_s": cfg.agent.arm_ready_timeout_s}


def test_a_leg_flown_at_v_is_judged_on_speed():
    cfg = config("mission.robots=1", "agent.start_barrier_s=0")
    d = Drive(cfg)
    d.searching()
    fly_leg(d, cfg.mission.speed)
    leg = d.core.leg_speeds.legs[0]
    assert leg.judged and not leg.off
    assert not any("flown at" in e for e in d.core.summary.events)


# --- the refused-ARM back-off: ArmRefused / StatusText in, RetryArm or the state machine's rejection out


def arming(*sets: str) -> Drive:
    """Connected on the ground in GUIDED, disarmed: the core asks for its first ARM."""
    d = Drive(config("mission.robots=1", *sets))
    d.fix(0.5, 0.5, 0.0)
    d.feed(ac.LandedState(1))
    out = d.feed(ac.Connected("GUIDED", False))
    assert d.core.state.phase is sm.Phase.ARMING
    window = d.core.agent_cfg.arm_ready_timeout_s
    assert of(out, ac.Command) == [ac.Command(sm.Command.ARM, ready_wait_s=window)]  # the whole window
    return d


def test_refusals_within_the_window_back_off_and_each_retry_waits_what_is_left():
    d = arming("agent.arm_ready_timeout_s=20")
    waits, now = [], 100.0  # the autopilot's clock; the first attempt began at 100 s
    d.feed(ac.StatusText("Arm: System not initialised"))
    for i in range(6):
        out = d.feed(ac.ArmRefused("MAV_RESULT_FAILED", now, attempt_s=100.0 if i == 0 else None))
        [retry] = of(out, ac.RetryArm)
        assert not of(out, ac.Command) and d.core.state.phase is sm.Phase.ARMING
        waits.append(retry.after_s)
        now += retry.after_s
        [arm] = of(d.feed(ac.ArmRetryDue(now)), ac.Command)  # the back-off is over: ARM again
        assert arm.command is sm.Command.ARM and arm.ready_wait_s == pytest.approx(20.0 - (now - 100.0))
        d.feed(ac.StatusText("PreArm: Need Position Estimate"))
    assert waits == [1.0, 2.0, 4.0, 5.0, 5.0, 3.0]  # doubling to 5 s, the last one cut at the window's end
    assert d.core.arm_retry.reasons == ["System not initialised", "Need Position Estimate"]
    assert sum("arm refused" in e for e in d.core.summary.events) == 1  # said once, at the first refusal


def test_a_refusal_after_the_window_is_final_and_names_the_reasons():
    d = arming("agent.arm_ready_timeout_s=4", "agent.command_retries=1")
    d.feed(ac.StatusText("PreArm: Fault injected (deny_arm)"))
    assert of(d.feed(ac.ArmRefused("MAV_RESULT_FAILED", 10.0, attempt_s=9.0)), ac.RetryArm)
    d.feed(ac.ArmRetryDue(11.0))
    out = d.feed(ac.ArmRefused("MAV_RESULT_FAILED", 13.5))  # 4.5 s after the first attempt: give up
    assert not of(out, ac.RetryArm)
    # the state machine's own retry (command_retries = 1): no wait for the EKF is left
    assert of(out, ac.Command) == [ac.Command(sm.Command.ARM, ready_wait_s=0.0)]
    assert any(e.startswith("MAV_CMD_COMPONENT_ARM_DISARM rejected: MAV_RESULT_FAILED: Fault injected (deny_arm)")
               for e in d.core.summary.events), d.core.summary.events
    d.feed(ac.ArmRefused("MAV_RESULT_FAILED", 13.6))  # refused at once again: the mission fails
    s = d.core.fill_summary(1.0)
    assert d.core.finished and not s.success and s.final_phase == "failed"
    assert s.reason == "arm rejected (MAV_RESULT_FAILED: Fault injected (deny_arm)) 2 times"
    assert s.arming == {"refusals": 3, "reasons": ["Fault injected (deny_arm)"], "timeout_s": 4.0}


def test_status_text_and_arm_events_outside_arming_change_nothing():
    d = Drive(config("mission.robots=1"))
    d.feed(ac.StatusText("PreArm: Need Position Estimate"))  # before connecting (ArduPilot repeats it)
    d.searching()
    for event in (ac.StatusText("Arm: Gyros inconsistent"), ac.ArmRefused("MAV_RESULT_FAILED", 50.0),
                  ac.ArmRetryDue(51.0)):
        assert not of(d.feed(event), ac.Command) and not of(d.actions, ac.RetryArm)
    assert d.core.fill_summary(1.0).arming == {"refusals": 0, "reasons": [],
                                               "timeout_s": d.core.agent_cfg.arm_ready_timeout_s}


def test_a_stop_during_the_back_off_sends_no_further_arm():
    d = arming("agent.arm_ready_timeout_s=20")
    assert of(d.feed(ac.ArmRefused("MAV_RESULT_FAILED", 5.0, attempt_s=5.0)), ac.RetryArm)
    d.feed(sm.StopRequested())
    assert d.core.finished
    assert not of(d.feed(ac.ArmRetryDue(6.0)), ac.Command)
