"""The real MAVSDK (4.x native binding) flies three stub vehicles through one ground connection."""

from __future__ import annotations

import math
import time

import pytest

from swarm_mission.geo import GeoPoint, arena_frame

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

pytestmark = [pytest.mark.integration]


def wait_for(pred, timeout, step=0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return False


@pytest.mark.timeout(120)
def test_mavsdk_three_vehicles_one_connection(make_stub, udp_port):
    port = udp_port
    stub = make_stub(vehicles=3, speedup=4.0, ground_port=port,
                     overrides=["sitl.max_speed=3.0", "sitl.home_spread_m=5", "sitl.gps_noise_m=0.0"])
    frame = arena_frame(stub.config.geo.origin_lat, stub.config.geo.origin_lon, stub.config.geo.origin_alt)
    drone = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert drone.add_any_connection(f"udpin://0.0.0.0:{port}") == mavsdk.ConnectionResult.SUCCESS
        assert wait_for(lambda: drone.system_count() >= 3, 10)
        systems = {s.get_system_id(): s for s in drone.get_systems()}
        assert sorted(systems) == [1, 2, 3]
        for sysid, system in sorted(systems.items()):
            assert wait_for(system.has_autopilot, 5)
            action, tel = Action(system), Telemetry(system)
            tel.set_rate_position(10.0)
            others = {s: stub.vehicle_state(s) for s in systems if s != sysid}
            action.arm()
            assert stub.vehicle_state(sysid)["armed"]
            action.set_takeoff_altitude(4.0)
            action.takeoff()
            assert wait_for(lambda: stub.true_position(sysid)[2] > 3.9, 10)
            hx, hy, _ = stub.vehicle_state(sysid)["home"]
            goal = (hx + 6.0, hy - 4.0, 6.0)
            g = frame.arena_to_geo(*goal)
            action.goto_location(g.lat, g.lon, g.alt, 0.0)
            assert wait_for(lambda: math.dist(stub.true_position(sysid), goal) < 0.1, 20)
            time.sleep(0.3)
            pos = tel.position()
            x, y, z = frame.geo_to_arena(GeoPoint(pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m))
            assert math.dist((x, y, z), goal) < 0.2
            assert abs(pos.relative_altitude_m - 6.0) < 0.2
            # each vehicle reacts only to its own commands
            for s, before in others.items():
                now = stub.vehicle_state(s)
                assert now["armed"] == before["armed"] and now["position"] == before["position"]
            action.land()
            assert wait_for(lambda: not stub.vehicle_state(sysid)["armed"], 30)
            assert stub.true_position(sysid)[2] == 0.0
            assert wait_for(lambda: not tel.armed(), 5)
    finally:
        drone.destroy()
