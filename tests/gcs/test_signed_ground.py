"""Ground commands on a signed stub: rtl-all signs with the mission's key; without it, nothing moves."""

from __future__ import annotations

import pytest

from swarm_mission.gcs.cli import main

from udp_helpers import free_udp_port

pytestmark = [pytest.mark.integration]
SIGNED = ['security.passphrase="ground test key"', "security.sign_autopilot_link=true"]


@pytest.mark.timeout(60)
def test_rtl_all_with_the_key_is_obeyed_and_without_it_is_ignored(make_stub, capsys):
    port = free_udp_port()
    stub = make_stub(vehicles=2, speedup=5.0, ground_port=port, overrides=SIGNED)
    url = f"udpin:127.0.0.1:{port}"
    # unsigned: the stub's signed ground channel drops the command, no ACK comes back
    rc = main(["rtl-all", "--connect", url, "--wait", "1.5", "--expect", "2", "--timeout", "0.3", "--retries", "0",
               "--confirm", "0"])
    assert rc == 1, capsys.readouterr().out
    assert all(stub.vehicle_state(s)["mode"] != 6 for s in (1, 2))
    capsys.readouterr()
    rc = main(["rtl-all", "--connect", url, "--wait", "1.5", "--expect", "2", "--passphrase", "ground test key"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "vehicle 1: ACCEPTED" in out and "vehicle 2: ACCEPTED" in out
    assert all(stub.vehicle_state(s)["mode"] == 6 for s in (1, 2))


@pytest.mark.timeout(60)
def test_monitor_takes_the_key_from_the_mission_config(make_stub, capsys, tmp_path):
    port = free_udp_port()
    make_stub(vehicles=2, speedup=5.0, ground_port=port, overrides=SIGNED)
    import json

    url = f"udpin:127.0.0.1:{port}"
    # heartbeats are visible to anyone, but the telemetry request is a command: only a signed one counts
    assert main(["monitor", "--connect", url, "--once", "--wait", "2", "--json"]) == 0
    unsigned = {r["sysid"]: r for r in json.loads(capsys.readouterr().out)}
    assert sorted(unsigned) == [1, 2] and all(r["battery_pct"] is None for r in unsigned.values())
    rc = main(["monitor", "--connect", url, "--once", "--wait", "2", "--json",
               "--config", "configs/case1.toml", "--set", SIGNED[0], "--set", SIGNED[1]])
    assert rc == 0
    signed = {r["sysid"]: r for r in json.loads(capsys.readouterr().out)}
    assert sorted(signed) == [1, 2] and all(r["battery_pct"] is not None for r in signed.values())
