"""The swarm radio: loss, latency and range as configured (seeded), frames forwarded byte for byte."""

from __future__ import annotations

import socket
import struct
import threading
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl_stub.radio import Radio

PAYLOAD_TYPE = 33000


class _Sink:
    def __init__(self):
        self.data = b""

    def write(self, b):
        self.data = bytes(b)


def encoder(sysid, key=None):
    sink = _Sink()
    m = mav.MAVLink(sink, srcSystem=sysid, srcComponent=191)
    if key is not None:
        m.signing.secret_key = key
        m.signing.link_id = 1
        m.signing.timestamp = 1
        m.signing.sign_outgoing = True
    return m, sink


def tunnel_frame(m, sink, index: int, stamp: float) -> bytes:
    payload = list(struct.pack("<Id", index, stamp)) + [0] * (128 - 12)
    m.tunnel_send(0, 0, PAYLOAD_TYPE, 12, payload)
    return sink.data


class SwarmClient:
    """A raw UDP client of one vehicle's swarm-link port, collecting what arrives in a thread."""

    def __init__(self, port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.received = []  # (monotonic, bytes)
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()
        m, sink = encoder(200 + port % 50)
        m.heartbeat_send(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self.hello = sink.data

    def register(self):
        self.sock.send(self.hello)  # the stub learns our address from any valid frame

    def _run(self):
        while not self._stop:
            try:
                data = self.sock.recv(65535)
            except (socket.timeout, OSError):
                continue
            self.received.append((time.monotonic(), data))

    def tunnels(self):
        out = []
        for t, data in self.received:
            p = mav.MAVLink(None)
            for msg in p.parse_buffer(data) or []:
                if msg.get_type() == "TUNNEL":
                    index, stamp = struct.unpack("<Id", bytes(msg.payload[:12]))
                    out.append((t, index, stamp, data))
        return out

    def close(self):
        self._stop = True
        self._t.join(1)
        self.sock.close()


@pytest.mark.integration
@pytest.mark.timeout(40)
def test_delivery_rate_latency_and_range(make_stub):
    loss, latency, n = 0.3, 0.2, 400
    stub = make_stub(vehicles=3, speedup=1.0,
                     overrides=[f"radio.loss={loss}", f"radio.latency_s={latency}", "radio.range_m=50",
                                "sitl.homes=[[0, 0], [10, 0], [100, 0]]", "sitl.seed=7"])
    clients = {s: SwarmClient(stub.endpoint(s).swarm_port) for s in (1, 2, 3)}
    try:
        for c in clients.values():
            c.register()
        time.sleep(0.3)
        for c in clients.values():
            c.received.clear()
        m, sink = encoder(1)
        for i in range(n):
            clients[1].sock.send(tunnel_frame(m, sink, i, time.monotonic()))
            time.sleep(0.002)
        m3, sink3 = encoder(3)
        for i in range(50):
            clients[3].sock.send(tunnel_frame(m3, sink3, 10_000 + i, time.monotonic()))
        time.sleep(latency + 0.4)
        got2 = clients[2].tunnels()
        # delivery rate: binomial(n, 1 - loss) within 4 σ
        sd = np.sqrt(n * loss * (1 - loss))
        assert abs(len(got2) - n * (1 - loss)) < 4 * sd, len(got2)
        assert len({i for _, i, _, _ in got2}) == len(got2)  # no duplicates
        # latency: the configured one (sim = wall at speedup 1), plus a few ms of loop/OS slack
        lat = np.array([t - stamp for t, _, stamp, _ in got2])
        assert lat.min() > latency - 0.005
        assert np.median(lat) < latency + 0.02
        # out of range: vehicle 3 (100 m away, range 50 m) hears nothing, and nobody hears it
        assert clients[3].tunnels() == []
        assert [i for _, i, _, _ in clients[1].tunnels() if i >= 10_000] == []
        assert [i for _, i, _, _ in got2 if i >= 10_000] == []
        st = stub.stats()["radio"]
        assert st["1->3"]["out_of_range"] == n + 1 and st["3->2"]["out_of_range"] == 50 + 1  # + the hello
        assert st["1->2"]["delivered"] - len(got2) in (0, 1)  # + the hello heartbeat, unless lost
    finally:
        for c in clients.values():
            c.close()


@pytest.mark.integration
@pytest.mark.timeout(30)
def test_frames_forwarded_unchanged_signed_too(make_stub):
    stub = make_stub(vehicles=2, speedup=1.0, overrides=["sitl.homes=[[0, 0], [5, 0]]"])
    a, b = SwarmClient(stub.endpoint(1).swarm_port), SwarmClient(stub.endpoint(2).swarm_port)
    try:
        a.register()
        b.register()
        time.sleep(0.2)
        b.received.clear()
        m, sink = encoder(1, key=bytes(range(32)))
        sent = []
        for i in range(20):
            frame = tunnel_frame(m, sink, i, 0.0)
            assert frame[2] & mav.MAVLINK_IFLAG_SIGNED
            sent.append(frame)
            a.sock.send(frame)
        two = sent[0] + sent[1]  # two frames in one datagram arrive as one datagram, unchanged
        a.sock.send(two)
        time.sleep(0.3)
        got = [data for _, data in b.received]
        assert got == sent + [two]
    finally:
        a.close()
        b.close()


def test_radio_is_seeded_and_statistical():
    def run(seed):
        r = Radio(range_m=30.0, loss=0.25, latency_s=0.1, rng=np.random.default_rng(seed))
        pos = {1: (0.0, 0.0, 0.0), 2: (20.0, 0.0, 0.0), 3: (0.0, 40.0, 0.0)}
        for k in range(2000):
            r.transmit(1, bytes([k % 256]), k * 0.01, pos, [2, 3])
        return r, [d for d in r.due(1e9)]

    r1, d1 = run(5)
    r2, d2 = run(5)
    _, d3 = run(6)
    assert d1 == d2 and d1 != d3  # same seed, same deliveries
    st = r1.stats[(1, 2)]
    assert abs(st.delivered / st.sent - 0.75) < 4 * np.sqrt(0.25 * 0.75 / 2000)
    assert r1.stats[(1, 3)].out_of_range == 2000 and r1.stats[(1, 3)].delivered == 0
    r = Radio(range_m=float("inf"), loss=0.0, latency_s=0.25, rng=np.random.default_rng(0))
    r.transmit(1, b"x", 1.0, {1: (0, 0, 0), 2: (1e6, 0, 0)}, [2])
    assert r.due(1.2499) == [] and r.next_due() == pytest.approx(1.25)
    assert r.due(1.25) == [(2, 1, b"x", 1.0)]
