"""Carrying out the core's commands on the autopilot link: each arms its ACK wait, retries on the
link's timeout, then watches the heartbeat for its effect (``AgentCore.command_took_effect``);
a refusal or timeout goes back to the core as the state machine's event; an ARM refused by the
pre-arm checks goes back as ``ArmRefused``, whose back-off (``RetryArm``) the core decides."""

from __future__ import annotations

import asyncio
import logging

from swarm_mission.agent import core as ac
from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.link import ArmRefused, CommandRejected, CommandTimeout, mav

log = logging.getLogger("swarm_mission.agent")

_NUMBERS = {sm.Command.ARM: mav.MAV_CMD_COMPONENT_ARM_DISARM, sm.Command.TAKEOFF: mav.MAV_CMD_NAV_TAKEOFF,
            sm.Command.RTL: mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, sm.Command.LAND: mav.MAV_CMD_NAV_LAND}


class CommandRunner:
    def __init__(self, link, core: ac.AgentCore, timeout_s: float, post_noted, post):
        self.link, self.core, self.timeout_s = link, core, timeout_s
        self.post_noted = post_noted  # (text, event): a line for the summary, an event for the core
        self.post = post  # (event): an event for the core
        self.tokens: dict[sm.Command, int] = {}  # the latest attempt of each command

    def send(self, action: ac.Command):
        if action.command is sm.Command.SET_GUIDED:
            return self.link.set_mode(action.mode)
        number = _NUMBERS[action.command]
        if action.command is sm.Command.ARM:  # one attempt, after the EKF's position estimate (bounded)
            return self.link.arm_when_ready(action.ready_wait_s)
        if action.command is sm.Command.TAKEOFF:
            return self.link.command_long(number, 0, 0, 0, 0, 0, 0, action.altitude_m)
        return self.link.command_long(number)

    async def run(self, action: ac.Command) -> None:
        command = action.command
        token = self.tokens[command] = self.tokens.get(command, 0) + 1
        try:
            await self.send(action)
        except ArmRefused as exc:  # the pre-arm checks: retry or give up is the core's (agent.arming)
            return self.post(ac.ArmRefused(exc.result_name, exc.refused_s, exc.attempt_s))
        except CommandRejected as exc:
            return self.post_noted(str(exc), sm.CommandRejected(command, exc.result_name))
        except CommandTimeout as exc:
            return self.post_noted(str(exc), sm.CommandTimedOut(command))
        except Exception as exc:  # a command that cannot even be sent must not take the agent down
            log.exception("agent %d: %s failed", self.core.sysid, command.value)
            return self.post_noted(f"{command.value} failed: {exc}", sm.CommandRejected(command, "ERROR"))
        if self.core.command_took_effect(command) is None:
            return
        loop = asyncio.get_running_loop()
        end = loop.time() + self.timeout_s
        while loop.time() < end:  # the ACK says "accepted"; its effect shows in the heartbeat
            if self.core.command_took_effect(command):
                return
            await asyncio.sleep(0.02)
        if self.tokens.get(command) == token and not self.core.command_took_effect(command):
            self.post_noted(f"{command.value}: accepted but no effect within {self.timeout_s:g} s",
                            sm.CommandTimedOut(command))

    async def retry_arm(self, action: ac.RetryArm) -> None:
        """The back-off of a refused ARM, on the autopilot's clock; the core then sends the ARM again."""
        await self.link.sleep_autopilot(action.after_s)
        self.post(ac.ArmRetryDue(self.link.autopilot_s()))

    async def speed(self, action: ac.CommandSpeed) -> None:
        """DO_CHANGE_SPEED; the outcome goes back to the core (``SpeedCommanded``)."""
        try:
            await self.link.command_long(mav.MAV_CMD_DO_CHANGE_SPEED, action.speed_type, action.speed_m_s, -1)
        except Exception as exc:  # refused, timed out or not sendable: the core tries with the next target
            return self.post(ac.SpeedCommanded(str(exc)))
        self.post(ac.SpeedCommanded())

    async def stop(self, command: sm.Command) -> None:
        """The stop request's RTL/LAND; success shows as ModeChanged (the state machine then ends)."""
        try:
            await self.send(ac.Command(command))
        except Exception as exc:  # rejected, timed out, or not sendable: stop at once instead
            self.post_noted(f"stop: {exc}", sm.StopRequested(second=True))
