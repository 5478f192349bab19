"""The ``[agent]`` section: how each mission agent flies (owned by swarm_mission.agent)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AgentSection:
    altitude_base_m: float = 10.0  # vehicle with sysid s flies at altitude_base_m + altitude_step_m * (s - 1)
    altitude_step_m: float = 2.0
    altitude_min_m: float = 2.0  # geofence, relative to the arena origin
    altitude_max_m: float = 120.0
    acceptance_radius_m: float = 0.0  # 0: derived from the leg length (5% of V*T)
    tunnel_payload_type: int = 33000  # private range, not 32769/32770 (ArduPilot's)
    peer_timeout_s: float = 60.0  # a silent peer's plan stops shaping ours after this long
    link_timeout_s: float = 5.0  # watchdog: autopilot silent this long (its clock's seconds) -> failsafe
    on_link_loss: str = "hold"  # hold | rtl
    on_signal: str = "rtl"  # what SIGINT/SIGTERM does: rtl | land | none
    command_retries: int = 2  # re-sends after a rejected / timed-out command, then the agent gives up
    command_timeout_s: float = 3.0  # no COMMAND_ACK (or no effect) this long -> a timeout
    planning_retries: int = 2  # re-runs after a failed planning step, then RTL
    geofence_margin_m: float = 0.0  # waypoints stay this far inside the arena box
    kf_accel_noise: float = 2.0  # white-noise acceleration spectral density, m²/s³ (manoeuvre slack)
    kf_position_sigma_m: float = 1.0  # σ of a GLOBAL_POSITION_INT horizontal fix
    kf_velocity_sigma_ms: float = 0.5  # σ of its velocity
    kf_gate_probability: float = 0.9999  # chi-square gate: innovations beyond this quantile are outliers
    kf_reset_after: int = 5  # consecutive rejected fixes before the filter re-initializes on the fix
    # --- the agent's link to its autopilot: connecting, telemetry, takeoff, waypoints, FOUND ---
    connect_timeout_s: float = 10.0  # wall s: no HEARTBEAT from the vehicle this long -> "unreachable", exit 2
    compid: int = 191  # the agent's own component id (MAV_COMP_ID_ONBOARD_COMPUTER)
    position_rate_hz: float = 10.0  # GLOBAL_POSITION_INT rate asked of the autopilot (Hz of its clock)
    takeoff_timeout_s: float = 30.0  # autopilot-clock s: the takeoff altitude not reached this long -> a timeout
    waypoint_resend_s: float = 3.0  # autopilot-clock s without getting closer to the target -> send it again
    found_repeats: int = 3  # FOUND is broadcast this many times (the radio may lose one)
    signal_name: str = "SIGNAL"  # NAMED_VALUE_FLOAT carrying the signal-sensor reading
    detector_name: str = "SRC_DET"  # NAMED_VALUE_INT: 1 when the source detector confirms the source
    # --- the start barrier: the swarm leaves together, as the fast simulator's robots do ---
    start_barrier_s: float = 5.0  # autopilot s an agent at its layer waits for its peers (READY) before starting; 0: off
    # --- lockstep: the agent announces its decisions (docs/sitl.md "Lockstep") ---
    announce_decisions: bool = True  # NAMED_VALUE_INT DECIDING 1/0 to the own autopilot around each decision
    # --- firmware-like autopilots: a refused ARM retried (docs/sitl.md "Firmware vs stub") ---
    arm_ready_timeout_s: float = 90.0  # autopilot s: a refused ARM is retried (back-off) this long before it fails
    # --- decisions due at one instant go in a sequence, as in the paper's simulation (agent/core_sequence.py) ---
    decide_in_sequence: bool = False  # wait for the peers whose next decision comes first (mission.schedule)
    sequence_wait_s: float = 2.0  # mission s: the longest wait for the peers ahead (a plan lost, a peer dead)
    sequence_hold_s: float = 0.5  # wall s: the longest a wait for peers ahead that have all arrived holds the clock

    def _check(self):
        if self.altitude_min_m >= self.altitude_max_m:
            yield "altitude_min_m", "must be below altitude_max_m"
        if self.tunnel_payload_type < 32768 or self.tunnel_payload_type in (32769, 32770) or self.tunnel_payload_type > 65535:
            yield "tunnel_payload_type", "must be in 32768..65535 and not 32769/32770 (used by ArduPilot)"
        if self.on_link_loss not in ("hold", "rtl"):
            yield "on_link_loss", "must be 'hold' or 'rtl'"
        if self.on_signal not in ("rtl", "land", "none"):
            yield "on_signal", "must be 'rtl', 'land' or 'none'"
        if self.peer_timeout_s <= 0 or self.link_timeout_s <= 0:
            yield "peer_timeout_s", "timeouts must be > 0"
        if self.command_retries < 0:
            yield "command_retries", "must be >= 0"
        if self.planning_retries < 0:
            yield "planning_retries", "must be >= 0"
        if self.command_timeout_s <= 0:
            yield "command_timeout_s", "must be > 0"
        if self.geofence_margin_m < 0:
            yield "geofence_margin_m", "must be >= 0"
        for name in ("kf_accel_noise", "kf_position_sigma_m", "kf_velocity_sigma_ms"):
            if not getattr(self, name) > 0:
                yield name, "must be > 0"
        if not 0 < self.kf_gate_probability < 1:
            yield "kf_gate_probability", "must be in (0, 1)"
        if self.kf_reset_after < 1:
            yield "kf_reset_after", "must be >= 1"
        if self.start_barrier_s < 0:
            yield "start_barrier_s", "must be >= 0"
        for name in ("connect_timeout_s", "position_rate_hz", "takeoff_timeout_s", "waypoint_resend_s",
                     "arm_ready_timeout_s", "sequence_wait_s", "sequence_hold_s"):
            if not getattr(self, name) > 0:
                yield name, "must be > 0"
        if not 1 <= self.compid <= 255:
            yield "compid", "must be in 1..255"
        if self.found_repeats < 1:
            yield "found_repeats", "must be >= 1"
        for name in ("signal_name", "detector_name"):
            if not 1 <= len(getattr(self, name)) <= 10:
                yield name, "must be 1..10 characters (a NAMED_VALUE name)"

    def altitude_of(self, sysid: int) -> float:
        """The vehicle's own flight level (m above the arena origin), layered by sysid."""
        return self.altitude_base_m + self.altitude_step_m * (sysid - 1)
