"""When the agent may arm: the autopilot's start-up, read from what it says (pure).

Real ArduCopter (4.7.0-dev SITL, docs/sitl.md "Firmware vs stub") refuses ARM for ~40 s of autopilot time after boot
(MAV_RESULT_FAILED, with STATUSTEXTs "Arm: ..." / "PreArm: ...", last "Need Position Estimate")
until its EKF uses GPS; a mode set before "ArduPilot Ready" (HEARTBEAT system_status BOOT) reverts.
A companion computer boots with the autopilot, so the agent must wait instead of failing:

- nothing that changes state before the heartbeat leaves MAV_STATE_BOOT (``autopilot_ready``);
- no ARM while EKF_STATUS_REPORT says there is no horizontal position (``position_estimate_ready``);
- a refused ARM is retried with a growing back-off (``ArmRetry``) until ``agent.arm_ready_timeout_s``
  of autopilot time after the first attempt; only then is arming a failure, with the reasons seen.

``AgentCore`` owns the ``ArmRetry`` and feeds it from its events (``ArmRefused``, ``StatusText``);
the link only carries out one attempt at a time (``AutopilotLink.arm_when_ready``).
All times are autopilot seconds (its time_boot_ms) that come in with the events; nothing here reads a clock.
"""

from __future__ import annotations

REFUSAL_PREFIXES = ("Arm: ", "PreArm: ")
# MAVLink common.xml values (a pure core imports no pymavlink): MAV_STATE_UNINIT, MAV_STATE_BOOT
NOT_READY_STATES = frozenset({0, 1})
# EKF_STATUS_FLAGS: a horizontal position the EKF will navigate on (EKF_POS_HORIZ_ABS = 16), not
# the constant-position fallback (EKF_CONST_POS_MODE = 128) nor uninitialised (EKF_UNINITIALIZED = 1024)
POSITION_FLAGS = 16
NO_POSITION_FLAGS = 128 | 1024


def autopilot_ready(system_status: int) -> bool:
    """The autopilot has finished booting ("ArduPilot Ready"): modes set now stay set."""
    return system_status not in NOT_READY_STATES


def position_estimate_ready(ekf_flags: int) -> bool:
    return bool(ekf_flags & POSITION_FLAGS) and not ekf_flags & NO_POSITION_FLAGS


def arm_refusal_reason(text: str) -> str | None:
    """The check a STATUSTEXT says failed ("Need Position Estimate"), None for other texts."""
    text = text.rstrip("\x00").strip()
    for prefix in REFUSAL_PREFIXES:
        if text.startswith(prefix):
            return text[len(prefix):].strip() or None
    return None


class ArmRetry:
    """Back-off and give-up for a refused ARM. The window opens at the first attempt and closes
    ``give_up_after_s`` later; every refusal within it waits first_backoff_s, doubling up to
    max_backoff_s. After the window a refusal is final (the state machine's own retries then
    fail at once)."""

    def __init__(self, give_up_after_s: float, first_backoff_s: float = 1.0, max_backoff_s: float = 5.0):
        self.give_up_after_s = float(give_up_after_s)
        self.first_backoff_s = float(first_backoff_s)
        self.max_backoff_s = float(max_backoff_s)
        self.started_s: float | None = None
        self.last_s: float | None = None  # the latest autopilot time it was told (attempt or refusal)
        self.refusals = 0
        self.reasons: list[str] = []  # distinct, in the order first seen
        self._backoff = self.first_backoff_s

    def attempt(self, now_s: float) -> None:
        if self.started_s is None:
            self.started_s = now_s
        self.last_s = now_s if self.last_s is None else max(self.last_s, now_s)

    def window_left(self, now_s: float | None) -> float:
        """Autopilot seconds of the window left at ``now_s`` (all of it before the first attempt):
        how long the next attempt may wait for the position estimate."""
        if self.started_s is None or now_s is None:
            return self.give_up_after_s
        return max(0.0, self.give_up_after_s - (now_s - self.started_s))

    def expired(self, now_s: float) -> bool:
        return self.started_s is not None and now_s - self.started_s >= self.give_up_after_s

    def reason(self, text: str) -> None:
        why = arm_refusal_reason(text)
        if why is not None and why not in self.reasons:
            self.reasons.append(why)

    def refused(self, now_s: float) -> float | None:
        """Seconds to wait before the next try, or None: give up."""
        self.attempt(now_s)
        self.refusals += 1
        if self.expired(now_s):
            return None
        wait = min(self._backoff, self.give_up_after_s - (now_s - self.started_s))
        self._backoff = min(self._backoff * 2.0, self.max_backoff_s)
        return max(wait, 0.0)

    def describe(self) -> str:
        return "; ".join(self.reasons)
