"""The agent core's sharing rules (pure; a part of ``AgentCore``, agent/core.py): our own samples
and the detector, what peers send on the tunnel (samples, plans, FOUND), and what we broadcast
(our unsent samples with the plan, FOUND, the final broadcast)."""

from __future__ import annotations

from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.core_events import MAX_SAMPLES_PER_UPDATE, Broadcast, NamedFloat, NamedInt, TunnelReceived
from swarm_mission.agent.core_state import BarrierState, Effects, MissionStatus, Settings, SharingState
from swarm_mission.agent.observations import plausible, tag_reading
from swarm_mission.mission.messages import PeerUpdate
from swarm_mission.protocol import tunnel


class SharingRules:
    """Sample, detector and tunnel rules, and our broadcasts.

    Reads ``settings``, ``mission`` (whether samples count), ``tracker`` (the filter, the clock).
    Writes ``shared``, ``obs``, ``peers``, ``barrier.peers_ready`` and ``summary.found*`` /
    ``peer_samples_implausible``. Tells ``sequence`` of peers' plans and complete batches; emits
    through ``fx``."""

    READS = ("settings", "mission", "tracker")
    WRITES = ("shared", "obs", "peers", "barrier", "summary")
    CALLS = ("sequence", "fx")

    def __init__(self, settings: Settings, mission: MissionStatus, tracker, shared: SharingState, obs, peers,
                 barrier: BarrierState, summary, sequence, fx: Effects):
        self.settings, self.mission, self.tracker, self.shared = settings, mission, tracker, shared
        self.obs, self.peers, self.barrier, self.summary = obs, peers, barrier, summary
        self.sequence, self.fx = sequence, fx

    @property
    def recording(self) -> bool:
        return self.mission.recording(self.tracker.started)

    # ===================================================================== our samples and the detector

    def on_named_float(self, e: NamedFloat) -> None:
        if e.name != self.settings.agent.signal_name or not self.recording:
            return
        tracker = self.tracker
        stamp = tracker.clock.peek(e.time_boot_ms)  # one clock: the filter's and mission time's
        tagged = tag_reading(tracker.kf, stamp, float(e.value))
        if tagged is None:
            return
        x, y, _ = tagged
        obs = self.obs.new_own(x, y, float(e.value), tracker.mission_time(stamp))
        if obs is None:
            return
        self.fx.journal("observation", obs)
        self.fx.observe("on_observation", self.settings.sysid, obs)

    def on_named_int(self, e: NamedInt) -> None:
        if e.name != self.settings.agent.detector_name or e.value < 1 or self.shared.detected or not self.recording:
            return
        position = self.tracker.position()
        if position is None:
            return
        self.shared.detected = True
        t = self.tracker.mission_time(self.tracker.clock.peek(e.time_boot_ms))
        s = self.summary
        s.found, s.found_by, s.t_found = True, self.settings.sysid, t
        s.found_position = position
        self.fx.observe("on_found", self.settings.sysid, t, position)
        self.fx.step(sm.SourceDetected(position))

    # ===================================================================== inbound tunnel

    def on_tunnel(self, e: TunnelReceived) -> None:
        event, fx, s = e.event, self.fx, self.summary
        now = self.tracker.mission_time()
        if isinstance(event, tunnel.BatchComplete):
            self.sequence.peer_batch_complete(event.sender, event.batch)  # a peer ahead's samples are all in
            return
        self.barrier.peers_ready.add(event.sender)  # a peer that talks on the tunnel is past its start
        self.peers.heard(event.sender, now)
        fx.observe("on_message", event, self.settings.sysid, now, "delivered")
        if isinstance(event, tunnel.ObservationsReceived):
            for o in event.observations:
                if not plausible(o, self.settings.config.world.arena, self.settings.max_abs_value):
                    s.peer_samples_implausible += 1
                    continue
                if self.obs.add(o):
                    fx.journal("observation", o)
        elif isinstance(event, tunnel.PlanReceived):
            plan = event.as_peer_plan()
            if self.peers.update_plan(plan, now):
                fx.journal("peer_plan", plan, now)
                self.sequence.peer_plan_in(event.sender, event.batch, event.next_decision_s)
        elif isinstance(event, tunnel.FoundReceived):
            self.peers.mark_found(event.sender, event.position, now)
            if not s.found:
                s.found, s.found_by = True, event.sender
                s.t_found, s.found_position = event.stamp, event.position
                fx.observe("on_found", event.sender, event.stamp, event.position, now)  # heard at ours
            fx.step(sm.PeerFoundReceived(event.sender, event.position))

    # ===================================================================== broadcasts

    def next_batch(self) -> int:
        batch = self.shared.batch
        self.shared.batch = tunnel.next_batch_id(batch)
        return batch

    def broadcast_found(self, position) -> None:
        """FOUND, stamped with the detection's own instant (the detector's time_boot_ms), not the latest fix."""
        s = self.summary
        stamp = s.t_found if self.shared.detected and s.t_found is not None else self.tracker.mission_time()
        self.fx.emit(Broadcast(tunnel.FoundReport(self.settings.sysid, self.next_batch(), stamp, position)))

    def broadcast_own(self, leg_start, waypoint, plan_record: dict | None = None, next_s: float | None = None) -> None:
        """Our unsent samples (in chunks the codec can carry), the first chunk with the plan."""
        samples = self.obs.take_unsent()
        t = self.tracker.mission_time()
        first = True
        while first or samples:
            chunk, samples = samples[:MAX_SAMPLES_PER_UPDATE], samples[MAX_SAMPLES_PER_UPDATE:]
            batch = self.next_batch()
            with_plan = first and waypoint is not None
            if first and plan_record is not None:
                self.fx.journal("append", "plan", batch=batch, **plan_record)
            if chunk or with_plan:
                self.fx.emit(Broadcast(PeerUpdate(self.settings.sysid, batch, t, tuple(chunk),
                                                  leg_start if with_plan else None,
                                                  waypoint if with_plan else None,
                                                  next_s if with_plan else None)))
            first = False

    def broadcast_final(self) -> None:
        if self.shared.final_broadcast_sent:
            return
        self.shared.final_broadcast_sent = True
        self.broadcast_own(None, None)
