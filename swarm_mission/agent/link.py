"""MAVLink links of one agent, on asyncio: the only module that opens pymavlink connections.

``MavlinkConnection`` wraps ``mavutil.mavlink_connection(url)`` (pymavlink's URL spellings:
``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, ``/dev/ttyUSB0,57600``, ...) and
reads it without blocking: the socket's fd is watched with ``loop.add_reader`` (one fd per link,
no thread per agent, so many agents share one event loop), or polled where there is no fd.
Inbound messages go through a dispatch table: a failing handler is logged and skipped
(skybrush-server's rule), never allowed to take the link down; garbage is counted and dropped.

``AutopilotLink`` adds what talking to one autopilot needs: wait for its HEARTBEAT, ignore
every other system, stream requests (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM as a fallback),
our own heartbeat as an onboard computer, and commands whose COMMAND_ACK matcher is armed before
the first send, re-sent (confirmation + 1) on a timeout, and failed as ``CommandRejected``
(with the MAV_RESULT) or ``CommandTimeout``.

Timeouts here are wall-clock (``loop.time()``): they are about the link, not the mission.

MAVLink 2 signing (docs/security.md): ``enable_signing`` makes the codec sign what it sends and
runs every inbound frame — the whole raw frame, ``msg.get_msgbuf()`` — through a
``SignatureVerifier`` before the dispatch table sees it; a frame it rejects (unsigned, wrongly
signed, replayed, a stale new stream) is dropped and counted there. The signing clock is the
wall clock (``time.time``, the shell's edge), read per frame.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Callable

# TUNNEL (#385) and the agent's other traffic are MAVLink 2 only: make pymavlink speak v2 from the
# first byte it sends (it would otherwise start in v1 and only switch on hearing v2).
os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

mavutil.set_dialect("ardupilotmega")
mav = mavutil.mavlink

from swarm_mission.agent import handoff  # noqa: E402
from swarm_mission.agent.arming import autopilot_ready, position_estimate_ready  # noqa: E402
from swarm_mission.protocol.framing import drop_partial_frame  # noqa: E402
from swarm_mission.protocol.signing import (ACCEPTING, AUTOPILOT_LINK_ID, SignatureVerifier,  # noqa: E402
                                            advance_timestamp, signing_timestamp, start_signing, verifier_summary)

log = logging.getLogger("swarm_mission.agent.link")

MAX_DRAIN = 512  # messages handled per readable event before yielding to the loop


class ConnectError(Exception):
    """The vehicle could not be reached (bad URL, no heartbeat in time)."""


class CommandError(Exception):
    def __init__(self, command: int, message: str):
        self.command = command
        super().__init__(message)


class CommandRejected(CommandError):
    """The autopilot answered with a MAV_RESULT other than ACCEPTED (``result``, ``result_name``)."""

    def __init__(self, command: int, result: int):
        self.result = result
        self.result_name = mav.enums["MAV_RESULT"][result].name if result in mav.enums["MAV_RESULT"] else str(result)
        super().__init__(command, f"{command_name(command)} rejected: {self.result_name}")


class ArmRefused(CommandRejected):
    """One ARM refused by the pre-arm checks (MAV_RESULT_FAILED / TEMPORARILY_REJECTED), with when
    the attempt began (``attempt_s``, before its wait for the position estimate) and when it was
    refused (``refused_s``), on the autopilot's clock. Whether to try again is the core's
    (``AgentCore``: ``ArmRefused`` -> ``RetryArm`` or the state machine's CommandRejected)."""

    def __init__(self, result: int, attempt_s: float, refused_s: float):
        super().__init__(mav.MAV_CMD_COMPONENT_ARM_DISARM, result)
        self.attempt_s, self.refused_s = attempt_s, refused_s


class CommandTimeout(CommandError):
    def __init__(self, command: int, attempts: int):
        self.attempts = attempts
        super().__init__(command, f"{command_name(command)}: no COMMAND_ACK after {attempts} attempts")


def command_name(command: int) -> str:
    entry = mav.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"command {command}"


@dataclass
class LinkCounters:
    rx: int = 0  # messages decoded
    tx: int = 0
    bad_data: int = 0  # bytes that did not form a valid frame (pymavlink's BAD_DATA)
    recv_errors: int = 0  # exceptions from the parser / socket
    other_systems: int = 0  # ignored: not from the system this link serves
    handler_errors: int = 0
    send_errors: int = 0

    def as_dict(self) -> dict:
        return dict(vars(self))


Handler = Callable[[object], None]


class MavlinkConnection:
    """One pymavlink connection read from the asyncio loop; inbound messages to ``dispatch``."""

    def __init__(self, url: str, source_system: int, source_component: int, name: str = "link",
                 clock: Callable[[], float] = time.time):
        self.url = url
        self.name = name
        self.clock = clock  # wall clock (unix s) for signing time stamps
        self.verifier: SignatureVerifier | None = None  # set by enable_signing
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=source_system,
                                                   source_component=source_component)
        except Exception as exc:  # pymavlink raises many kinds (ValueError, OSError, SerialException)
            raise ConnectError(f"cannot open {url!r}: {exc}") from exc
        self.mav = self.conn.mav
        self.counters = LinkCounters()
        self.table: dict[str, list[Handler]] = defaultdict(list)
        self.accept: Callable[[object], bool] = lambda msg: True  # source filter
        self._readable = asyncio.Event()
        self._fd = getattr(self.conn, "fd", None)
        self._datagrams = isinstance(self.conn, mavutil.mavudp)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._closed = False

    def enable_signing(self, key: bytes, link_id: int, accept_unsigned: bool = False) -> None:
        """Sign outgoing frames with ``key`` as ``link_id``; verify every inbound frame before dispatch."""
        self.verifier = start_signing(self.mav, key, link_id, signing_timestamp(self.clock()), accept_unsigned)

    def signing_summary(self) -> dict | None:
        """The verifier's counters (accepted, unsigned, bad_signature, replay, ...), None when unsigned."""
        return verifier_summary(self.verifier)

    def on(self, msg_type: str, handler: Handler) -> None:
        """Register ``handler`` for messages of ``msg_type`` (e.g. "HEARTBEAT"; "*" for all)."""
        self.table[msg_type].append(handler)

    def off(self, msg_type: str, handler: Handler) -> None:
        try:
            self.table[msg_type].remove(handler)
        except ValueError:
            pass

    def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        if self._fd is not None:
            try:
                self._loop.add_reader(self._fd, self._readable.set)
            except (ValueError, OSError, NotImplementedError):
                self._fd = None

    async def receive_forever(self) -> None:
        """The receive task: wait until readable (or poll), drain, repeat."""
        while not self._closed:
            if self._fd is not None:
                await self._readable.wait()
                self._readable.clear()
            else:
                await asyncio.sleep(0.005)
            self.drain()
            await asyncio.sleep(0)

    def drain(self) -> int:
        handled = 0
        while handled < MAX_DRAIN and not self._closed:
            try:
                msgs = self._read()
            except Exception:  # a parser or socket error: count it and carry on with the next read
                self.counters.recv_errors += 1
                log.debug("%s: receive error", self.name, exc_info=True)
                handled += 1  # a read that keeps failing must not hold the event loop forever
                continue
            if msgs is None:
                break
            handled += self.handle(msgs)
        if handled >= MAX_DRAIN:
            self._readable.set()  # more may be waiting: come back after others had their turn
        return handled

    def handle(self, msgs) -> int:
        """Inbound messages: count, verify (when signing), filter by source, dispatch; how many."""
        verifier = self.verifier
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.counters.bad_data += 1
                continue
            self.counters.rx += 1
            if verifier is not None and verifier.check(msg.get_msgbuf(), signing_timestamp(self.clock())) \
                    not in ACCEPTING:
                continue  # counted by the verifier
            if not self.accept(msg):
                self.counters.other_systems += 1
                continue
            self.dispatch(msg)
        return len(msgs)

    def feed_datagram(self, data: bytes) -> int:
        """One UDP datagram through the whole inbound path (parser, verifier, filter, dispatch), as
        ``drain`` does for what the socket delivers; the number of messages. Never raises."""
        try:
            msgs = self.parse_datagram(data)
        except Exception:
            self.counters.recv_errors += 1
            log.debug("%s: receive error", self.name, exc_info=True)
            return 0
        return self.handle(msgs)

    def _read(self) -> list | None:
        """The messages of one read; None when nothing is waiting."""
        if not self._datagrams:  # a byte stream (serial, TCP): frames may span reads
            msg = self.conn.recv_msg()
            return None if msg is None else [msg]
        data = self.conn.recv()
        if not data:
            return None
        return self.parse_datagram(data)

    def parse_datagram(self, data: bytes) -> list:
        """The messages of one datagram (BAD_DATA included), parsed alone."""
        # One datagram holds whole frames: parse it alone (protocol/framing.py says why).
        try:
            msgs = self.mav.parse_buffer(data) or []
        finally:
            if drop_partial_frame(self.mav):
                self.counters.bad_data += 1
        return msgs

    def dispatch(self, msg) -> None:
        for handler in (*self.table.get(msg.get_type(), ()), *self.table.get("*", ())):
            try:
                handler(msg)
            except Exception:
                self.counters.handler_errors += 1
                log.exception("%s: handler for %s failed", self.name, msg.get_type())

    def send(self, msg) -> bool:
        if self._closed:
            return False
        try:
            if self.verifier is not None:
                advance_timestamp(self.mav, signing_timestamp(self.clock()))
            self.mav.send(msg)
        except Exception:
            self.counters.send_errors += 1
            log.debug("%s: send failed", self.name, exc_info=True)
            return False
        self.counters.tx += 1
        return True

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._readable.set()
        if self._loop is not None and self._fd is not None:
            try:
                self._loop.remove_reader(self._fd)
            except Exception:
                pass
        try:
            self.conn.close()
        except Exception:
            pass


def mode_name(heartbeat) -> str:
    """Upper-case flight mode name of an ArduPilot heartbeat (GUIDED, RTL, LAND, ...)."""
    try:
        return mavutil.mode_string_v10(heartbeat).upper()
    except Exception:
        return f"MODE({getattr(heartbeat, 'custom_mode', '?')})"


def mode_number(mav_type: int, name: str) -> int:
    mapping = mavutil.mode_mapping_byname(mav_type) or mavutil.mode_mapping_acm
    if name not in mapping:
        raise ValueError(f"mode {name} unknown for vehicle type {mav_type}")
    return mapping[name]


@dataclass
class _AckWaiter:
    command: int
    future: asyncio.Future
    in_progress: bool = False


@dataclass
class CommandStats:
    sent: int = 0
    accepted: int = 0
    rejected: int = 0
    timed_out: int = 0
    retries: int = 0
    rejections: list = field(default_factory=list)  # (command name, result name)


class ClockRate:
    """How fast the autopilot's clock runs against ours (sim seconds per wall second under the
    stub's speedup, 1 on a real vehicle), from its ``time_boot_ms`` stamps and our arrival times.

    The rate is measured over windows of at least ``window_s`` of wall time, from the newest
    stamp seen; messages stamped a little earlier than the newest (one datagram's messages are
    not in stamp order) are skipped; a stamp far behind the window's start (a reboot, a wrap)
    starts a new window. 1.0 until the first window is complete."""

    REBOOT_MS = 10_000  # a stamp this far behind the window's start: the clock started again

    def __init__(self, window_s: float = 1.0):
        self.window_s = window_s
        self.rate = 1.0
        self._start: tuple[float, int] | None = None
        self._newest = -1

    def observe(self, wall_s: float, boot_ms: int) -> None:
        if self._start is None or boot_ms < self._start[1] - self.REBOOT_MS or wall_s < self._start[0]:
            self._start = (wall_s, boot_ms)
            self._newest = boot_ms
            return
        if boot_ms <= self._newest:
            return
        self._newest = boot_ms
        span = wall_s - self._start[0]
        if span >= self.window_s:
            measured = (boot_ms - self._start[1]) / 1000.0 / span
            self.rate = min(max(measured, 0.01), 10_000.0)
            self._start = (wall_s, boot_ms)


class AutopilotLink:
    """The agent's link to its own autopilot (system ``sysid``, component 1)."""

    def __init__(self, url: str, sysid: int, compid: int = mav.MAV_COMP_ID_ONBOARD_COMPUTER,
                 command_timeout_s: float = 3.0, command_retries: int = 2, key: bytes | None = None,
                 accept_unsigned: bool = False):
        self.sysid = sysid
        self.compid = compid
        self.command_timeout_s = command_timeout_s
        self.command_retries = command_retries
        self.link = MavlinkConnection(url, sysid, compid, name=f"autopilot {sysid}")
        if key is not None:  # security.sign_autopilot_link: one link, one link id
            self.link.enable_signing(key, AUTOPILOT_LINK_ID, accept_unsigned)
        self.link.accept = self._from_our_vehicle
        self.link.on("COMMAND_ACK", self._on_ack)
        self.link.on("HEARTBEAT", self._on_heartbeat)
        self.stats = CommandStats()
        self.heartbeat = None  # the vehicle's latest HEARTBEAT
        self.heartbeat_wall = -math.inf  # loop.time() it arrived
        self.last_rx_wall = -math.inf  # loop.time() of the latest message from the autopilot
        self.clock_rate = ClockRate()  # its clock against ours (the watchdog counts in its seconds)
        self.link.on("*", self._on_any)
        self.link.on("TIMESYNC", self._on_timesync)
        self.link.on("SYSTEM_TIME", self._on_system_time)
        self.link.on("EKF_STATUS_REPORT", self._on_ekf_status)
        self.boot_ms: int | None = None  # the autopilot's latest time_boot_ms
        self.boot_ms_wall = -math.inf  # loop.time() it arrived
        self.ekf_flags: int | None = None  # the latest EKF_STATUS_REPORT flags (None: never reported)
        # SYSTEM_TIME: the autopilot's unix time minus its boot time, s: maps its boot clock onto a
        # reference common to all vehicles (each has its own boot clock)
        self.unix_offset_s: float | None = None
        self.timesync_answered = 0
        self.mav_type = mav.MAV_TYPE_QUADROTOR
        self._first_heartbeat = asyncio.Event()
        self._waiters: dict[int, list[_AckWaiter]] = defaultdict(list)
        self._boot = None

    # --- inbound ------------------------------------------------------------------------------

    def _from_our_vehicle(self, msg) -> bool:
        return msg.get_srcSystem() == self.sysid

    is_autopilot_heartbeat = staticmethod(handoff.is_autopilot_heartbeat)

    def _on_any(self, msg) -> None:
        if msg.get_srcComponent() != mav.MAV_COMP_ID_AUTOPILOT1:
            return
        now = asyncio.get_running_loop().time()
        self.last_rx_wall = now
        boot = getattr(msg, "time_boot_ms", None)
        if isinstance(boot, int):
            self.clock_rate.observe(now, boot)
            if self.boot_ms is None or boot >= self.boot_ms or boot < self.boot_ms - ClockRate.REBOOT_MS:
                self.boot_ms, self.boot_ms_wall = boot, now

    def _on_timesync(self, msg) -> None:
        """Answer the autopilot's TIMESYNC request (tc1 = 0) with our clock, ts1 echoed (ArduPilot
        sends one every 10 s and estimates the companion's clock offset from the answer)."""
        if msg.tc1 == 0 and msg.get_srcComponent() == mav.MAV_COMP_ID_AUTOPILOT1:
            ours_ns = time.monotonic_ns() or 1  # tc1 = 0 would read as another request
            if self.link.send(self.link.mav.timesync_encode(ours_ns, msg.ts1)):
                self.timesync_answered += 1

    def _on_system_time(self, msg) -> None:
        if msg.time_unix_usec > 0:
            self.unix_offset_s = msg.time_unix_usec / 1e6 - msg.time_boot_ms / 1000.0

    def _on_ekf_status(self, msg) -> None:
        self.ekf_flags = int(msg.flags)

    def autopilot_s(self) -> float:
        """Now on the autopilot's clock (s): its latest stamp plus the wall since, at its clock rate."""
        now = asyncio.get_running_loop().time()
        if self.boot_ms is None:
            return (now - (self._boot or now)) * self.clock_rate.rate
        return self.boot_ms / 1000.0 + max(0.0, now - self.boot_ms_wall) * self.clock_rate.rate

    async def sleep_autopilot(self, seconds: float) -> None:
        """Wait ``seconds`` of the autopilot's clock (wall × its measured rate; 1 on a real vehicle)."""
        end = self.autopilot_s() + seconds
        while (left := end - self.autopilot_s()) > 0:
            await asyncio.sleep(min(0.25, max(0.005, left / self.clock_rate.rate)))

    async def wait_ready(self, timeout_s: float) -> bool:
        """Until the heartbeat leaves MAV_STATE_BOOT ("ArduPilot Ready": a mode set earlier reverts);
        False after ``timeout_s`` of the autopilot's clock."""
        end = self.autopilot_s() + timeout_s
        while self.heartbeat is None or not autopilot_ready(self.heartbeat.system_status):
            if self.autopilot_s() >= end:
                return False
            await self.sleep_autopilot(0.05)
        return True

    async def arm_when_ready(self, ready_wait_s: float) -> int:
        """One ARM attempt once the autopilot can: while its EKF_STATUS_REPORT (if it sends one)
        shows no position estimate, wait (at most ``ready_wait_s`` of its clock), then ARM once.
        A refusal by the pre-arm checks (MAV_RESULT_FAILED / TEMPORARILY_REJECTED) raises
        ArmRefused with the attempt's times, a moment after the ACK so that the STATUSTEXT saying
        why has come in; other errors as command_long."""
        started = self.autopilot_s()
        end = started + max(0.0, ready_wait_s)
        while (self.ekf_flags is not None and not position_estimate_ready(self.ekf_flags)
               and self.autopilot_s() < end):
            await self.sleep_autopilot(min(0.2, max(0.005, end - self.autopilot_s())))
        try:
            return await self.command_long(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, retries=0)
        except CommandRejected as exc:
            if exc.result not in (mav.MAV_RESULT_FAILED, mav.MAV_RESULT_TEMPORARILY_REJECTED):
                raise
            await asyncio.sleep(0.05)  # the STATUSTEXT saying why follows the ACK
            raise ArmRefused(exc.result, started, self.autopilot_s()) from None

    def silence(self, now_wall: float) -> tuple[float, float]:
        """(seconds of the autopilot's clock, seconds of wall) since it was last heard."""
        wall = now_wall - self.last_rx_wall
        return wall * self.clock_rate.rate, wall

    def _on_heartbeat(self, msg) -> None:
        if not self.is_autopilot_heartbeat(msg):
            return
        self.heartbeat = msg
        self.mav_type = msg.type
        self.heartbeat_wall = asyncio.get_running_loop().time()
        self._first_heartbeat.set()

    def _on_ack(self, msg) -> None:
        if msg.target_system not in (0, self.sysid) or msg.target_component not in (0, self.compid):
            return  # an answer to someone else on a shared link
        for waiter in list(self._waiters.get(msg.command, ())):
            if waiter.future.done():
                continue
            if msg.result == mav.MAV_RESULT_IN_PROGRESS:
                waiter.in_progress = True
                continue
            waiter.future.set_result(msg.result)

    # --- lifecycle ----------------------------------------------------------------------------

    def start(self) -> None:
        self._boot = asyncio.get_running_loop().time()
        self.link.start()

    async def wait_heartbeat(self, timeout_s: float) -> object:
        """Say hello (a UDP autopilot answers whoever talked last) until the vehicle's heartbeat comes."""
        loop = asyncio.get_running_loop()
        end = loop.time() + timeout_s
        while not self._first_heartbeat.is_set():
            self.send_heartbeat()
            left = end - loop.time()
            if left <= 0:
                raise ConnectError(f"no HEARTBEAT from system {self.sysid} on {self.link.url} within {timeout_s:g} s")
            try:
                await asyncio.wait_for(self._first_heartbeat.wait(), min(0.5, left))
            except asyncio.TimeoutError:
                pass
        return self.heartbeat

    def close(self) -> None:
        for waiters in self._waiters.values():
            for w in waiters:
                if not w.future.done():
                    w.future.cancel()
        self.link.close()

    # --- outbound -----------------------------------------------------------------------------

    def uptime_ms(self) -> int:
        loop = asyncio.get_running_loop()
        return int((loop.time() - (self._boot or loop.time())) * 1000) & 0xFFFFFFFF

    def send_heartbeat(self) -> None:
        self.link.send(self.link.mav.heartbeat_encode(mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID,
                                                      0, 0, mav.MAV_STATE_ACTIVE))

    def send_named_int(self, name: str, value: int, stamp_ms: int | None = None) -> None:
        """NAMED_VALUE_INT stamped ``stamp_ms`` (e.g. the autopilot's own clock), else our uptime."""
        stamp = self.uptime_ms() if stamp_ms is None else int(stamp_ms) & 0xFFFFFFFF
        self.link.send(self.link.mav.named_value_int_encode(stamp, name.encode()[:10], int(value)))

    def send_statustext(self, text: str, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        self.link.send(self.link.mav.statustext_encode(severity, text.encode("ascii", "replace")[:50]))

    def send_position_target(self, lat_e7: int, lon_e7: int, relative_alt_m: float) -> None:
        """GUIDED position target (relative altitude frame; position only, no velocity/accel/yaw)."""
        mask = (mav.POSITION_TARGET_TYPEMASK_VX_IGNORE | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
                | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE | mav.POSITION_TARGET_TYPEMASK_AX_IGNORE
                | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                | mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
        self.link.send(self.link.mav.set_position_target_global_int_encode(
            self.uptime_ms(), self.sysid, mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mask,
            lat_e7, lon_e7, float(relative_alt_m), 0, 0, 0, 0, 0, 0, 0, 0))

    async def command_long(self, command: int, *params: float, timeout_s: float | None = None,
                           retries: int | None = None) -> int:
        """Send COMMAND_LONG and wait for its ACK; MAV_RESULT_ACCEPTED or raise CommandError."""
        timeout_s = self.command_timeout_s if timeout_s is None else timeout_s
        retries = self.command_retries if retries is None else retries
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        loop = asyncio.get_running_loop()
        waiter = _AckWaiter(command, loop.create_future())
        self._waiters[command].append(waiter)  # armed before the first send: a fast ACK is not missed
        try:
            for attempt in range(retries + 1):
                if attempt:
                    self.stats.retries += 1
                self.stats.sent += 1
                self.link.send(self.link.mav.command_long_encode(self.sysid, mav.MAV_COMP_ID_AUTOPILOT1, command,
                                                                 min(attempt, 255), *p))
                while True:
                    waiter.in_progress = False
                    try:
                        result = await asyncio.wait_for(asyncio.shield(waiter.future), timeout_s)
                    except asyncio.TimeoutError:
                        if waiter.in_progress:  # the autopilot is working on it: keep waiting
                            continue
                        break
                    if result == mav.MAV_RESULT_ACCEPTED:
                        self.stats.accepted += 1
                        return result
                    error = CommandRejected(command, result)
                    self.stats.rejected += 1
                    self.stats.rejections.append((command_name(command), error.result_name))
                    raise error
            self.stats.timed_out += 1
            raise CommandTimeout(command, retries + 1)
        finally:
            self._waiters[command].remove(waiter)
            if not waiter.future.done():
                waiter.future.cancel()

    async def set_mode(self, name: str) -> int:
        return await self.command_long(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                       mode_number(self.mav_type, name))

    async def request_streams(self, rates_hz: dict[int, float]) -> str:
        """Ask for each message id at its rate; "interval" if SET_MESSAGE_INTERVAL worked, else
        "data_stream" (the REQUEST_DATA_STREAM groups, for autopilots that refuse the former)."""
        try:
            for msgid, hz in rates_hz.items():
                await self.command_long(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1e6 / hz, retries=1)
            return "interval"
        except CommandError as exc:
            log.info("system %d: SET_MESSAGE_INTERVAL failed (%s): falling back to REQUEST_DATA_STREAM",
                     self.sysid, exc)
        rate = max(1, int(round(max(rates_hz.values()))))
        for stream in (mav.MAV_DATA_STREAM_POSITION, mav.MAV_DATA_STREAM_EXTENDED_STATUS):
            self.link.send(self.link.mav.request_data_stream_encode(self.sysid, mav.MAV_COMP_ID_AUTOPILOT1, stream,
                                                                    rate, 1))
        return "data_stream"
