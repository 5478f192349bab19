"""The control interface: JSON over UDP on ``base_port - 1`` (one request per datagram, one reply).

Requests (``{"op": ..., ...}``) and replies (always with ``"ok"``; ``"error"`` when not ok):

- ``{"op": "ping"}`` -> ``{"ok": true, "sim_time": t}``; ``{"op": "sim_time"}`` likewise
- ``{"op": "info"}`` -> vehicles, speedup, ports (autopilot/swarm per sysid, ground, control)
- ``{"op": "true_position", "vehicle": s}`` -> ``{"ok": true, "x":.., "y":.., "z":.., "t":..}`` (arena frame)
- ``{"op": "state", "vehicle": s}`` -> mode, armed, landed, dead, battery, position, velocity, home
- ``{"op": "fault", "kind": "kill|freeze|drop|deny_arm", "vehicle": s, "at": t? | "at_mission": m?,
  "duration": d?, "fraction": f?, "links": ["autopilot", "ground", "swarm"]?}`` -> ``{"ok": true, "id": n}``
  (``at``: sim seconds since the stub's start, default now; ``at_mission``: seconds after the mission start)
- ``{"op": "clear_faults", "vehicle": s?, "id": n?}`` -> ``{"ok": true, "removed": k}``
- ``{"op": "stats"}`` -> counters (radio per link, bad frames, ..., ``lockstep``: holds, held wall time)
- ``{"op": "stop"}`` -> ``{"ok": true}``, then the stub shuts down

Malformed requests get ``{"ok": false, "error": ...}``; nothing here can stop the loop by accident.
"""

from __future__ import annotations

import json
import math

from .mavlink_endpoint import send_to


def _jsonable(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


class ControlServer:
    def __init__(self, stub, sock):
        self.stub = stub
        self.sock = sock
        self.errors = 0

    def handle(self, data: bytes, addr) -> None:
        try:
            req = json.loads(data.decode("utf-8"))
            if not isinstance(req, dict):
                raise ValueError("request must be a JSON object")
            reply = self.dispatch(req)
        except Exception as exc:  # bad JSON, bad arguments: answer, never raise
            self.errors += 1
            reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        send_to(self.sock, json.dumps(_jsonable(reply)).encode(), addr)

    def dispatch(self, req: dict) -> dict:
        stub = self.stub
        op = req.get("op")
        if op in ("ping", "sim_time"):
            return {"ok": True, "sim_time": stub.sim_time()}
        if op == "info":
            return {"ok": True, "vehicles": stub.n, "speedup": stub.speedup, "ground_port": stub.ground_port,
                    "control_port": stub.control_port, "ground_url": stub.ground_dest,
                    "endpoints": {ep.sysid: {"autopilot": ep.autopilot_port, "swarm": ep.swarm_port}
                                  for ep in stub.endpoints()}}
        if op == "true_position":
            x, y, z = stub.true_position(int(req["vehicle"]))
            return {"ok": True, "x": x, "y": y, "z": z, "t": stub.sim_time()}
        if op == "state":
            return {"ok": True, **stub.vehicle_state(int(req["vehicle"]))}
        if op == "fault":
            fid = stub.inject_fault(str(req["kind"]), int(req["vehicle"]), at=req.get("at"),
                                    duration=req.get("duration"), fraction=req.get("fraction"),
                                    links=req.get("links"), at_mission=req.get("at_mission"))
            return {"ok": True, "id": fid}
        if op == "clear_faults":
            v = req.get("vehicle")
            fid = req.get("id")
            return {"ok": True, "removed": stub.clear_faults(None if v is None else int(v),
                                                             None if fid is None else int(fid))}
        if op == "stats":
            return {"ok": True, **stub.stats()}
        if op == "stop":
            stub._stop.set()
            return {"ok": True}
        raise ValueError(f"unknown op {op!r}")


def request(port: int, req: dict, host: str = "127.0.0.1", timeout: float = 2.0) -> dict:
    """Client helper: send one control request and wait for the reply."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(timeout)
        s.sendto(json.dumps(req).encode(), (host, port))
        data, _ = s.recvfrom(1 << 20)
    return json.loads(data.decode())
