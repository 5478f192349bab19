"""The ground station's view of a MAVLink link: one pymavlink connection, every vehicle on it.

``GroundLink`` owns the connection (any pymavlink URL; MAVSDK-style ``udpin://host:port`` is
accepted too) and reads whatever arrives; ``Fleet`` folds the messages into one ``VehicleView``
per autopilot sysid. ``monitor``, ``rtl-all`` and the ``sim`` orchestrator share them.

Why pymavlink and not MAVSDK here: the views need the raw ArduCopter ``custom_mode`` (MAVSDK
maps it onto PX4-style flight modes), the agents' NAMED_VALUE_INT ``MSTATE`` and the sensor
messages, and the orchestrator wants a link it can poll from its own loop without a native
callback thread. One codec, one socket, every sysid.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from pymavlink import mavutil

from swarm_mission.agent.arming import arm_refusal_reason
from swarm_mission.geo import GeoPoint

mav = mavutil.mavlink

COPTER_MODES = dict(mavutil.mode_mapping_acm)  # custom_mode number -> ArduCopter mode name

MAV_RESULT_NAMES = {value: entry.name.removeprefix("MAV_RESULT_") for value, entry in mav.enums["MAV_RESULT"].items()
                    if entry.name != "MAV_RESULT_ENUM_END"}

MISSION_STATE_NAME = "MSTATE"  # NAMED_VALUE_INT the agents send with their mission phase

GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER, what a ground station usually uses
GCS_LINK_ID = 200  # signing link id of our ground links (the stub's own ground channel uses 1)


def pymavlink_url(url: str) -> str:
    """A pymavlink connection string for ``url``: ``udpin://0.0.0.0:14550`` (MAVSDK style) becomes
    ``udpin:0.0.0.0:14550``; MAVSDK's ``udp://:14550`` means listen, i.e. ``udpin:0.0.0.0:14550``."""
    if "://" not in url:
        return url
    scheme, rest = url.split("://", 1)
    if scheme == "udp":
        scheme = "udpin"
    if scheme in ("udpin", "udpout", "tcp", "tcpin") and rest.startswith(":"):
        rest = ("0.0.0.0" if scheme in ("udpin", "tcpin") else "127.0.0.1") + rest
    return f"{scheme}:{rest}"


def mission_state_label(value: int) -> str:
    """The agents' MSTATE number as a phase name (the agent's Phase enum order), else the number."""
    try:
        from swarm_mission.agent.state_machine import Phase
    except ImportError:  # pragma: no cover - the agent package is part of the project
        return str(value)
    phases = list(Phase)
    return phases[value].value if 0 <= value < len(phases) else str(value)


@dataclass
class VehicleView:
    """What the ground has heard from one vehicle; ``None`` where nothing arrived yet."""

    sysid: int
    mode: str = "?"
    custom_mode: int | None = None
    armed: bool = False
    system_status: int | None = None
    heartbeat_wall: float | None = None  # time.monotonic() of its last HEARTBEAT
    boot_s: float | None = None  # the vehicle clock (time_boot_ms) of its latest stamped message
    lat: float | None = None
    lon: float | None = None
    alt_amsl: float | None = None
    alt_rel: float | None = None
    arena_xy: tuple[float, float] | None = None
    battery_pct: int | None = None
    voltage: float | None = None
    mission_state: str | None = None  # from the agent's MSTATE, when it reaches the ground
    last_text: str | None = None  # latest STATUSTEXT
    arm_refusal: str | None = None  # the check named by its latest "Arm: ..." / "PreArm: ..." STATUSTEXT
    detector: int | None = None  # the source detector's latest reading (SRC_DET)
    signal: float | None = None
    detected_at_boot_s: float | None = None  # vehicle clock of the first detector reading of 1
    acks: list = field(default_factory=list)  # COMMAND_ACKs: (command, result)

    def heartbeat_age(self, now: float | None = None) -> float | None:
        if self.heartbeat_wall is None:
            return None
        return (time.monotonic() if now is None else now) - self.heartbeat_wall

    def as_dict(self, now: float | None = None) -> dict:
        age = self.heartbeat_age(now)
        return {"sysid": self.sysid, "mode": self.mode, "custom_mode": self.custom_mode, "armed": self.armed,
                "lat": self.lat, "lon": self.lon, "alt_rel": self.alt_rel, "alt_amsl": self.alt_amsl,
                "arena_xy": list(self.arena_xy) if self.arena_xy else None, "battery_pct": self.battery_pct,
                "voltage": self.voltage, "heartbeat_age_s": None if age is None else round(age, 3),
                "boot_s": self.boot_s, "mission_state": self.mission_state, "last_text": self.last_text,
                "detector": self.detector, "signal": self.signal}


class Fleet:
    """Folds ground-link messages into a ``VehicleView`` per autopilot (a dispatch table by type).

    A vehicle exists once its autopilot's HEARTBEAT arrived; the agents' own heartbeats (compid
    191, autopilot INVALID) and other ground stations are not vehicles. ``frame`` (an
    ``ArenaFrame``) adds arena x/y to positions; ``detector_name``/``signal_name`` are the sensor
    message names. ``tracks`` (off unless given a dict, as ``sim`` does): every position fix
    heard, per vehicle, as (vehicle clock s, arena x, arena y) — the ground's own record of the
    flights, landing included.
    """

    def __init__(self, frame=None, signal_name: str = "SIGNAL", detector_name: str = "SRC_DET",
                 tracks: dict | None = None):
        self.frame = frame
        self.tracks = tracks
        self.signal_name = signal_name
        self.detector_name = detector_name
        self.vehicles: dict[int, VehicleView] = {}
        self.first_detection: tuple[int, float] | None = None  # (sysid, vehicle clock s)
        self.handler_errors = 0
        self._table = {
            "HEARTBEAT": self._heartbeat,
            "GLOBAL_POSITION_INT": self._global_position,
            "SYS_STATUS": self._sys_status,
            "NAMED_VALUE_INT": self._named_int,
            "NAMED_VALUE_FLOAT": self._named_float,
            "STATUSTEXT": self._statustext,
            "COMMAND_ACK": self._command_ack,
        }

    def ingest(self, msg, now: float | None = None) -> int | None:
        """Fold one message in; returns the sysid when it made a new vehicle known."""
        fn = self._table.get(msg.get_type())
        if fn is None:
            return None
        try:
            return fn(msg, time.monotonic() if now is None else now)
        except Exception:  # one odd message must not stop the ground station
            self.handler_errors += 1
            return None

    def sorted(self) -> list[VehicleView]:
        return [self.vehicles[s] for s in sorted(self.vehicles)]

    def _view(self, msg) -> VehicleView | None:
        return self.vehicles.get(msg.get_srcSystem())

    def _stamp(self, view: VehicleView, msg) -> None:
        boot = getattr(msg, "time_boot_ms", None)
        if boot is not None:
            view.boot_s = boot / 1000.0

    def _heartbeat(self, msg, now: float) -> int | None:
        if msg.autopilot == mav.MAV_AUTOPILOT_INVALID or msg.type == mav.MAV_TYPE_GCS:
            return None
        sysid = msg.get_srcSystem()
        view = self.vehicles.get(sysid)
        new = view is None
        if new:
            view = self.vehicles[sysid] = VehicleView(sysid)
        view.custom_mode = msg.custom_mode
        view.mode = COPTER_MODES.get(msg.custom_mode, f"MODE{msg.custom_mode}")
        view.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        view.system_status = msg.system_status
        view.heartbeat_wall = now
        return sysid if new else None

    def _global_position(self, msg, now: float) -> None:
        view = self._view(msg)
        if view is None:
            return
        self._stamp(view, msg)
        view.lat, view.lon = msg.lat / 1e7, msg.lon / 1e7
        view.alt_amsl, view.alt_rel = msg.alt / 1000.0, msg.relative_alt / 1000.0
        if self.frame is not None:
            x, y, _ = self.frame.geo_to_arena(GeoPoint(view.lat, view.lon, view.alt_amsl))
            view.arena_xy = (x, y)
            if self.tracks is not None and msg.time_boot_ms:
                self.tracks.setdefault(view.sysid, []).append((msg.time_boot_ms / 1000.0, float(x), float(y)))

    def _sys_status(self, msg, now: float) -> None:
        view = self._view(msg)
        if view is None:
            return
        view.battery_pct = None if msg.battery_remaining < 0 else msg.battery_remaining
        view.voltage = None if msg.voltage_battery == 65535 else msg.voltage_battery / 1000.0

    def _named_int(self, msg, now: float) -> None:
        view = self._view(msg)
        if view is None:
            return
        name = _text(msg.name)
        if name == MISSION_STATE_NAME:
            view.mission_state = mission_state_label(msg.value)
        elif name == self.detector_name:
            self._stamp(view, msg)
            view.detector = msg.value
            if msg.value and view.detected_at_boot_s is None:
                view.detected_at_boot_s = msg.time_boot_ms / 1000.0
                if self.first_detection is None or view.detected_at_boot_s < self.first_detection[1]:
                    self.first_detection = (view.sysid, view.detected_at_boot_s)

    def _named_float(self, msg, now: float) -> None:
        view = self._view(msg)
        if view is not None and _text(msg.name) == self.signal_name and math.isfinite(msg.value):
            self._stamp(view, msg)
            view.signal = msg.value

    def _statustext(self, msg, now: float) -> None:
        view = self._view(msg)
        if view is not None:
            view.last_text = _text(msg.text)
            view.arm_refusal = arm_refusal_reason(view.last_text) or view.arm_refusal

    def _command_ack(self, msg, now: float) -> None:
        view = self._view(msg)
        if view is not None:
            view.acks.append((msg.command, msg.result))


def _text(value) -> str:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    return value.rstrip("\x00")


class GroundLink:
    """One pymavlink connection as a ground station (sysid 255, compid 190 unless told otherwise).

    ``poll(timeout)`` returns every message that arrived (waiting up to ``timeout`` for the first);
    ``hello()`` sends a GCS HEARTBEAT, which an ``udpout:`` peer needs before it answers.
    """

    def __init__(self, url: str, source_system: int = GCS_SYSID, source_component: int = GCS_COMPID,
                 key: bytes | None = None, accept_unsigned: bool = False):
        """``key``: sign what we send (link id ``GCS_LINK_ID``) and drop inbound frames that are
        unsigned (unless ``accept_unsigned``), wrongly signed or replayed, as a signing GCS does."""
        self.url = pymavlink_url(url)
        try:
            self.conn = mavutil.mavlink_connection(self.url, source_system=source_system,
                                                   source_component=source_component, dialect="ardupilotmega",
                                                   robust_parsing=True, autoreconnect=True)
        except OSError as exc:
            raise OSError(f"cannot open {url}: {exc.strerror or exc}") from exc
        except Exception as exc:  # pymavlink raises plain Exceptions for unknown URL shapes
            raise OSError(f"cannot open {url}: {exc}") from exc
        self.mav = self.conn.mav
        self.verifier = None
        if key is not None:
            from swarm_mission.protocol.signing import signing_timestamp, start_signing

            self.verifier = start_signing(self.mav, key, GCS_LINK_ID, signing_timestamp(time.time()), accept_unsigned)

    def _now(self) -> int:
        from swarm_mission.protocol.signing import advance_timestamp, signing_timestamp

        now = signing_timestamp(time.time())
        advance_timestamp(self.mav, now)
        return now

    def hello(self) -> None:
        if self.verifier is not None:
            self._now()
        try:
            self.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE)
        except OSError:  # udpout to a peer not up yet: it will hear the next one
            pass

    def poll(self, timeout: float = 0.0) -> list:
        msgs = []
        if timeout > 0:
            try:
                self.conn.select(timeout)
            except (OSError, ValueError):
                time.sleep(timeout)
        for _ in range(10000):  # drain, but never forever under a flood
            try:
                msg = self.conn.recv_msg()
            except (OSError, ConnectionError):  # ECONNREFUSED for an earlier send: not fatal on UDP
                continue
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            if self.verifier is not None and not self.verifier.accepts(msg.get_msgbuf(), self._now()):
                continue
            msgs.append(msg)
        return msgs

    def set_message_interval(self, sysid: int, msg_id: int, hz: float) -> None:
        """Ask ``sysid`` to stream ``msg_id`` on this link at ``hz`` (of the vehicle's clock)."""
        interval_us = -1 if hz <= 0 else int(1e6 / hz)
        self.command_long(sysid, mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)

    def command_long(self, sysid: int, command: int, *params: float, confirmation: int = 0,
                     compid: int = 1) -> None:
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        if self.verifier is not None:
            self._now()
        try:
            self.mav.command_long_send(sysid, compid, command, confirmation, *p)
        except OSError:
            pass

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


TELEMETRY_STREAMS = (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mav.MAVLINK_MSG_ID_SYS_STATUS)


def request_telemetry(link: GroundLink, sysid: int, hz: float = 2.0) -> None:
    """Position and battery for the table (ArduCopter streams nothing on a new link until asked)."""
    for msg_id in TELEMETRY_STREAMS:
        link.set_message_interval(sysid, msg_id, hz)


class FleetWatcher:
    """Reads a link into a fleet, says hello every second (udpout peers learn our address from it)
    and asks each vehicle that has sent no position yet for telemetry, again every few seconds."""

    RETRY_S = 3.0

    def __init__(self, link: GroundLink, fleet: Fleet, rate_hz: float = 2.0):
        self.link, self.fleet, self.rate = link, fleet, rate_hz
        self.asked: dict[int, float] = {}
        self.next_hello = 0.0

    def run_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            if now >= self.next_hello:
                self.link.hello()
                self.next_hello = now + 1.0
            for view in self.fleet.sorted():
                asked = self.asked.get(view.sysid)
                if view.lat is None and (asked is None or now - asked > self.RETRY_S):
                    request_telemetry(self.link, view.sysid, self.rate)
                    self.asked[view.sysid] = now
            for msg in self.link.poll(min(0.05, max(0.0, deadline - time.monotonic()))):
                self.fleet.ingest(msg)
            if time.monotonic() >= deadline:
                return
