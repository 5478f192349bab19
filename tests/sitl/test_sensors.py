"""Signal sensor (NAMED_VALUE_FLOAT) and source detector (NAMED_VALUE_INT SRC_DET) against ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_mission.world import SignalField

pytestmark = [pytest.mark.integration]


@pytest.mark.timeout(30)
def test_signal_is_field_at_true_position_within_noise(make_stub, client):
    noise = 0.02
    # case1: arena 2.4 m, source (1.9, 2.3), ε = 0.05. Vehicle 1 sits inside ε, vehicle 2 at (0.5, 0.5).
    stub = make_stub(vehicles=2, speedup=20.0,
                     overrides=[f"world.sensor_noise={noise}", "sitl.homes=[[1.92, 2.28], [0.5, 0.5]]",
                                "sitl.signal_rate_hz=10"])
    field = SignalField(stub.config.world)
    for sysid, inside in ((1, True), (2, False)):
        c = client(stub.endpoint(sysid).autopilot_url)
        c.hello()
        truth = float(field(stub.true_position(sysid)[:2]))
        values, det = [], []
        while len(values) < 200:
            m = c.recv(["NAMED_VALUE_FLOAT", "NAMED_VALUE_INT"], timeout=2)
            assert m is not None
            if m.get_type() == "NAMED_VALUE_FLOAT":
                assert m.name == "SIGNAL"
                values.append(m.value)
            else:
                assert m.name == "SRC_DET"
                det.append(m.value)
        err = np.array(values) - truth
        assert abs(err.mean()) < 4 * noise / np.sqrt(len(err))  # unbiased
        assert 0.7 * noise < err.std() < 1.3 * noise  # the configured σ
        assert det and all(d == (1 if inside else 0) for d in det)


def test_entry_time_along_a_path():
    from swarm_mission.world.detection import path_entry_time as _entry_time

    # a chord 3 cm off the centre of a 5 cm disk: entered at x = -4 cm, i.e. 0.96 of the way
    assert _entry_time([(0.0, -1.0, 0.03), (1.0, 0.0, 0.03)], (0.0, 0.0), 0.05) == pytest.approx(0.96)
    assert _entry_time([(0.0, -1.0, 0.06), (1.0, 1.0, 0.06)], (0.0, 0.0), 0.05) is None
    assert _entry_time([(2.0, 0.01, 0.0), (3.0, 1.0, 0.0)], (0.0, 0.0), 0.05) == 2.0  # starts inside
    assert _entry_time([(0.0, 0.0, 1.0)], (0.0, 0.0), 0.05) is None


@pytest.mark.timeout(30)
def test_detector_reports_a_pass_between_sensor_ticks(make_stub, client):
    """Crossing the ε-disk in less than a sensor period (a 8 cm chord at 0.5 m/s, 1 Hz sensor) is
    still reported: SRC_DET = 1 at once, stamped at the entry (a real detector, the fast simulator's
    continuous ε test)."""
    from pymavlink import mavutil

    M = mavutil.mavlink
    stub = make_stub(vehicles=1, speedup=10.0, overrides=["sitl.homes=[[1.5, 2.33]]", "sitl.max_speed=0.5",
                                                         "sitl.signal_rate_hz=1"])
    c = client(stub.endpoint(1).autopilot_url)
    c.hello()
    assert c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.recv("NAMED_VALUE_INT", cond=lambda m: m.value == 0) is not None
    c.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                             0.0, 0.8, -1.0, 0, 0, 0, 0, 0, 0, 0, 0)
    ones = []
    while stub.true_position(1)[0] < 2.2:
        m = c.recv("NAMED_VALUE_INT", timeout=3)
        assert m is not None
        if m.value == 1:
            ones.append(m.time_boot_ms / 1000.0)
    # (polled at the 1 Hz sensor ticks only, the 0.16 s pass would be missed 84 % of the time)
    assert ones, "SRC_DET missed a pass between two sensor ticks"


@pytest.mark.timeout(30)
def test_detector_fires_when_flying_into_epsilon(make_stub, client):
    from pymavlink import mavutil

    M = mavutil.mavlink
    stub = make_stub(vehicles=1, speedup=20.0, overrides=["sitl.homes=[[1.5, 2.3]]", "sitl.max_speed=0.5",
                                                         "sitl.signal_rate_hz=20"])
    c = client(stub.endpoint(1).autopilot_url)
    c.hello()
    assert c.command(1, M.MAV_CMD_DO_SET_MODE, 1, 4).result == M.MAV_RESULT_ACCEPTED
    assert c.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.command(1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1).result == M.MAV_RESULT_ACCEPTED
    assert c.recv("NAMED_VALUE_INT", cond=lambda m: m.value == 0) is not None
    # fly east through the source at (1.9, 2.3): home (1.5, 2.3) is the EKF origin, so north 0, east 0.8
    c.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                             0.0, 0.8, -1.0, 0, 0, 0, 0, 0, 0, 0, 0)
    seen = []
    while True:
        m = c.recv("NAMED_VALUE_INT", timeout=3)
        assert m is not None
        x, y, _ = stub.true_position(1)
        seen.append((m.value, x))
        if x > 2.25:
            break
    ones = [x for v, x in seen if v == 1]
    assert ones, "SRC_DET never fired while crossing the source"
    # fired only near x in [1.85, 1.95] (ε = 0.05), allowing for one sensor period of motion (0.5 m/s / 20 Hz)
    assert min(ones) > 1.85 - 0.05 and max(ones) < 1.95 + 0.05
    assert any(v == 0 and x > 2.0 for v, x in seen)
