"""The agent core's sharing rules (pure; a part of ``AgentCore``, agent/core.py): our own samples
and the detector, what peers send on the tunnel (samples, plans, FOUND), and what we broadcast
(our unsent samples with the plan, the final broadcast)."""

from __future__ import annotations

from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.core_events import MAX_SAMPLES_PER_UPDATE, Broadcast, NamedFloat, NamedInt, TunnelReceived
from swarm_mission.agent.observations import plausible, tag_reading
from swarm_mission.mission.messages import PeerUpdate
from swarm_mission.protocol import tunnel


class SharingRules:
    """``AgentCore``'s sample, detector and tunnel handlers and its broadcasts (its state is the
    core's: ``obs``, ``peers``, ``batch``, ``detected``, ``final_broadcast_sent``)."""

    # ===================================================================== our samples and the detector

    def _on_named_float(self, e: NamedFloat) -> None:
        if e.name != self.agent_cfg.signal_name or not self.recording:
            return
        stamp = self.tracker.clock.peek(e.time_boot_ms)  # one clock: the filter's and mission time's
        tagged = tag_reading(self.tracker.kf, stamp, float(e.value))
        if tagged is None:
            return
        x, y, _ = tagged
        obs = self.obs.new_own(x, y, float(e.value), self.tracker.mission_time(stamp))
        if obs is None:
            return
        self._journal("observation", obs)
        self._observe("on_observation", self.sysid, obs)

    def _on_named_int(self, e: NamedInt) -> None:
        if e.name != self.agent_cfg.detector_name or e.value < 1 or self.detected or not self.recording:
            return
        position = self.tracker.position()
        if position is None:
            return
        self.detected = True
        t = self.tracker.mission_time(self.tracker.clock.peek(e.time_boot_ms))
        self.summary.found, self.summary.found_by, self.summary.t_found = True, self.sysid, t
        self.summary.found_position = position
        self._observe("on_found", self.sysid, t, position)
        self._step(sm.SourceDetected(position))

    # ===================================================================== inbound tunnel

    def _on_tunnel(self, e: TunnelReceived) -> None:
        event = e.event
        now = self.tracker.mission_time()
        if isinstance(event, tunnel.BatchComplete):
            self._peer_batch_complete(event.sender, event.batch)  # a peer ahead's samples are all in
            return
        self.peers_ready.add(event.sender)  # a peer that talks on the tunnel is past its start
        self.peers.heard(event.sender, now)
        self._observe("on_message", event, self.sysid, now, "delivered")
        if isinstance(event, tunnel.ObservationsReceived):
            for o in event.observations:
                if not plausible(o, self.config.world.arena, self.max_abs_value):
                    self.summary.peer_samples_implausible += 1
                    continue
                if self.obs.add(o):
                    self._journal("observation", o)
        elif isinstance(event, tunnel.PlanReceived):
            plan = event.as_peer_plan()
            if self.peers.update_plan(plan, now):
                self._journal("peer_plan", plan, now)
                self._peer_plan_in(event.sender, event.batch, event.next_decision_s)  # the sequence
        elif isinstance(event, tunnel.FoundReceived):
            self.peers.mark_found(event.sender, event.position, now)
            if not self.summary.found:
                self.summary.found, self.summary.found_by = True, event.sender
                self.summary.t_found, self.summary.found_position = event.stamp, event.position
                self._observe("on_found", event.sender, event.stamp, event.position, now)  # heard at ours
            self._step(sm.PeerFoundReceived(event.sender, event.position))

    # ===================================================================== broadcasts

    def _next_batch(self) -> int:
        batch = self.batch
        self.batch = tunnel.next_batch_id(batch)
        return batch

    def _broadcast_own(self, leg_start, waypoint, plan_record: dict | None = None, next_s: float | None = None) -> None:
        """Our unsent samples (in chunks the codec can carry), the first chunk with the plan."""
        samples = self.obs.take_unsent()
        t = self.tracker.mission_time()
        first = True
        while first or samples:
            chunk, samples = samples[:MAX_SAMPLES_PER_UPDATE], samples[MAX_SAMPLES_PER_UPDATE:]
            batch = self._next_batch()
            with_plan = first and waypoint is not None
            if first and plan_record is not None:
                self._journal("append", "plan", batch=batch, **plan_record)
            if chunk or with_plan:
                self._out.append(Broadcast(PeerUpdate(self.sysid, batch, t, tuple(chunk),
                                                      leg_start if with_plan else None,
                                                      waypoint if with_plan else None,
                                                      next_s if with_plan else None)))
            first = False

    def _broadcast_final(self) -> None:
        if self.final_broadcast_sent:
            return
        self.final_broadcast_sent = True
        self._broadcast_own(None, None)
