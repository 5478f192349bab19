"""monitor and rtl-all against stub vehicles over real UDP on 127.0.0.1."""

from __future__ import annotations

import json

import pytest

from swarm_mission.gcs.cli import main

from gcs_helpers import wait_for
from udp_helpers import free_udp_port

pytestmark = [pytest.mark.integration]


@pytest.mark.timeout(60)
def test_monitor_once_sees_every_vehicle_with_mode_and_armed(make_stub, pilot, capsys):
    port = free_udp_port()
    stub = make_stub(vehicles=3, speedup=5.0, ground_port=port)
    p = pilot(stub.endpoint(2).autopilot_url)
    p.take_off(1.0)  # vehicle 2 GUIDED and armed, the others STABILIZE on the ground
    rc = main(["monitor", "--connect", f"udpin:127.0.0.1:{port}", "--once", "--wait", "2", "--json",
               "--config", "configs/case1.toml"])
    assert rc == 0
    rows = {r["sysid"]: r for r in json.loads(capsys.readouterr().out)}
    assert sorted(rows) == [1, 2, 3]
    assert rows[2]["mode"] == "GUIDED" and rows[2]["armed"]
    for s in (1, 3):
        assert rows[s]["mode"] == "STABILIZE" and not rows[s]["armed"]
    for s, r in rows.items():  # telemetry was requested on the ground link and arrived
        assert r["battery_pct"] is not None and r["lat"] is not None
        x, y, _ = stub.true_position(s)
        assert abs(r["arena_xy"][0] - x) < 0.2 and abs(r["arena_xy"][1] - y) < 0.2
        assert r["heartbeat_age_s"] < 2.0


@pytest.mark.timeout(60)
def test_monitor_once_table_and_no_vehicle_is_a_user_error(make_stub, capsys):
    port = free_udp_port()
    make_stub(vehicles=2, speedup=5.0, ground_port=port)
    assert main(["monitor", "--connect", f"udpin://127.0.0.1:{port}", "--once", "--wait", "1.5"]) == 0
    out = capsys.readouterr().out
    assert "STABILIZE" in out and "disarmed" in out
    assert main(["monitor", "--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--once", "--wait", "0.5"]) == 2
    assert "no vehicle heard" in capsys.readouterr().err


@pytest.mark.timeout(90)
def test_rtl_all_three_flying_vehicles_ack_switch_to_rtl_and_land(make_stub, pilot, capsys):
    port = free_udp_port()
    stub = make_stub(vehicles=3, speedup=10.0, ground_port=port,
                     overrides=["sitl.home_spread_m=3", "sitl.max_speed=2.0", "sitl.rtl_alt_m=4"])
    for s in (1, 2, 3):
        pilot(stub.endpoint(s).autopilot_url).take_off(3.0)
    assert wait_for(lambda: all(stub.true_position(s)[2] > 2.5 for s in (1, 2, 3)), 10)
    assert all(stub.vehicle_state(s)["mode"] == 4 for s in (1, 2, 3))

    rc = main(["rtl-all", "--connect", f"udpin:127.0.0.1:{port}", "--wait", "2", "--expect", "3"])
    out = capsys.readouterr().out
    assert rc == 0, out
    for s in (1, 2, 3):
        assert f"vehicle {s}: ACCEPTED" in out and "mode now RTL" in out
    assert all(stub.vehicle_state(s)["mode"] == 6 for s in (1, 2, 3))
    # RTL: home, descend, land, disarm (all in sim time at 10x)
    assert wait_for(lambda: all(not stub.vehicle_state(s)["armed"] for s in (1, 2, 3)), 40)
    for s in (1, 2, 3):
        st = stub.vehicle_state(s)
        assert st["landed"] and stub.true_position(s)[2] == 0.0
        assert abs(st["position"][0] - st["home"][0]) < 0.3 and abs(st["position"][1] - st["home"][1]) < 0.3


@pytest.mark.timeout(30)
def test_rtl_all_reports_a_vehicle_that_does_not_answer(make_stub, capsys):
    port = free_udp_port()
    stub = make_stub(vehicles=2, speedup=1.0, ground_port=port)
    # vehicle 2 is heard during discovery (1 Hz heartbeats), then its ground link goes deaf
    stub.inject_fault("freeze", 2, at=stub.sim_time() + 1.3, duration=60.0, links=["ground"])
    rc = main(["rtl-all", "--connect", f"udpin:127.0.0.1:{port}", "--wait", "1.6", "--timeout", "0.3",
               "--retries", "1", "--confirm", "0"])
    out = capsys.readouterr().out
    assert rc == 1, out
    assert "vehicle 1: ACCEPTED" in out
    assert "vehicle 2: NO ACK" in out and "2 attempts" in out
    assert stub.vehicle_state(1)["mode"] == 6 and stub.vehicle_state(2)["mode"] != 6
