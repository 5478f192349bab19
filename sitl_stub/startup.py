"""ArduCopter's start-up as seen over MAVLink: pre-arm refusals until the EKF uses GPS (pure).

Measured on ArduCopter 4.7.0-dev SITL (docs/sitl.md "Firmware vs stub"), in autopilot
seconds after boot: "ArduPilot Ready" at ≈ 2.4 s (a mode set before it reverts to STABILIZE),
GPS fix ≈ 10 s, "EKF3 IMU0 is using GPS" ≈ 41.6 s; until then ARM is answered MAV_RESULT_FAILED
with, in this order, "Arm: System not initialised", "Arm: Accels inconsistent", "Arm: Gyros
inconsistent", "Arm: AHRS: waiting for home", "Arm: Need Position Estimate".

The stub keeps the firmware's proportions and scales them with ``sitl.ekf_ready_s`` (default 40 s),
so a test may shorten the whole start-up (ekf_ready_s = 2 gives "ArduPilot Ready" at 0.12 s).
Everything here is a function of the time since boot: no clocks, no state.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mav

# fractions of the EKF-ready time, from the firmware's 2.4 s / 5 s / 7 s / 10 s of ~41.6 s
READY_FRACTION = 0.06
ACCELS_FRACTION = 0.12
GYROS_FRACTION = 0.18
GPS_FIX_FRACTION = 0.25
PREARM_REPORT_PERIOD_S = 30.0  # ArduPilot repeats its pre-arm failure to the GCS this often while disarmed

READY_TEXT = "ArduPilot Ready"
EKF_TEXTS = ("EKF3 IMU0 origin set", "EKF3 IMU0 is using GPS")

EKF_BOOTING = mav.EKF_UNINITIALIZED
EKF_NO_GPS = mav.EKF_ATTITUDE | mav.EKF_VELOCITY_VERT | mav.EKF_POS_VERT_ABS | mav.EKF_CONST_POS_MODE
EKF_USING_GPS = (mav.EKF_ATTITUDE | mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT | mav.EKF_POS_HORIZ_REL
                 | mav.EKF_POS_HORIZ_ABS | mav.EKF_POS_VERT_ABS | mav.EKF_PRED_POS_HORIZ_REL
                 | mav.EKF_PRED_POS_HORIZ_ABS)


class StartUp:
    """The start-up timeline of one autopilot whose EKF is ready ``ekf_ready_s`` after boot."""

    def __init__(self, ekf_ready_s: float):
        self.ekf_ready_s = max(0.0, float(ekf_ready_s))

    @property
    def ready_s(self) -> float:
        """When "ArduPilot Ready" is said (MAV_STATE_BOOT before)."""
        return READY_FRACTION * self.ekf_ready_s

    @property
    def gps_fix_s(self) -> float:
        return GPS_FIX_FRACTION * self.ekf_ready_s

    def booted(self, uptime_s: float) -> bool:
        return uptime_s >= self.ready_s

    def ekf_ready(self, uptime_s: float) -> bool:
        return uptime_s >= self.ekf_ready_s

    def gps_fix(self, uptime_s: float) -> bool:
        return uptime_s >= self.gps_fix_s

    def arm_refusal(self, uptime_s: float) -> str | None:
        """The firmware's reason for refusing ARM at this moment, None once the EKF uses GPS."""
        e = self.ekf_ready_s
        if uptime_s >= e:
            return None
        if uptime_s < self.ready_s:
            return "Arm: System not initialised"
        if uptime_s < ACCELS_FRACTION * e:
            return "Arm: Accels inconsistent"
        if uptime_s < GYROS_FRACTION * e:
            return "Arm: Gyros inconsistent"
        if uptime_s < self.gps_fix_s:
            return "Arm: AHRS: waiting for home"
        return "Arm: Need Position Estimate"

    def ekf_flags(self, uptime_s: float) -> int:
        """EKF_STATUS_REPORT flags: uninitialised, then attitude without GPS, then using GPS."""
        if uptime_s >= self.ekf_ready_s:
            return EKF_USING_GPS
        return EKF_NO_GPS if self.booted(uptime_s) else EKF_BOOTING

    def texts_between(self, before_s: float, after_s: float) -> list[str]:
        """The STATUSTEXTs of the moments passed in (before_s, after_s]: "ArduPilot Ready", the EKF's."""
        out = []
        if before_s < self.ready_s <= after_s:
            out.append(READY_TEXT)
        if before_s < self.ekf_ready_s <= after_s:
            out.extend(EKF_TEXTS)
        return out
