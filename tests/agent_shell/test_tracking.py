"""Autopilot-clock bookkeeping: time_boot_ms unwrapping, arrival and no-progress detection."""

from __future__ import annotations

from swarm_mission.agent.tracking import BootClock, TargetProgress, VehicleTracker
from swarm_mission.estimation.kalman import KalmanSettings
from swarm_mission.geo import arena_frame, to_e7


def test_boot_clock_unwraps_the_uint32_wrap():
    c = BootClock()
    assert c.unwrap(0xFFFFFF00) == 0xFFFFFF00
    assert c.unwrap(0x10) == (1 << 32) + 0x10
    assert c.peek(0xFFFFFFF0) == 0xFFFFFFF0  # a late stamp from before the wrap stays before it
    assert c.unwrap(0xFFFFFFF0) == 0xFFFFFFF0 and c.now_ms == (1 << 32) + 0x10  # and does not move the clock
    assert c.unwrap(0x20) == (1 << 32) + 0x20


def test_boot_clock_carries_on_across_an_autopilot_reboot():
    c = BootClock()
    for t in range(590_000, 600_001, 100):
        c.unwrap(t)
    assert c.now_ms == 600_000
    assert c.unwrap(599_950) == 599_950 and c.now_ms == 600_000  # out of order: not a reboot
    # the autopilot restarts: its stamps begin again near 0; after a run of them our clock goes on
    stamps = [c.unwrap(t) for t in range(0, 3000, 100)]
    assert c.reboots == 1
    assert max(stamps[: BootClock.REBOOT_AFTER - 1]) < 600_000 and c.now_ms >= 600_000
    after = [c.unwrap(t) for t in range(3000, 5000, 100)]
    assert after == sorted(after) and after[0] > 600_000  # monotone, continuing from the old boot
    assert after[-1] - after[0] == 1900  # at the autopilot's rate


def test_arrival_within_acceptance_radius_and_resend_without_progress():
    p = TargetProgress((1.0, 0.0), sent_ms=0, acceptance_m=0.05, resend_after_ms=3000)
    assert p.update((0.0, 0.0), 0) == ""
    assert p.update((0.5, 0.0), 1000) == ""
    assert p.update((0.5, 0.0), 3900) == ""  # stuck, but not for 3 s yet
    assert p.update((0.5, 0.0), 4000) == "resend"
    assert p.update((0.5, 0.0), 5000) == ""
    assert p.update((0.97, 0.0), 6000) == "arrived"
    assert p.update((0.97, 0.0), 7000) == ""  # once
    assert p.resends == 1


def test_target_progress_holds_a_short_leg_for_its_minimum_duration():
    # a waypoint already within the acceptance radius is not "reached" before one sensor period
    # (the fast simulator's min_duration): no re-planning at the telemetry rate
    p = TargetProgress((1.0, 0.0), sent_ms=10_000, acceptance_m=0.05, resend_after_ms=3000, min_leg_ms=1000)
    assert p.update((0.99, 0.0), 10_100) == ""
    assert p.update((0.99, 0.0), 10_900) == ""
    assert p.update((0.99, 0.0), 11_000) == "arrived"
    assert p.resends == 0


def test_tracker_mission_time_home_altitude_and_targets():
    frame = arena_frame(-35.363261, 149.165230, 584.0)
    tr = VehicleTracker(1, frame, KalmanSettings())
    g = frame.arena_to_geo(1.0, 2.0, 3.0)
    home_amsl = 584.5  # this vehicle's home is 0.5 m above the arena origin
    assert tr.position_fix(10_000, to_e7(g.lat), to_e7(g.lon), int(g.alt * 1000), int((g.alt - home_amsl) * 1000),
                           0, 0)
    assert tr.mission_time() == 0.0  # before the start
    tr.start_mission()
    assert tr.position_fix(12_000, to_e7(g.lat), to_e7(g.lon), int(g.alt * 1000),
                           int((g.alt - home_amsl) * 1000), 0, 0)
    assert tr.mission_time() == 2.0 and tr.kf.state.t == 2.0
    x, y = tr.position()
    assert abs(x - 1.0) < 0.02 and abs(y - 2.0) < 0.02
    assert abs(tr.relative_altitude_of(1.0, 2.0, 3.0) - 2.5) < 0.01  # above *its* home
    assert not tr.position_fix(13_000, 0, 0, 0, 0, 0, 0)  # "no position yet"
