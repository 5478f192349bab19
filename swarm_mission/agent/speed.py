"""The mission speed V on the vehicle: when to command it, and how fast legs were flown (pure).

ArduCopter flies GUIDED position targets at WPNAV_SPEED (1000 cm/s by default) unless told
otherwise; measured on 4.7.0-dev SITL (docs/sitl.md "Firmware vs stub"): MAV_CMD_DO_CHANGE_SPEED takes effect at once
while targets are flown and keeps for the following ones, but one sent after entering GUIDED and
before the session's first target does not take, and any mode change back to GUIDED resets it.
So the agent commands V right after the first position target of every GUIDED session
(``SpeedCommand``) and checks the result in the telemetry (``LegSpeeds``): per leg the highest
ground speed (the issue's "vmax"), against V; a judged leg more than ``tolerance`` off V is an event.
"""

from __future__ import annotations

from dataclasses import dataclass
from statistics import median

GUIDED = "GUIDED"
SPEED_TYPE_GROUND = 1.0  # MAV_CMD_DO_CHANGE_SPEED param1
OFF_SPEED_TOLERANCE = 0.2  # a leg flown > 20 % faster or slower than V is an event
CRUISE_LEG_S = 2.0  # a leg shorter than V × this may never reach V: counted, not judged


class SpeedCommand:
    """One DO_CHANGE_SPEED per GUIDED session, after its first position target."""

    def __init__(self):
        self.mode: str | None = None
        self.session = 0  # GUIDED entries seen
        self._commanded: int | None = None

    def mode_seen(self, mode: str) -> None:
        if mode == GUIDED and self.mode != GUIDED:
            self.session += 1
        self.mode = mode

    def target_sent(self) -> bool:
        """A position target just left: True when V must be commanded now (first of the session)."""
        if self.mode != GUIDED or self._commanded == self.session:
            return False
        self._commanded = self.session
        return True

    def failed(self) -> None:
        """The command was refused or lost: try again with the next target."""
        self._commanded = None


@dataclass(frozen=True)
class LegSpeed:
    index: int
    length_m: float
    vmax_m_s: float
    judged: bool  # long enough to cruise at V
    off: bool  # judged and more than the tolerance off V


class LegSpeeds:
    def __init__(self, v: float, tolerance: float = OFF_SPEED_TOLERANCE, cruise_leg_s: float = CRUISE_LEG_S):
        self.v = float(v)
        self.tolerance = tolerance
        self.min_length_m = self.v * cruise_leg_s
        self.legs: list[LegSpeed] = []
        self._open: tuple[int, float] | None = None
        self._vmax = 0.0

    def start_leg(self, index: int, length_m: float) -> None:
        self._open = (index, float(length_m))
        self._vmax = 0.0

    def sample(self, ground_speed_m_s: float) -> None:
        if self._open is not None and ground_speed_m_s == ground_speed_m_s:  # not NaN
            self._vmax = max(self._vmax, float(ground_speed_m_s))

    def end_leg(self) -> LegSpeed | None:
        """The leg just arrived; None when none was open."""
        if self._open is None:
            return None
        index, length = self._open
        self._open = None
        judged = length >= self.min_length_m and self.v > 0
        off = judged and abs(self._vmax - self.v) > self.tolerance * self.v
        leg = LegSpeed(index, length, self._vmax, judged, off)
        self.legs.append(leg)
        return leg

    def summary(self) -> dict:
        judged = [leg.vmax_m_s for leg in self.legs if leg.judged]
        return {"v_m_s": self.v, "legs": len(self.legs), "judged": len(judged),
                "median_m_s": median(judged) if judged else None, "max_m_s": max(judged) if judged else None,
                "off_speed_legs": sum(leg.off for leg in self.legs), "tolerance": self.tolerance,
                "vmax_m_s": [round(v, 3) for v in judged]}
