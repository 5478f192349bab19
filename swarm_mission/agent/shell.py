"""The mission agent's shell: links, asyncio tasks, the thread hand-off and the journal file around
the pure ``AgentCore`` (agent/core.py), which holds every mission rule.

One ``asyncio.TaskGroup`` per agent: receive (autopilot link), receive (swarm link), driver (the
core's events in order), planner (``take_decision`` in a thread so heartbeats and telemetry keep
flowing while the GP fits), tunnel send, heartbeat, watchdog, plus one short task per command in
flight. Nothing outlives the group. Inbound messages become core events; the actions the core
returns are carried out here, and nothing else is decided here.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass
from pathlib import Path

from swarm_mission.agent import core as ac
from swarm_mission.agent import handoff
from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.commands import CommandRunner
from swarm_mission.agent.journal import Journal, journal_path, replay
from swarm_mission.agent.link import AutopilotLink, ConnectError, mode_name
from swarm_mission.agent.summary import AgentSummary, add_link_counters
from swarm_mission.agent.swarm_link import SwarmLink
from swarm_mission.config import MissionConfig
from swarm_mission.mission.decision import take_decision
from swarm_mission.observe.base import NullObserver
from swarm_mission.planning.planner import plan_next_waypoint
from swarm_mission.protocol import decision, tunnel

log = logging.getLogger("swarm_mission.agent")

STARTUP_TELEMETRY_WAIT_S = 3.0  # wall: first position / landed state before judging "airborne"
HEARTBEAT_PERIOD_S = min(1.0, decision.REFRESH_PERIOD_S)  # also the DECIDING refresh while a decision lasts
SWARM_HEARTBEAT_PERIOD_S = 2.0
FOUND_REPEAT_GAP_S = 0.2
STOPPED = object()  # _unless_stopped: a stop request came first


@dataclass(frozen=True)
class AgentSpec:
    """Everything one agent needs. ``robot_index`` (1-based) is its place in the first-decision fan
    only (default: its sysid); peers are always identified by sysid. ``journal_dir`` None: no journal."""

    config: MissionConfig
    sysid: int
    autopilot_url: str
    swarm_url: str
    journal_dir: str | Path | None = None
    robot_index: int | None = None


class MissionAgent:
    def __init__(self, spec: AgentSpec, observer=None):
        self.spec = spec
        self.config = spec.config
        self.sysid = spec.sysid
        self.observer = observer or NullObserver()
        self.core = ac.AgentCore(spec.config, spec.sysid, spec.robot_index)
        self.journal: Journal | None = None
        self.journal_file = journal_path(spec.journal_dir, spec.sysid) if spec.journal_dir else None
        self.stop_requested = False
        self._events: asyncio.Queue | None = None
        self._plans: asyncio.Queue | None = None
        self._outbox: asyncio.Queue | None = None
        self._tg: asyncio.TaskGroup | None = None
        self._children: set[asyncio.Task] = set()
        self._connect_abort: asyncio.Event | None = None
        self.link: AutopilotLink | None = None
        self.swarm: SwarmLink | None = None
        self.commands: CommandRunner | None = None

    # the core's state, read by tests and the ground station
    summary = property(lambda self: self.core.summary)
    state = property(lambda self: self.core.state)
    tracker = property(lambda self: self.core.tracker)
    obs = property(lambda self: self.core.obs)
    peers = property(lambda self: self.core.peers)
    transitions = property(lambda self: self.core.transitions)
    decisions = property(lambda self: self.core.decisions)
    frame = property(lambda self: self.core.frame)

    # ===================================================================== running

    async def run(self) -> AgentSummary:
        """Fly the mission; returns the summary. Raises ConnectError if the vehicle is unreachable."""
        started = time.perf_counter()
        self._events, self._plans, self._outbox = asyncio.Queue(), asyncio.Queue(), asyncio.Queue()
        self._connect_abort = asyncio.Event()
        if self._restore():
            return self.summary
        a, security = self.config.agent, self.config.security  # MAVLink 2 signing (docs/security.md)
        try:
            key = security.key() if security.enabled else None
            self.link = AutopilotLink(self.spec.autopilot_url, self.sysid, a.compid, a.command_timeout_s,
                                      a.command_retries, key=key if security.sign_autopilot_link else None,
                                      accept_unsigned=security.accept_unsigned)
            self.swarm = SwarmLink(self.spec.swarm_url, self.sysid, a.compid, self.config.world.arena,
                                   a.tunnel_payload_type, self._on_tunnel_event, key=key,
                                   accept_unsigned=security.accept_unsigned)
            self.commands = CommandRunner(self.link, self.core, self.config.agent.command_timeout_s, self._post_noted,
                                         self._post)
            self._register_handlers()
            self.link.start()
            self.swarm.start()
            try:
                async with asyncio.TaskGroup() as tg:
                    self._tg = tg
                    name = f"agent{self.sysid}"
                    others = [tg.create_task(self.link.link.receive_forever(), name=f"{name}-receive"),
                              tg.create_task(self.swarm.link.receive_forever(), name=f"{name}-swarm-rx"),
                              tg.create_task(self._heartbeat_task(), name=f"{name}-heartbeat"),
                              tg.create_task(self._watchdog_task(), name=f"{name}-watchdog"),
                              tg.create_task(self._planner_task(), name=f"{name}-planner")]
                    tunnel_task = tg.create_task(self._tunnel_task(), name=f"{name}-tunnel")
                    await self._drive()  # returns when the mission is over
                    try:  # let the last broadcasts (final samples, FOUND) leave
                        await asyncio.wait_for(asyncio.shield(tunnel_task), 3.0)
                    except asyncio.TimeoutError:
                        tunnel_task.cancel()
                    for task in (*others, *self._children):
                        task.cancel()
            except* ConnectError as group:
                raise group.exceptions[0] from None
        finally:
            self._tg = None
            for link in (self.link, self.swarm):
                if link is not None:
                    link.close()
            self._collect_summary(time.perf_counter() - started)
            if self.journal is not None:
                self.journal.close()
            try:
                self.observer.on_mission_end(self.summary)
            except Exception:
                log.exception("agent %d: observer failed", self.sysid)
        return self.summary

    def request_stop(self) -> None:
        """SIGINT/SIGTERM (or an orchestrator's RTL-all): the state machine's stop policy
        (``agent.on_signal``) decides; a second request ends at once."""
        if self._events is None:
            return
        if not self.core.connected:
            self._connect_abort.set()
        self._events.put_nowait(sm.StopRequested(second=self.stop_requested))
        self.stop_requested = True

    def _restore(self) -> bool:
        """Replay the journal (if any) into the core and open it for appending; True if the mission is over."""
        if self.journal_file is None:
            return self.core.restore(None)
        if self.core.restore(replay(self.journal_file), str(self.journal_file)):
            return True
        self.journal = Journal(self.journal_file)
        if self.core.resumed:
            self._carry_out(self.core.note(f"resumed from journal: {len(self.core.obs)} observations, "
                                           f"{self.core.decisions} decisions"))
        return False

    # ===================================================================== events in

    def feed(self, event) -> None:
        """One event through the core, its actions carried out; a failure is counted, never fatal."""
        try:
            self._carry_out(self.core.feed(event))
        except Exception:  # a bug in handling one event must not end the mission
            self.summary.errors += 1
            log.exception("agent %d: handling %r failed", self.sysid, event)

    def _register_handlers(self) -> None:
        """Each message the links dispatch, handed over as the core's event (agent/handoff.py decides what it says)."""
        on = self.link.link.on
        on("HEARTBEAT", lambda m: (event := handoff.heartbeat(m, mode_name)) is not None and self.feed(event))
        on("GLOBAL_POSITION_INT", lambda m: self.feed(handoff.position_fix(m, time.monotonic())))
        on("EXTENDED_SYS_STATE", lambda m: self.feed(handoff.landed_state(m)))
        on("NAMED_VALUE_FLOAT", lambda m: self.feed(handoff.named_float(m)))
        on("NAMED_VALUE_INT", lambda m: self.feed(handoff.named_int(m)))
        on("STATUSTEXT", self._on_statustext)
        self.swarm.link.on("NAMED_VALUE_INT", lambda m: self.feed(handoff.swarm_named_int(m)))

    def _on_statustext(self, msg) -> None:
        event = handoff.status_text(msg)
        log.info("vehicle %d says: %s", self.sysid, event.text)
        self.feed(event)  # while arming, the core keeps the refusal reasons

    def _on_tunnel_event(self, event) -> None:
        self.feed(ac.TunnelReceived(event))

    def _post(self, event) -> None:
        if self._events is not None:
            self._events.put_nowait(event)

    async def _drive(self) -> None:
        await self._connect()
        while not self.core.finished:
            event = await self._events.get()
            if event is not None:
                self.feed(event)

    async def _unless_stopped(self, awaitable):
        """``awaitable``'s result, or ``STOPPED`` (the wait cancelled) when a stop request comes first:
        no wait before the mission starts outlasts Ctrl-C (the heartbeat's connect timeout, a long
        boot before "ArduPilot Ready", the stream requests, the start-up telemetry)."""
        waiting = asyncio.ensure_future(awaitable)
        stopped = asyncio.ensure_future(self._connect_abort.wait())
        try:
            await asyncio.wait({waiting, stopped}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            stopped.cancel()
            if not waiting.done():
                waiting.cancel()
        if not waiting.done() or waiting.cancelled():
            return STOPPED
        return waiting.result()

    async def _connect(self) -> None:
        a = self.config.agent
        heartbeat = await self._unless_stopped(self.link.wait_heartbeat(a.connect_timeout_s))
        if heartbeat is STOPPED:  # (a ConnectError when the vehicle never answered)
            return self.feed(ac.ConnectAborted())
        if a.announce_decisions:
            # a decision an earlier run of this agent left open is over: a simulator holding its clock
            # for it lets time run again, before we wait for telemetry below
            self._send_decision(decision.DONE, self.core.raw_clock_ms)
        self.swarm.send_heartbeat()
        streams = await self._unless_stopped(self.link.request_streams(handoff.stream_rates(a.position_rate_hz)))
        if streams is STOPPED:
            return self.feed(ac.ConnectAborted("the stream requests to be answered"))
        self.summary.stream_request = streams
        ready = await self._unless_stopped(self.link.wait_ready(a.arm_ready_timeout_s))
        if ready is STOPPED:
            return self.feed(ac.ConnectAborted('"ArduPilot Ready" (the autopilot was booting)'))
        if not ready:  # "ArduPilot Ready" never came (agent/arming.py)
            return self.feed(ac.AutopilotNotReady(a.arm_ready_timeout_s))
        if await self._unless_stopped(self._startup_telemetry()) is STOPPED:
            return self.feed(ac.ConnectAborted("the first position and landed state"))
        self.feed(handoff.connected(self.link.heartbeat or heartbeat, mode_name))

    async def _startup_telemetry(self) -> None:
        """Up to STARTUP_TELEMETRY_WAIT_S for the first position and landed state (to judge "airborne")."""
        loop = asyncio.get_running_loop()
        end = loop.time() + STARTUP_TELEMETRY_WAIT_S
        while loop.time() < end and not (self.tracker.has_fix and self.tracker.landed_state):
            await asyncio.sleep(0.02)

    # ===================================================================== actions out

    def _carry_out(self, actions) -> None:
        for action in actions:
            kind = type(action)
            if kind is ac.Note:
                log.info("agent %d: %s", self.sysid, action.text)
            elif kind is ac.Observe:
                self._observe(action.method, *action.args)
            elif kind is ac.Journal:
                if self.journal is not None:
                    getattr(self.journal, action.method)(*action.args, **dict(action.kwargs))
            elif kind is ac.SendTarget:
                self.link.send_position_target(action.lat_e7, action.lon_e7, action.relative_alt_m)
            elif kind is ac.SendPhase:
                if self.link is not None:
                    self.link.send_named_int("MSTATE", action.index)
                    self.link.send_statustext(action.text)
            elif kind is ac.SendDecision:
                self._send_decision(action.value, action.stamp_ms)
            elif kind is ac.SendReady:
                self.swarm.send_named_int(ac.READY_NAME, 1, action.stamp_ms)
            elif kind is ac.Command and self.commands is not None:
                self._spawn(self.commands.run(action), action.command.value)
            elif kind is ac.RetryArm and self.commands is not None:
                self._spawn(self.commands.retry_arm(action), "arm-backoff")
            elif kind is ac.CommandSpeed and self.commands is not None:
                self._spawn(self.commands.speed(action), "speed")
            elif kind is ac.StopCommand and self.commands is not None:
                self._spawn(self.commands.stop(action.command), "stop")
            elif kind is ac.Broadcast:
                self._outbox.put_nowait(action.message)
            elif kind is ac.Plan:
                self._plans.put_nowait(action)
            elif kind is ac.SendTurn:
                self.swarm.send_named_int(ac.TURN_NAME, action.decision_ms, self.core.raw_clock_ms or 0)
            elif kind is ac.TurnHoldTimer:
                self._spawn(self._after_wall(action.wall_s, ac.TurnHoldDue(action.serial)), "turn-hold")
            elif kind is ac.Finished:  # ends the tunnel and planner tasks, and wakes the driver
                for queue in (self._outbox, self._plans, self._events):
                    queue.put_nowait(None)

    def _send_decision(self, value: int, stamp_ms: int | None) -> None:
        if self.link is not None:
            self.link.send_named_int(decision.DECIDING_NAME, value, stamp_ms=stamp_ms)

    def _spawn(self, coro, name: str) -> None:
        if self._tg is None or self.core.finished:
            coro.close()
            return
        task = self._tg.create_task(coro, name=f"agent{self.sysid}-{name}")
        self._children.add(task)
        task.add_done_callback(self._children.discard)

    async def _after_wall(self, wall_s: float, event) -> None:
        await asyncio.sleep(wall_s)
        self._post(event)

    def _post_noted(self, text: str, event) -> None:
        self._carry_out(self.core.note(text))
        self._post(event)

    # ===================================================================== tasks

    async def _planner_task(self) -> None:
        while True:
            request = await self._plans.get()
            if request is None:
                return
            inputs = self.core.plan_inputs(request.request_id, request.first)
            if inputs is None:
                continue  # superseded while queued
            if isinstance(inputs, str):
                self._post(ac.PlanError(request.request_id, inputs))
                continue
            try:
                plan, cpu_ms = await asyncio.to_thread(_plan_on_thread, inputs, self.core.params, self.core.rng)
            except Exception as exc:  # a degenerate GP, a planner bug: the state machine retries, then RTL
                log.warning("agent %d: planning failed", self.sysid, exc_info=True)
                self._post(ac.PlanError(request.request_id, f"{type(exc).__name__}: {exc}"))
                continue
            self._post(ac.PlanComputed(request.request_id, plan, cpu_ms, inputs))

    async def _tunnel_task(self) -> None:
        repeats = self.config.agent.found_repeats
        while True:
            item = await self._outbox.get()
            if item is None:
                return
            if item is ac.DECISION_DONE:
                if not self.core.deciding:  # a decision begun since then is not over: its own DONE follows
                    self._send_decision(decision.DONE, self.core.raw_clock_ms)
                continue
            if isinstance(item, tunnel.FoundReport):
                for i in range(repeats):
                    await self.swarm.send(item)
                    if i + 1 < repeats:
                        await asyncio.sleep(FOUND_REPEAT_GAP_S)
                continue
            await self.swarm.send(item)
            if item.observations and self.journal is not None:
                self.journal.append("sent", batch=item.batch, seq=max(o.seq for o in item.observations))

    async def _heartbeat_task(self) -> None:
        loop = asyncio.get_running_loop()
        next_swarm = loop.time()
        while True:
            self.link.send_heartbeat()
            if self.core.connected:
                self.link.send_named_int("MSTATE", ac.PHASE_INDEX[self.state.phase])
            if self.core.deciding:  # a long decision is still a live one (protocol.decision.REFRESH_PERIOD_S)
                self._send_decision(decision.DECIDING, self.core.raw_clock_ms)
            if loop.time() >= next_swarm:
                self.swarm.send_heartbeat()  # the radio port learns where to deliver to us
                next_swarm = loop.time() + SWARM_HEARTBEAT_PERIOD_S
            await asyncio.sleep(HEARTBEAT_PERIOD_S)

    async def _watchdog_task(self) -> None:
        """``agent.link_timeout_s`` counts the autopilot's own seconds (the silence is the wall time
        since its last message × its measured clock rate); the core judges it (``LinkSilence``)."""
        loop = asyncio.get_running_loop()
        timeout = self.config.agent.link_timeout_s
        while True:
            rate = self.link.clock_rate.rate
            await asyncio.sleep(min(0.25, max(0.01, timeout / (4.0 * rate))))
            silent, wall = self.link.silence(loop.time())
            if self.core.silence_counts(silent):  # the core's verdict follows on the event
                self._post(ac.LinkSilence(silent, wall, rate))

    # ===================================================================== reporting

    def _observe(self, method: str, *args) -> None:
        fn = getattr(self.observer, method, None)
        if fn is None:  # optional hooks (on_model: the Rerun GP images)
            return
        try:
            fn(*args)
        except Exception:  # an observer must never take the agent down
            self.summary.observer_errors += 1
            log.debug("agent %d: observer %s failed", self.sysid, method, exc_info=True)

    def _collect_summary(self, wall_s: float) -> None:
        add_link_counters(self.core.fill_summary(wall_s), self.link, self.swarm, self.journal)


def _plan_on_thread(inputs, params, rng):
    """The planner on the worker thread, with that thread's CPU time (ms)."""
    cpu0 = time.thread_time()
    plan = take_decision(plan_next_waypoint, inputs, params, rng, clock=time.perf_counter)
    return plan, (time.thread_time() - cpu0) * 1000.0

