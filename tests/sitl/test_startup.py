"""The stub imitates ArduCopter 4.7 (issue 14): start-up, speed rule, parameters, boot clocks, landing."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as M

import sitl_stub.vehicle as V
from sitl_stub.startup import EKF_TEXTS, READY_TEXT, StartUp
from swarm_mission.config.sitl import SitlSection
from swarm_mission.geo import arena_frame

FRAME = arena_frame(47.0, 8.0, 400.0)
FIRMWARE_ORDER = ["Arm: System not initialised", "Arm: Accels inconsistent", "Arm: Gyros inconsistent",
                  "Arm: AHRS: waiting for home", "Arm: Need Position Estimate"]


def texts(v):
    out = [item[2] for item in v.outbox if item[0] == "statustext"]
    v.outbox.clear()
    return out


def test_default_start_up_is_the_firmwares():
    su = StartUp(SitlSection().ekf_ready_s)
    assert su.ekf_ready_s == 40.0 and su.ready_s == pytest.approx(2.4) and su.gps_fix_s == pytest.approx(10.0)
    reasons = []
    for tenth in range(0, 420):
        r = su.arm_refusal(tenth / 10)
        if r is not None and (not reasons or reasons[-1] != r):
            reasons.append(r)
    assert reasons == FIRMWARE_ORDER
    assert su.arm_refusal(40.0) is None and su.ekf_flags(40.0) & M.EKF_POS_HORIZ_ABS
    assert not su.ekf_flags(39.9) & M.EKF_POS_HORIZ_ABS


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 100.0), st.floats(0.0, 200.0))
def test_arming_allowed_exactly_when_the_ekf_is_ready(ekf_ready_s, uptime):
    su = StartUp(ekf_ready_s)
    assert (su.arm_refusal(uptime) is None) == su.ekf_ready(uptime) == (uptime >= ekf_ready_s)


def test_vehicle_refuses_arm_until_ekf_ready_and_reverts_an_early_mode():
    v = V.Vehicle(1, (0.0, 0.0), FRAME, SitlSection(ekf_ready_s=10.0))
    assert v.system_status == M.MAV_STATE_BOOT
    assert v.set_mode(V.GUIDED, 0.0) and v.mode == V.GUIDED  # accepted ...
    v.step(1.0)
    assert v.mode == V.STABILIZE and READY_TEXT in texts(v)  # ... and reverted at "ArduPilot Ready"
    assert v.system_status == M.MAV_STATE_STANDBY
    assert v.set_mode(V.GUIDED, 1.0)
    assert v.arm(False, 1.0) == M.MAV_RESULT_FAILED and texts(v) == ["Arm: Accels inconsistent"]
    v.step(5.0)
    assert v.arm(False, 5.0) == M.MAV_RESULT_FAILED and texts(v)[-1] == "Arm: Need Position Estimate"
    v.step(10.0)
    said = texts(v)
    assert all(t in said for t in EKF_TEXTS)
    assert v.arm(False, 10.0) == M.MAV_RESULT_ACCEPTED
    assert v.system_status == M.MAV_STATE_STANDBY  # armed on the ground: STANDBY, as 4.7 reports


def test_a_vehicle_without_a_frame_refuses_every_arm_as_the_firmware_does():
    """FRAME_CLASS 0 (the SITL binary's own default): ARM refused, forced or not, after the start-up
    too, with ArduCopter's motors check; the pre-arm report repeats it; a frame set lets it arm."""
    v = V.Vehicle(1, (0.0, 0.0), FRAME, SitlSection(ekf_ready_s=1.0))
    assert v.param_set("FRAME_CLASS", 0.0)
    v.step(2.0)  # past the EKF's start-up
    assert "PreArm: Motors: Check frame class and type" in texts(v)
    for force in (False, True):
        assert v.arm(force, 2.0) == M.MAV_RESULT_FAILED and texts(v) == ["Arm: Motors: Check frame class and type"]
    assert not v.armed
    assert v.param_set("FRAME_CLASS", 1.0) and v.arm(False, 2.0) == M.MAV_RESULT_ACCEPTED


def test_boot_clock_offset_counts_towards_the_ekf():
    v = V.Vehicle(3, (0.0, 0.0), FRAME, SitlSection(ekf_ready_s=10.0), boot_offset_s=8.0)
    v.step(1.0)
    assert v.uptime() == pytest.approx(9.0) and v.arm(False, 1.0) == M.MAV_RESULT_FAILED
    v.step(2.0)
    assert v.arm(False, 2.0) == M.MAV_RESULT_ACCEPTED


def flying(speed_param_m_s=10.0):
    v = V.Vehicle(1, (0.0, 0.0), FRAME, SitlSection(ekf_ready_s=0.0, max_speed=speed_param_m_s, max_accel=5.0))
    assert v.set_mode(V.GUIDED, 0.0) and v.arm(False, 0.0) == M.MAV_RESULT_ACCEPTED
    assert v.takeoff(2.0, True, 0.0) == M.MAV_RESULT_ACCEPTED
    t = 0.0
    while v.submode == "takeoff":
        t += 0.02
        v.step(t)
    return v, t


def vmax_of_leg(v, t, x, seconds=20.0):
    v._guided_goto([x, 0.0, 2.0], t)
    top = 0.0
    for _ in range(int(seconds / 0.02)):
        t += 0.02
        v.step(t)
        top = max(top, abs(v.vel[0]))
    return top, t


def test_guided_legs_fly_at_wpnav_speed_unless_changed_after_the_first_target():
    v, t = flying()
    assert v.change_speed(1, 1.0) == M.MAV_RESULT_ACCEPTED  # before the first target: does not take
    top, t = vmax_of_leg(v, t, 300.0, 40.0)
    assert top == pytest.approx(10.0, rel=0.02)  # WPNAV_SPEED 1000 cm/s
    assert v.change_speed(1, 1.0) == M.MAV_RESULT_ACCEPTED  # while targets are flown: at once
    top2, t = vmax_of_leg(v, t, 260.0, 50.0)
    assert top2 == pytest.approx(1.0, rel=0.02)
    top3, t = vmax_of_leg(v, t, 280.0, 30.0)  # keeps for the following targets
    assert top3 == pytest.approx(1.0, rel=0.02)
    # PARAM_SET WPNAV_SPEED applies at the next entry into GUIDED; re-entering resets DO_CHANGE_SPEED
    assert v.param_set("WPNAV_SPEED", 200.0)
    assert v.set_mode(V.LOITER, t) and v.set_mode(V.GUIDED, t)
    top4, t = vmax_of_leg(v, t, 330.0, 30.0)
    assert top4 == pytest.approx(2.0, rel=0.02)


def test_landing_reports_on_ground_before_the_disarm():
    v, t = flying()
    assert v.set_mode(V.LAND, t)
    landed_at = None
    while v.armed and t < 60.0:
        t += 0.02
        v.step(t)
        if v.land_complete and landed_at is None:
            landed_at = t
            assert v.armed and v.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    said = texts(v)
    assert landed_at is not None and not v.armed
    assert t - landed_at == pytest.approx(V.LAND_DISARM_DELAY_S, abs=0.05)
    assert any(s.startswith("SIM Hit ground at") for s in said) and said[-1] == "Disarming motors"


def test_sysid_parameters_have_their_47_names_and_old_aliases():
    v = V.Vehicle(4, (0.0, 0.0), FRAME, SitlSection())
    assert v.p("MAV_SYSID") == 4.0 and v.p("MAV_GCS_SYSID") == 255.0
    assert "SYSID_THISMAV" not in v.params and v.param_name("SYSID_MYGCS") == "MAV_GCS_SYSID"
    assert v.param_set("SYSID_MYGCS", 250.0) and v.p("MAV_GCS_SYSID") == 250.0


@pytest.mark.timeout(40)
def test_stub_start_up_boot_clocks_and_timesync_requests(make_stub, client):
    """Over UDP: ARM refused with the firmware's texts until the EKF is ready; one boot clock per
    vehicle; TIMESYNC requests from the autopilot; EKF_STATUS_REPORT on request."""
    stub = make_stub(vehicles=2, speedup=5.0, overrides=["sitl.ekf_ready_s=4", "sitl.timesync_period_s=2"])
    c = client(stub.endpoint(2).autopilot_url)
    c.hello()
    assert c.command(2, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 200000).result == 0
    assert c.command(2, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SYSTEM_TIME, 200000).result == 0
    st2 = c.recv("SYSTEM_TIME", timeout=3.0)
    assert st2 is not None
    boot_s = st2.time_boot_ms / 1000.0
    assert boot_s - stub.sim_time() == pytest.approx(stub.config.sitl.boot_stagger_s, abs=0.5)  # vehicle 2
    refusals = []
    while True:
        ack = c.command(2, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if ack.result == M.MAV_RESULT_ACCEPTED:
            break
        assert ack.result == M.MAV_RESULT_FAILED
        text = c.recv("STATUSTEXT", cond=lambda m: m.text.startswith("Arm:"))
        refusals.append(text.text)
        stub.wait_sim(0.3, timeout=3.0)
    assert refusals and refusals[-1] == "Arm: Need Position Estimate"
    assert stub.vehicle_state(2)["uptime"] >= 4.0
    ekf = c.recv("EKF_STATUS_REPORT", cond=lambda m: m.flags & M.EKF_POS_HORIZ_ABS, timeout=3.0)
    assert ekf is not None
    request = c.recv("TIMESYNC", cond=lambda m: m.tc1 == 0, timeout=3.0)
    assert request is not None
    c.mav.timesync_send(123, request.ts1)
    stub.wait_sim(0.5, timeout=3.0)
    assert stub.vehicle_state(2)["timesync_answers"] >= 1
