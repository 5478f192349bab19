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
    link_timeout_s: float = 5.0  # watchdog: autopilot silent this long -> failsafe
    on_link_loss: str = "hold"  # hold | rtl
    on_signal: str = "rtl"  # what SIGINT/SIGTERM does: rtl | land | none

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
