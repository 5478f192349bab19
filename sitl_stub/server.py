"""The stub: N simulated ArduCopters, the swarm radio and the ground endpoint in one select loop.

Sockets (all UDP on ``host``, default 127.0.0.1; see docs/sitl.md):

- vehicle ``s`` autopilot link: ``base_port + port_step*(s-1)``; the stub answers the last address
  that talked to it (ArduPilot SITL's serial-over-UDP), and sends nothing before someone does;
- vehicle ``s`` swarm link: that port ``+ 1``; what arrives is broadcast over the simulated radio;
- control interface: ``base_port - 1`` (JSON over UDP, see ``control.py``);
- ground endpoint: one socket on ``base_port - 2`` that sends every vehicle's traffic to
  ``ground_url`` (and to any address that has sent to it) and takes commands from anywhere.

The loop (``_serve``) is the only code that reads the wall clock; everything else runs on sim time.

Lockstep (``sitl.lockstep``, on by default; docs/sitl.md): while any vehicle's agent announces it is
inside a decision (NAMED_VALUE_INT DECIDING = 1 on its autopilot link,
``swarm_mission.protocol.decision``) the sim clock stands still — no physics, telemetry, sensor
readings, radio deliveries or fault windows advance — so planning costs no simulated time however
slow the host. Only HEARTBEATs keep flowing, every ``HOLD_HEARTBEAT_WALL_S`` of wall, so no link
watchdog mistakes a hold for a dead autopilot. A hold ends when the agent says done, when its
vehicle is killed, or after ``sitl.lockstep_timeout_s`` of wall without a refresh (``lockstep.py``).
(MAVLink signing time stamps, when ``security.sign_autopilot_link`` is set, are wall-clock by the
spec: ``_signing_now`` reads it for them, and for nothing else.)

Signing (docs/security.md): with ``security.sign_autopilot_link`` every vehicle signs its
autopilot link (link id 0) and drops unsigned or wrongly signed frames there, and — unless
``security.sign_ground_link = false`` — on its ground channel too (link id 1), like ArduPilot with
a key set. A dropped frame has no effect at all: it does not even teach the autopilot port where
to answer. The swarm radio is a medium: it forwards frames byte for byte and never verifies.
"""

from __future__ import annotations

import logging
import selectors
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from swarm_mission.config import MissionConfig
from swarm_mission.geo import arena_frame
from swarm_mission.protocol.decision import announced_state
from swarm_mission.protocol.signing import AUTOPILOT_LINK_ID, signing_timestamp
from swarm_mission.world import SignalField
from swarm_mission.world.detection import path_entry_time
from swarm_mission.world.starts import robot_starts

from . import telemetry
from .clock import SimClock, time_boot_ms
from .control import ControlServer
from .faults import FaultBook
from .gcs_mavlink import Handler, named_value_float, named_value_int
from .lockstep import Lockstep
from .mavlink_endpoint import Channel, FrameParser, StreamParser, parse_hostport, send_to, tcp_listener, udp_socket
from .radio import Radio
from .vehicle import Vehicle

log = logging.getLogger("sitl_stub")
MAX_GROUND_PEERS = 8
GROUND_LINK_ID = 1  # signing link id of each vehicle's ground channel (the autopilot link is 0)
HOLD_HEARTBEAT_WALL_S = 0.1  # while the clock is held: every vehicle's HEARTBEAT this often (wall)


# Broadcast messages of a companion computer that ArduPilot's routing forwards to the GCS and
# that ground tools read (swarm-mission monitor's mission state column).
ROUTED_TO_GROUND = frozenset({"HEARTBEAT", "NAMED_VALUE_INT", "NAMED_VALUE_FLOAT", "STATUSTEXT"})


@dataclass(frozen=True)
class Endpoint:
    sysid: int
    autopilot_port: int
    swarm_port: int
    host: str = "127.0.0.1"

    @property
    def autopilot_url(self) -> str:
        """What a pymavlink client passes to mavlink_connection()."""
        return f"udpout:{self.host}:{self.autopilot_port}"

    @property
    def swarm_url(self) -> str:
        return f"udpout:{self.host}:{self.swarm_port}"


def homes_for(config: MissionConfig, n: int) -> list[tuple[float, float]]:
    """Homes (arena x, y) of n vehicles: where the fast simulator's robots start too (``world.starts``)."""
    return robot_starts(config, n)


class SimVehicle:
    """Server-side record of one vehicle: its Vehicle, sockets, channels and seeded random streams."""

    def __init__(self, vehicle: Vehicle, ep: Endpoint, seed: int, sitl, epoch_unix_s: float, t0: float):
        self.vehicle = vehicle
        self.ep = ep
        s = vehicle.sysid
        self.gps_rng = np.random.default_rng(np.random.SeedSequence([seed, s, 1]))
        self.sensor_rng = np.random.default_rng(np.random.SeedSequence([seed, s, 2]))
        self.fault_rng = np.random.default_rng(np.random.SeedSequence([seed, s, 3]))
        self.noise_t = None
        self.noise = (0.0, 0.0)
        self.noise_geo = None
        self.noise_ned = None
        self.epoch = epoch_unix_s
        self.agent = Channel("autopilot", s, sitl.default_stream_hz, telemetry.ALL_STREAMED)
        self.ground = Channel("ground", s, sitl.ground_stream_hz, telemetry.ALL_STREAMED)
        self.ap_addr = None
        self.tcp_conn = None  # standing in for the SITL binary: its SERIAL0 TCP connection (the autopilot link)
        self.tcp_parser = StreamParser()
        self.swarm_addr = None
        self.ap_parser = FrameParser()
        self.swarm_parser = FrameParser()
        self.next_heartbeat = t0
        self.next_sensor = t0
        self.next_timesync = t0 + 1.0  # the firmware's TIMESYNC requests, every sitl.timesync_period_s
        self.timesync_answers = 0  # TIMESYNC replies (tc1 != 0) its clients sent
        self.detector_inside = False  # the source detector's state at the last physics step
        self.killed = False
        self.radio_rx_dropped = 0

    def unix_usec(self, t: float) -> int:
        return int((self.epoch + t) * 1e6)

    def boot_ms(self, t: float) -> int:
        """This autopilot's time_boot_ms at stub sim time ``t`` (each vehicle booted at its own moment)."""
        return time_boot_ms(self.vehicle.uptime(t))


class Stub:
    """N simulated vehicles + radio + ground endpoint + control interface, one thread.

    ``Stub(config, vehicles=None, speedup=None, base_port=None, ground_url=None, host="127.0.0.1",
    control=True)``; ``start()`` binds every socket and serves in a background thread, ``run()``
    serves in the calling thread, ``stop()`` ends either. Every public method is thread-safe.
    """

    def __init__(self, config: MissionConfig, vehicles: int | None = None, speedup: float | None = None,
                 base_port: int | None = None, ground_url: str | None = None, host: str = "127.0.0.1",
                 control: bool = True, epoch_unix_s: float | None = None, sysids=None, homes=None,
                 tcp_port: int | None = None, param_defaults: dict | None = None, sensors: bool = True):
        self.config = config
        sitl = config.sitl
        self.n = len(sysids) if sysids else int(vehicles or sitl.vehicles or config.mission.robots)
        if not 1 <= self.n <= 250:
            raise ValueError("vehicles must be in 1..250")
        self.sysids = [int(s) for s in sysids] if sysids else list(range(1, self.n + 1))
        if not all(1 <= s <= 250 for s in self.sysids) or len(set(self.sysids)) != self.n:
            raise ValueError("sysids must be distinct, in 1..250")
        # standing in for the SITL binary (sitl_stub/instance.py): explicit homes, SERIAL0 on TCP,
        # --defaults parameters, and no payload sensor (the binary has none; a relay adds it)
        self._homes = [tuple(map(float, h)) for h in homes] if homes else None
        self.tcp_port = tcp_port
        self.param_defaults = dict(param_defaults or {})
        self.speedup = float(speedup if speedup is not None else sitl.speedup)
        if self.speedup <= 0:
            raise ValueError("speedup must be > 0")
        self.base_port = int(base_port if base_port is not None else sitl.base_port)
        self.port_step = sitl.port_step
        if self.base_port - 2 < 1024 or self.base_port + self.port_step * (max(self.sysids) - 1) + 1 > 65535:
            raise ValueError("ports out of range for this base_port and vehicle count")
        self.host = host
        self.ground_dest = parse_hostport(sitl.ground_url if ground_url is None else ground_url)
        self.frame = arena_frame(config.geo.origin_lat, config.geo.origin_lon, config.geo.origin_alt)
        self.field = SignalField(config.world)
        self.sensor_hz = (sitl.signal_rate_hz or config.mission.sensor_rate) if sensors else 0.0
        self.faults = FaultBook(config.faults)
        self.lockstep = Lockstep(sitl.lockstep, sitl.lockstep_timeout_s)
        self._next_hold_heartbeat = 0.0
        self._wall_start: float | None = None
        self.radio = Radio(config.radio.range_m, config.radio.loss, config.radio.latency_s,
                           np.random.default_rng(np.random.SeedSequence([sitl.seed, 0, 4])))
        self.handler = Handler(self)
        security = config.security
        self.signing_key = security.key() if security.sign_autopilot_link else None
        self.sign_ground = self.signing_key is not None and security.sign_ground_link
        self.accept_unsigned = security.accept_unsigned
        self._epoch = epoch_unix_s
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._sel: selectors.BaseSelector | None = None
        self._clock: SimClock | None = None
        self._t = 0.0  # sim time of the vehicles' state
        self._want_control = control
        self.control: ControlServer | None = None
        self.ground_peers: dict = {}
        self.ground_parser = FrameParser()
        self.counters = {"ground_rx": 0, "ground_tx": 0, "ground_routed": 0, "control_rx": 0}
        self.vehicles: dict[int, SimVehicle] = {}
        self._bound = False

    # ------------------------------------------------------------- layout
    def endpoint(self, sysid: int) -> Endpoint:
        port = self.base_port + self.port_step * (sysid - 1)
        return Endpoint(sysid, port, port + 1, self.host)

    def endpoints(self) -> list[Endpoint]:
        return [self.endpoint(s) for s in self.sysids]

    @property
    def control_port(self) -> int:
        return self.base_port - 1

    @property
    def ground_port(self) -> int:
        return self.base_port - 2

    # ---------------------------------------------------------- lifecycle
    def _bind(self) -> None:
        if self._bound:
            return
        wall = time.monotonic()
        self._clock = SimClock(self.speedup, wall)
        if self.lockstep.enabled:
            self._clock.cap_at(self._tick_dt(), wall)  # the first ticks come first
        self._wall_start = wall
        epoch = time.time() if self._epoch is None else self._epoch
        self.epoch_unix_s = epoch  # SYSTEM_TIME's unix time at sim time 0
        sel = selectors.DefaultSelector()
        socks = []
        try:
            homes = self._homes or homes_for(self.config, self.n)
            if len(homes) < self.n:
                raise ValueError(f"{len(homes)} homes for {self.n} vehicles")
            for index, (ep, home) in enumerate(zip(self.endpoints(), homes)):
                v = Vehicle(ep.sysid, home, self.frame, self.config.sitl, 0.0,
                            boot_offset_s=self.config.sitl.boot_stagger_s * index)
                for name, value in self.param_defaults.items():  # --defaults: unknown names ignored, as ArduPilot
                    v.param_set(name, value)
                v.guided_default = v.p("WPNAV_SPEED") / 100.0
                sv = SimVehicle(v, ep, self.config.sitl.seed, self.config.sitl, epoch, 0.0)
                if self.signing_key is not None:
                    sv.agent.enable_signing(self.signing_key, AUTOPILOT_LINK_ID, self.accept_unsigned,
                                            self._signing_now())
                    if self.sign_ground:
                        sv.ground.enable_signing(self.signing_key, GROUND_LINK_ID, self.accept_unsigned,
                                                 self._signing_now())
                sv.ap_sock = udp_socket(self.host, ep.autopilot_port)
                socks.append(sv.ap_sock)
                sv.swarm_sock = udp_socket(self.host, ep.swarm_port)
                socks.append(sv.swarm_sock)
                sel.register(sv.ap_sock, selectors.EVENT_READ, ("ap", sv))
                sel.register(sv.swarm_sock, selectors.EVENT_READ, ("swarm", sv))
                self.vehicles[ep.sysid] = sv
            if self.tcp_port is not None:
                self.tcp_sock = tcp_listener(self.host, self.tcp_port)
                socks.append(self.tcp_sock)
                sel.register(self.tcp_sock, selectors.EVENT_READ, ("tcp_listen", self.vehicles[self.sysids[0]]))
            self.ground_sock = udp_socket(self.host, self.ground_port)
            socks.append(self.ground_sock)
            sel.register(self.ground_sock, selectors.EVENT_READ, ("ground", None))
            if self._want_control:
                self.control = ControlServer(self, udp_socket(self.host, self.control_port))
                socks.append(self.control.sock)
                sel.register(self.control.sock, selectors.EVENT_READ, ("control", None))
        except OSError:
            for s in socks:
                s.close()
            sel.close()
            self.vehicles.clear()
            raise
        self._sel = sel
        self._bound = True

    def start(self) -> "Stub":
        """Bind every socket (raises OSError if a port is taken) and serve in a daemon thread."""
        self._bind()
        self._thread = threading.Thread(target=self._serve, name="sitl-stub", daemon=True)
        self._thread.start()
        return self

    def run(self) -> None:
        """Serve in the calling thread until stop()."""
        self._bind()
        self._serve()

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout)
        self._thread = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _close(self) -> None:
        if self._sel is not None:
            for key in list(self._sel.get_map().values()):
                key.fileobj.close()
            self._sel.close()
            self._sel = None

    # -------------------------------------------------------- public API
    def sim_time(self) -> float:
        """Current sim time, seconds since start (0 before start)."""
        clock = self._clock
        return clock.sim_at(time.monotonic()) if clock is not None else 0.0

    def wait_sim(self, seconds: float, timeout: float | None = None) -> bool:
        """Block until ``seconds`` more sim time has passed (False if the wall ``timeout`` came first)."""
        end = self.sim_time() + seconds
        wall_end = None if timeout is None else time.monotonic() + timeout
        while self.sim_time() < end:
            if wall_end is not None and time.monotonic() > wall_end:
                return False
            time.sleep(min(0.01, max(0.0, (end - self.sim_time()) / self.speedup)))
        return True

    def true_position(self, sysid: int) -> tuple[float, float, float]:
        """Ground truth (arena x, y, z in metres; z above the ground/home level)."""
        with self._lock:
            return tuple(self.vehicles[sysid].vehicle.pos)

    def vehicle_state(self, sysid: int) -> dict:
        with self._lock:
            sv = self.vehicles[sysid]
            v = sv.vehicle
            return {"sysid": sysid, "t": v.t, "position": tuple(v.pos), "velocity": tuple(v.vel),
                    "home": v.home, "mode": v.mode, "armed": v.armed, "landed": v.land_complete,
                    "dead": v.dead, "battery": v.battery_remaining(),
                    "autopilot_client": sv.ap_addr, "swarm_client": sv.swarm_addr,
                    "autopilot_bad_frames": sv.ap_parser.bad_frames, "swarm_bad_frames": sv.swarm_parser.bad_frames,
                    "signing_autopilot": sv.agent.signing_summary(), "signing_ground": sv.ground.signing_summary(),
                    "uptime": v.uptime(), "boot_offset_s": v.boot_offset_s, "system_status": v.system_status,
                    "ekf_ready": v.startup.ekf_ready(v.uptime()), "guided_speed": v._limits()[0],
                    "timesync_answers": sv.timesync_answers}

    def inject_fault(self, kind: str, vehicle: int, *, at: float | None = None, duration: float | None = None,
                     fraction: float | None = None, links=None, at_mission: float | None = None) -> int:
        """Add a fault (kill | freeze | drop | deny_arm) from sim time ``at`` (default: now), or
        ``at_mission`` seconds after the swarm's mission start; returns its id."""
        with self._lock:
            if vehicle not in self.vehicles and self._bound:
                raise ValueError(f"no vehicle with sysid {vehicle}")
            if at_mission is not None:
                if at is not None:
                    raise ValueError("give at or at_mission, not both")
                fid = self.faults.add_at_mission(kind, vehicle, float(at_mission), duration, fraction, links)
                self._apply_kills(self.sim_time())
                return fid
            start = self.sim_time() if at is None else float(at)
            fault = self.faults.add(kind, vehicle, start, duration, fraction, links)
            self._apply_kills(self.sim_time())
            return fault.id

    def clear_faults(self, vehicle: int | None = None, fault_id: int | None = None) -> int:
        with self._lock:
            return self.faults.clear(vehicle, fault_id)

    def set_speedup(self, speedup: float) -> None:
        with self._lock:
            self._clock.set_speedup(speedup, time.monotonic())
            self.speedup = float(speedup)

    def lockstep_stats(self) -> dict:
        """The lockstep's state and counters (held wall time includes a hold in progress)."""
        with self._lock:
            wall = time.monotonic()
            ls = self.lockstep
            return {"enabled": ls.enabled, "timeout_s": ls.timeout_s, "held": ls.held, "holding": sorted(ls.holds),
                    **ls.stats.as_dict(), "held_wall_s": ls.held_wall_s(wall),
                    "wall_s": wall - self._wall_start if self._wall_start is not None else 0.0,
                    "mission_start": ls.first_decision_sim}

    def stats(self) -> dict:
        with self._lock:
            return {"sim_time": self.sim_time(), "speedup": self.speedup, "vehicles": self.n,
                    "epoch_unix_s": getattr(self, "epoch_unix_s", None),
                    "lockstep": self.lockstep_stats(), "faults_waiting": self.faults.waiting(),
                    "radio": self.radio.stats_dict(), "radio_pending": self.radio.pending(),
                    "ground_bad_frames": self.ground_parser.bad_frames, "handler_errors": self.handler.errors,
                    **self.counters,
                    "per_vehicle": {s: {"ap_tx": sv.agent.tx, "ap_rx": sv.agent.rx, "ground_tx": sv.ground.tx,
                                        "ground_rx": sv.ground.rx, "ap_bad": sv.ap_parser.bad_frames,
                                        "swarm_bad": sv.swarm_parser.bad_frames,
                                        "radio_rx_dropped": sv.radio_rx_dropped,
                                        "boot_offset_s": sv.vehicle.boot_offset_s,
                                        "timesync_answers": sv.timesync_answers,
                                        "signing_autopilot": sv.agent.signing_summary(),
                                        "signing_ground": sv.ground.signing_summary()}
                                    for s, sv in self.vehicles.items()},
                    "faults": [f.as_dict() for f in self.faults.all()]}

    # ------------------------------------------------ hooks for Handler
    def now(self, sv) -> float:
        return sv.vehicle.t

    def arm_denied(self, sysid: int) -> bool:
        return self.faults.arm_denied(sysid, self._fault_time())

    def param_changed(self, sv, name: str) -> None:
        pass

    # --------------------------------------------------------- sending
    @staticmethod
    def _signing_now() -> int:
        """The signing clock: wall time as a MAVLink time stamp (the spec's; sim time runs faster)."""
        return signing_timestamp(time.time())

    def _fault_time(self) -> float:
        """Sim time for fault windows: now, not the last tick (a fault injected just now applies at once)."""
        return max(self._t, self.sim_time())

    def _link_blocked(self, sv, link: str) -> bool:
        t = self._fault_time()
        if self.faults.silenced(sv.vehicle.sysid, link, t):
            return True
        frac = self.faults.drop_fraction(sv.vehicle.sysid, link, t)
        return frac > 0 and sv.fault_rng.random() < frac

    def send(self, sv, chan: Channel, msg) -> None:
        """Pack ``msg`` on ``chan``'s codec and send it to that link's destination(s)."""
        if sv.vehicle.dead:
            return
        if chan is sv.agent:
            if sv.tcp_conn is not None:
                data = chan.enc.pack(msg, self._signing_now() if chan.verifier is not None else 0)
                if not self._link_blocked(sv, "autopilot") and self._tcp_send(sv, data):
                    chan.tx += 1
                return
            if sv.ap_addr is None:
                return
            data = chan.enc.pack(msg, self._signing_now() if chan.verifier is not None else 0)
            if not self._link_blocked(sv, "autopilot") and send_to(sv.ap_sock, data, sv.ap_addr):
                chan.tx += 1
        else:
            data = chan.enc.pack(msg, self._signing_now() if chan.verifier is not None else 0)
            if self._link_blocked(sv, "ground"):
                return
            for addr in self._ground_destinations():
                if send_to(self.ground_sock, data, addr):
                    chan.tx += 1
                    self.counters["ground_tx"] += 1

    def _ground_destinations(self) -> list:
        dests = list(self.ground_peers)
        if self.ground_dest is not None and self.ground_dest not in self.ground_peers:
            dests.append(self.ground_dest)
        return dests

    def _route_to_ground(self, sv, msgs) -> None:
        """ArduPilot's MAVLink routing, the part clients rely on: a broadcast message from another
        component of this system on the autopilot link (the companion's heartbeat, its NAMED_VALUE
        mission state, its STATUSTEXT) is forwarded, frame unchanged, to the ground channel."""
        if self._link_blocked(sv, "ground"):
            return
        frames = [bytes(m.get_msgbuf()) for m in msgs
                  if m.get_srcSystem() == sv.vehicle.sysid and m.get_srcComponent() != 1
                  and getattr(m, "target_system", 0) == 0 and m.get_type() in ROUTED_TO_GROUND]
        if not frames:
            return
        data = b"".join(frames)
        for addr in self._ground_destinations():
            if send_to(self.ground_sock, data, addr):
                self.counters["ground_routed"] += len(frames)

    def _send_both(self, sv, build) -> None:
        for chan in (sv.agent, sv.ground):
            msg = build(chan.enc)
            if msg is not None:
                self.send(sv, chan, msg)

    # ------------------------------------------------------------ loop
    def _apply_kills(self, t: float) -> None:
        for sv in self.vehicles.values():
            if not sv.killed and self.faults.killed(sv.vehicle.sysid, t):
                sv.killed = True
                sv.vehicle.kill()
                log.info("vehicle %d killed at t=%.2f", sv.vehicle.sysid, t)
                if sv.vehicle.sysid in self.lockstep.holds:
                    self.lockstep.vehicle_dead(sv.vehicle.sysid, time.monotonic(), t)
                    log.info("lockstep: vehicle %d's hold released (vehicle dead)", sv.vehicle.sysid)
                    self._apply_clock(time.monotonic())

    # ------------------------------------------------------------ lockstep
    def _apply_clock(self, wall: float) -> None:
        """Hold or resume the sim clock as the lockstep's holds say."""
        if self._clock is None:
            return
        if self.lockstep.held and not self._clock.held:
            self._clock.hold(wall)
        elif not self.lockstep.held and self._clock.held:
            self._clock.resume(wall)

    def _decision_announced(self, sv, deciding: bool, stamp_ms: int) -> None:
        """Vehicle ``sv``'s agent says it is inside a decision, or done."""
        if not deciding and self._sel is not None:
            # the agent broadcast its plan before saying done, but on another socket: take those frames
            # first, so they leave on the radio at the held instant, as the agent meant
            self._drain_swarm(sv)
        wall = time.monotonic()
        sim = self.sim_time()
        stamp = stamp_ms / 1000.0 - sv.vehicle.boot_offset_s  # its boot clock -> the stub's sim time
        plausible = 0.0 <= stamp <= sim + 0.5  # the stub's own clock, as the agent read it
        started = self.lockstep.first_decision_sim is not None
        self.lockstep.announced(sv.vehicle.sysid, deciding, wall, sim, stamp if plausible else None)
        if not started and self.lockstep.first_decision_sim is not None:
            t0 = self.lockstep.first_decision_sim
            scheduled = self.faults.start_mission(t0)
            log.info("mission start at t=%.3f (vehicle %d's first decision)%s", t0, sv.vehicle.sysid,
                     f"; {len(scheduled)} mission-time faults scheduled" if scheduled else "")
            self._apply_kills(sim)
        self._apply_clock(wall)

    def _drain_swarm(self, sv) -> None:
        self._drain(sv.swarm_sock, lambda data, addr: self._from_swarm_client(sv, data, addr))

    def _lockstep_upkeep(self, wall: float) -> None:
        """Release silent agents' holds; keep heartbeats flowing while the clock is held."""
        if not self.lockstep.holds:
            return
        for sysid in self.lockstep.expire(wall, self.sim_time()):
            log.warning("lockstep: vehicle %d's agent silent for %.1f s of wall inside a decision: hold released",
                        sysid, self.lockstep.timeout_s)
        self._apply_clock(wall)
        if self._clock.held and wall >= self._next_hold_heartbeat:
            self._next_hold_heartbeat = wall + HOLD_HEARTBEAT_WALL_S
            t = self._t
            for sv in self.vehicles.values():
                if not sv.vehicle.dead:
                    self._send_both(sv, lambda enc: telemetry.heartbeat(sv, enc, t))

    def _tick(self, t: float) -> None:
        """Advance the world to sim time ``t`` and send whatever is due."""
        self._apply_kills(t)
        for sv in self.vehicles.values():
            sv.vehicle.step(t)
        self._t = t
        for sv in self.vehicles.values():
            self._flush_outbox(sv, t)
            if sv.vehicle.dead:
                continue
            self._detect_entry(sv)
            if t >= sv.next_heartbeat:
                sv.next_heartbeat = max(sv.next_heartbeat + 1.0, t - 0.5)
                self._send_both(sv, lambda enc: telemetry.heartbeat(sv, enc, t))
            for chan in (sv.agent, sv.ground):
                for msgid in chan.due(t):
                    msg = telemetry.build(msgid, sv, chan.enc, t)
                    if msg is not None:
                        self.send(sv, chan, msg)
            period = self.config.sitl.timesync_period_s
            if period > 0 and t >= sv.next_timesync:
                sv.next_timesync = max(sv.next_timesync + period, t)
                ns = int(sv.vehicle.uptime(t) * 1e9)  # the firmware's request: tc1 = 0, ts1 = its clock
                self._send_both(sv, lambda enc: enc.timesync_encode(0, ns))
            if self.sensor_hz > 0 and t >= sv.next_sensor:
                sv.next_sensor = max(sv.next_sensor + 1.0 / self.sensor_hz, t - 0.5 / self.sensor_hz)
                self._sense(sv, t)
        self._deliver_radio(t)

    def _sense(self, sv, t: float) -> None:
        v = sv.vehicle
        xy = (v.pos[0], v.pos[1])
        value = self.field.sample(xy, sv.sensor_rng)
        detected = 1 if self.field.within_detection(xy) else 0
        sitl = self.config.sitl
        up = v.uptime(t)
        self._send_both(sv, lambda enc: named_value_float(enc, up, sitl.signal_name, value))
        self._send_both(sv, lambda enc: named_value_int(enc, up, sitl.detector_name, detected))

    def _detect_entry(self, sv) -> None:
        """The source detector watches the true position continuously, like the fast simulator's ε
        test along a leg: at every physics step the path flown since the last one (the vehicle's
        sub-step trace) is tested against the ε-disk, and an entry is reported at once as
        SRC_DET = 1 stamped with the instant of entry. While inside, ``_sense`` keeps reporting 1 at
        the sensor rate. (At 0.1 m/s and 1 Hz the disk's 10 cm diameter can be crossed between two
        sensor ticks: a detector polled only at the sensor rate missed such passes.)"""
        v = sv.vehicle
        world = self.config.world
        entered = None
        if not sv.detector_inside:
            entered = path_entry_time(v.trace, world.source, world.detection_radius)
        sv.detector_inside = self.field.within_detection((v.pos[0], v.pos[1]))
        if entered is not None:
            name = self.config.sitl.detector_name
            up = v.uptime(entered)
            self._send_both(sv, lambda enc: named_value_int(enc, up, name, 1))

    def _flush_outbox(self, sv, t: float) -> None:
        box = sv.vehicle.outbox
        while box:
            item = box.pop(0)
            if item[0] == "heartbeat":
                self._send_both(sv, lambda enc: telemetry.heartbeat(sv, enc, t))
            elif item[0] == "statustext":
                _, sev, text = item
                self._send_both(sv, lambda enc: enc.statustext_encode(sev, text.encode()[:50]))

    def _deliver_radio(self, t: float) -> None:
        for receiver, sender, data, _t_sent in self.radio.due(t):
            rv = self.vehicles.get(receiver)
            if rv is None or rv.swarm_addr is None or rv.vehicle.dead or self._link_blocked(rv, "swarm"):
                if rv is not None:
                    rv.radio_rx_dropped += 1
                continue
            send_to(rv.swarm_sock, data, rv.swarm_addr)

    def _tick_dt(self) -> float:
        """Sim seconds between ticks. Lockstep: the physics step itself, whatever the speedup (the
        clock waits for the loop: sitl.physics_hz fixes the world's granularity, the host only the
        achieved speed). Without: one tick per physics step, but at most one per 5 ms of wall."""
        physics = 1.0 / self.config.sitl.physics_hz
        return physics if self.lockstep.enabled else max(physics, 0.005 * self.speedup)

    def _serve(self) -> None:
        # One tick (physics + due messages for every vehicle) per tick_dt of sim time; radio
        # deliveries are served on their own due times. Under lockstep sim time is capped one step
        # past the next tick until that tick has been computed.
        tick_dt = self._tick_dt()
        next_tick = 0.0
        try:
            while not self._stop.is_set():
                with self._lock:
                    self._lockstep_upkeep(time.monotonic())
                t = self._clock.sim_at(time.monotonic())
                with self._lock:
                    if t >= next_tick:
                        self._tick(t)
                        tick_dt = self._tick_dt()
                        next_tick = max(next_tick + tick_dt, t)
                        if self.lockstep.enabled:  # a tick up to one step late loses nothing; later, the clock waits
                            self._clock.cap_at(next_tick + tick_dt, time.monotonic())
                    self._deliver_radio(t)
                    nxt = next_tick
                    nd = self.radio.next_due()
                    if nd is not None:
                        nxt = min(nxt, nd)
                wait = self._clock.wall_at(nxt) - time.monotonic()
                # epoll counts whole milliseconds (a 0.2 ms wait sleeps 1 ms): a tick due sooner than
                # half of one is served without sleeping, or a 50 Hz world could not run faster than ~20x
                timeout = 0.0 if wait < 0.0005 else min(0.05, wait)
                for key, _ in self._sel.select(timeout):
                    self._readable(key)
        except Exception:
            log.exception("sitl_stub loop crashed")
            raise
        finally:
            self._close()

    def _tcp_send(self, sv, data: bytes) -> bool:
        try:
            sv.tcp_conn.sendall(data)
            return True
        except OSError:  # the client went away (or stalled for the send timeout): drop the connection
            self._tcp_close(sv)
            return False

    def _tcp_close(self, sv) -> None:
        conn, sv.tcp_conn = sv.tcp_conn, None
        if conn is None:
            return
        try:
            if self._sel is not None:
                self._sel.unregister(conn)
        except (KeyError, ValueError):
            pass
        conn.close()

    def _tcp_accept(self, sv) -> None:
        """SERIAL0 over TCP, as the SITL binary: the newest connection is the autopilot link."""
        try:
            conn, _addr = self.tcp_sock.accept()
        except (BlockingIOError, OSError):
            return
        with self._lock:
            self._tcp_close(sv)
            conn.settimeout(0.5)  # reads only when readable; a send may wait this long for a slow reader
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sv.tcp_conn, sv.tcp_parser = conn, StreamParser()
            self._sel.register(conn, selectors.EVENT_READ, ("tcp", sv))

    def _tcp_readable(self, sv, conn) -> None:
        try:
            data = conn.recv(65536)
        except (BlockingIOError, InterruptedError, socket.timeout):
            return
        except OSError:
            data = b""
        with self._lock:
            if not data:
                if sv.tcp_conn is conn:
                    self._tcp_close(sv)
                return
            self._autopilot_msgs(sv, sv.tcp_parser.parse(data), None)

    def _readable(self, key) -> None:
        kind, sv = key.data
        if kind == "tcp_listen":
            return self._tcp_accept(sv)
        if kind == "tcp":
            return self._tcp_readable(sv, key.fileobj)

        def handle(data, addr):
            with self._lock:
                if kind == "ap":
                    self._from_autopilot_client(sv, data, addr)
                elif kind == "swarm":
                    self._from_swarm_client(sv, data, addr)
                elif kind == "ground":
                    self._from_ground(data, addr)
                else:
                    self.counters["control_rx"] += 1
                    self.control.handle(data, addr)

        self._drain(key.fileobj, handle)

    @staticmethod
    def _drain(sock, handle) -> None:
        """Hand each waiting datagram to ``handle(data, addr)``; at most 256, so the clock advances under a flood."""
        for _ in range(256):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ECONNREFUSED reported for an earlier send
                continue
            handle(data, addr)

    def _from_autopilot_client(self, sv, data: bytes, addr) -> None:
        if sv.vehicle.dead:
            return
        self._autopilot_msgs(sv, sv.ap_parser.parse(data), addr)

    def _autopilot_msgs(self, sv, msgs, addr) -> None:
        """What the autopilot link brought (a UDP datagram from ``addr``, or TCP bytes: ``addr`` None)."""
        if sv.vehicle.dead:
            return
        if sv.agent.verifier is not None and msgs:  # signing: frames that fail it do nothing at all
            now = self._signing_now()
            msgs = [m for m in msgs if sv.agent.admit(m, now)]
        if not msgs:
            return
        if addr is not None:
            sv.ap_addr = addr  # udpin: answer whoever talked last
        if self._link_blocked(sv, "autopilot"):
            return
        for msg in msgs:
            sv.agent.rx += 1
            self.handler.handle(sv, sv.agent, msg)
            if msg.get_type() == "NAMED_VALUE_INT" and msg.get_srcSystem() == sv.vehicle.sysid:
                deciding = announced_state(msg.name, msg.value)
                if deciding is not None:
                    self._decision_announced(sv, deciding, msg.time_boot_ms)
        self._route_to_ground(sv, msgs)
        self._flush_outbox(sv, self._t)

    def _from_swarm_client(self, sv, data: bytes, addr) -> None:
        if sv.vehicle.dead:
            return
        msgs = sv.swarm_parser.parse(data)
        if not msgs:
            return
        sv.swarm_addr = addr
        if self._link_blocked(sv, "swarm"):
            return
        raw = b"".join(bytes(m.get_msgbuf()) for m in msgs)  # the frames exactly as received
        positions = {s: tuple(o.vehicle.pos) for s, o in self.vehicles.items()}
        alive = [s for s, o in self.vehicles.items() if not o.vehicle.dead and s != sv.vehicle.sysid]
        t_now = max(self._t, self.sim_time())  # latency counts from arrival, not from the last tick
        self.radio.transmit(sv.vehicle.sysid, raw, t_now, positions, alive)

    def _from_ground(self, data: bytes, addr) -> None:
        msgs = self.ground_parser.parse(data)
        if not msgs:
            return
        self.counters["ground_rx"] += 1
        if addr != self.ground_dest and addr not in self.ground_peers and len(self.ground_peers) < MAX_GROUND_PEERS:
            self.ground_peers[addr] = True
        for msg in msgs:
            target = getattr(msg, "target_system", 0)
            targets = self.vehicles.values() if not target else \
                ([self.vehicles[target]] if target in self.vehicles else [])
            for sv in targets:
                if sv.vehicle.dead or self._link_blocked(sv, "ground"):
                    continue
                if sv.ground.verifier is not None and not sv.ground.admit(msg, self._signing_now()):
                    continue  # each vehicle judges for itself (its own streams), as separate autopilots do
                sv.ground.rx += 1
                self.handler.handle(sv, sv.ground, msg)
                self._flush_outbox(sv, self._t)


__all__ = ["Endpoint", "Stub", "homes_for", "mav"]
