"""The agent core without a socket: events in, actions out (agent/core.py, agent/state_machine.py).

The start barrier, T_max, the stop request, a reboot of the autopilot clock and the journal
replay of an ending, each driven by the events the shell would feed; and the first decision of
each robot compared with the fast simulator's for the same seed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarm_mission.agent import core as ac
from swarm_mission.agent import state_machine as sm
from swarm_mission.agent.journal import JournalState
from swarm_mission.agent.tracking import IN_AIR
from swarm_mission.config import load_config
from swarm_mission.geo import to_e7
from swarm_mission.mission.decision import take_decision
from swarm_mission.planning.planner import plan_next_waypoint

CASE1 = Path(__file__).resolve().parents[2] / "configs" / "case1.toml"
P = sm.Phase


def config(*sets: str):
    return load_config(CASE1, list(sets))


class Drive:
    """An AgentCore and the autopilot's clock: ``fix(x, y, rel)`` feeds one GLOBAL_POSITION_INT."""

    def __init__(self, cfg, sysid: int = 1, fan_position: int | None = None):
        self.core = ac.AgentCore(cfg, sysid, fan_position)
        self.core.restore(None)
        self.ms = 10_000
        self.wall = 100.0
        self.actions: list = []

    def feed(self, event) -> list:
        out = self.core.feed(event)
        self.actions.extend(out)
        return out

    def fix(self, x: float, y: float, rel: float, dt_ms: int = 100, boot_ms: int | None = None,
            wall_dt: float | None = None) -> list:
        self.ms = self.ms + dt_ms if boot_ms is None else boot_ms
        self.wall += dt_ms / 1000.0 if wall_dt is None else wall_dt
        g = self.core.frame.arena_to_geo(x, y, rel)  # home at the arena origin: relative = above the origin
        return self.feed(ac.PositionFix(self.ms, to_e7(g.lat), to_e7(g.lon), int(round(g.alt * 1000)),
                                        int(round(rel * 1000)), 0, 0, self.wall))

    def to_layer(self, x: float = 0.5, y: float = 0.5) -> list:
        """Connected on the ground in GUIDED and armed: the takeoff, then fixes at the layer."""
        self.fix(x, y, 0.0)
        self.feed(ac.LandedState(1))
        out = self.feed(ac.Connected("GUIDED", True))
        assert self.core.state.phase is P.TAKING_OFF
        assert any(isinstance(a, ac.Command) and a.command is sm.Command.TAKEOFF for a in out)
        return self.fix(x, y, self.core.rules.altitude_m)

    def searching(self) -> None:
        """Past the first decision, in TRANSIT."""
        self.to_layer()
        assert self.core.state.phase is P.FIRST_DECISION
        plan = next(a for a in self.actions if isinstance(a, ac.Plan))
        inputs = self.core.plan_inputs(plan.request_id, plan.first)
        decision = take_decision(plan_next_waypoint, inputs, self.core.params, self.core.rng)
        self.feed(ac.PlanComputed(plan.request_id, decision, 1.0, inputs))
        assert self.core.state.phase is P.TRANSIT


def of(actions, kind) -> list:
    return [a for a in actions if isinstance(a, kind)]


def test_start_barrier_holds_until_every_peer_is_ready():
    d = Drive(config("mission.robots=3", "agent.start_barrier_s=5"))
    out = d.to_layer()
    assert d.core.state.phase is P.TAKING_OFF and of(out, ac.SendReady)  # at the layer: READY, and hold
    d.feed(ac.SwarmNamedInt(ac.READY_NAME, 2, 1))
    assert not of(d.fix(0.5, 0.5, d.core.rules.altitude_m), ac.Plan)
    d.feed(ac.SwarmNamedInt(ac.READY_NAME, 3, 1))
    out = d.fix(0.5, 0.5, d.core.rules.altitude_m)
    assert d.core.state.phase is P.FIRST_DECISION and of(out, ac.Plan) == [ac.Plan(1, True)]
    assert d.core.tracker.mission_time() == 0.0  # the mission starts when the swarm leaves


def test_start_barrier_gives_up_after_its_time_on_both_clocks():
    d = Drive(config("mission.robots=3", "agent.start_barrier_s=5"))
    d.to_layer()
    d.feed(ac.SwarmNamedInt(ac.READY_NAME, 2, 1))
    alt = d.core.rules.altitude_m
    d.fix(0.5, 0.5, alt, dt_ms=6000, wall_dt=0.1)  # 6 s of autopilot time, but hardly any wall
    assert d.core.state.phase is P.TAKING_OFF
    d.fix(0.5, 0.5, alt, dt_ms=100, wall_dt=6.0)
    assert d.core.state.phase is P.FIRST_DECISION
    assert any("1 of 2 peers ready" in e for e in d.core.summary.events)


def test_takeoff_deadline_is_a_command_timeout():
    d = Drive(config("mission.robots=1", "agent.takeoff_timeout_s=2", "agent.command_retries=0"))
    d.fix(0.5, 0.5, 0.0)
    d.feed(ac.Connected("GUIDED", True))
    out = d.fix(0.5, 0.5, 0.1, dt_ms=2500)  # still low after the deadline (autopilot time)
    assert d.core.state.phase is P.LANDING and of(out, ac.Command) == [ac.Command(sm.Command.LAND)]


def test_t_max_ends_the_search_with_its_reason_journalled_and_the_final_broadcast():
    d = Drive(config("mission.robots=1", "mission.t_max=3"))
    d.core.journaling = True
    d.searching()
    d.feed(ac.NamedFloat(d.core.agent_cfg.signal_name, d.ms, 1.0))  # one sample not sent yet
    out = []
    for _ in range(40):
        out += d.fix(0.5, 0.5, d.core.rules.altitude_m)
    assert d.core.state.phase is P.RETURNING and d.core.state.ending_reason is sm.EndingReason.T_MAX
    assert of(out, ac.Command) == [ac.Command(sm.Command.RTL)]
    ending = [a for a in of(out, ac.Journal) if a.args[:1] == ("ending",)]
    assert len(ending) == 1 and dict(ending[0].kwargs)["why"] == "t_max"
    finals = [a.message for a in of(out, ac.Broadcast) if getattr(a.message, "waypoint", 1) is None]
    assert len(finals) == 1 and len(finals[0].observations) == 1


@pytest.mark.parametrize("policy, command", [("rtl", sm.Command.RTL), ("land", sm.Command.LAND)])
def test_stop_request_commands_the_policy_and_ends_once_the_autopilot_obeys(policy, command):
    d = Drive(config("mission.robots=1", f"agent.on_signal={policy}"))
    d.searching()
    out = d.feed(sm.StopRequested())
    assert of(out, ac.StopCommand) == [ac.StopCommand(command)] and not d.core.finished
    out = d.feed(ac.AutopilotHeartbeat(command.value.upper(), True))
    assert d.core.finished and of(out, ac.Finished)
    assert d.core.summary.reason.startswith("stopped by signal") and d.core.summary.success is False


def test_second_stop_request_and_policy_none_end_at_once():
    d = Drive(config("mission.robots=1"))
    d.searching()
    d.feed(sm.StopRequested())
    out = d.feed(sm.StopRequested())
    assert d.core.finished and of(out, ac.Finished) and "second stop request" in d.core.summary.reason
    d = Drive(config("mission.robots=1", "agent.on_signal=none"))
    d.searching()
    out = d.feed(sm.StopRequested())
    assert d.core.finished and not of(out, ac.StopCommand)


def test_a_reboot_of_the_autopilot_clock_keeps_mission_time_running():
    d = Drive(config("mission.robots=1", "mission.t_max=30"))
    d.searching()
    alt = d.core.rules.altitude_m
    for _ in range(20):
        d.fix(0.5, 0.5, alt)
    before = d.core.tracker.mission_time()
    boot = 500  # the autopilot restarted: its time_boot_ms starts again from ~0
    for _ in range(60):
        boot += 100
        d.fix(0.5, 0.5, alt, boot_ms=boot)
    after = d.core.tracker.mission_time()
    assert d.core.tracker.clock.reboots == 1
    assert after > before + 3.0  # time carried on past the reboot instead of freezing
    for _ in range(300):
        boot += 100
        d.fix(0.5, 0.5, alt, boot_ms=boot)
    assert d.core.state.ending_reason is sm.EndingReason.T_MAX  # so T_max still comes


@pytest.mark.parametrize("why, words, expected", [
    ("t_max", "vehicle 2 found the source", sm.EndingReason.T_MAX),  # the enum decides, not the words
    ("peer_found", "T_max reached", sm.EndingReason.PEER_FOUND),
])
def test_journal_replay_resumes_the_ending_by_its_enum(why, words, expected):
    d = Drive(config("mission.robots=2"))
    journal = JournalState(mission_start_ms=5_000, decisions=4, last_waypoint=(1.0, 1.0), records=10,
                           ending={"k": "ending", "reason": words, "why": why, "by": 2, "pos": [1.0, 2.0]})
    assert d.core.restore(journal, "agent-1.jsonl") is False
    d.fix(1.0, 1.0, d.core.rules.altitude_m)
    d.feed(ac.LandedState(IN_AIR))
    out = d.feed(ac.Connected("GUIDED", True))
    assert d.core.resumed and d.core.state.phase is P.RETURNING
    assert d.core.state.ending_reason is expected
    assert of(out, ac.Command)[-1] == ac.Command(sm.Command.RTL)


def test_a_journal_that_says_ended_ends_at_once():
    d = Drive(config("mission.robots=1"))
    journal = JournalState(records=3, end={"k": "end", "success": True, "reason": "done", "phase": "done"})
    assert d.core.restore(journal, "agent-1.jsonl") is True
    assert d.core.summary.success and "already ended" in d.core.summary.reason


def test_peer_plans_are_dropped_by_sysid_not_by_fan_position():
    """Fan position 2 but sysid 5: the peer with sysid 2 is a peer, and its plan is kept."""
    from swarm_mission.protocol import tunnel

    d = Drive(config("mission.robots=3", "agent.start_barrier_s=0"), sysid=5, fan_position=2)
    d.searching()
    d.feed(ac.TunnelReceived(tunnel.PlanReceived(2, 0, 1.0, (0.5, 0.5), (1.0, 1.0))))
    inputs = d.core.plan_inputs(d.core.state.plan_request, False)
    assert [p.vehicle for p in inputs.peer_plans] == [2] and inputs.fan_position == 2


@pytest.mark.parametrize("seed", [0, 7])
def test_first_decisions_match_the_fast_simulator(seed):
    """Same seed, same first decision of every robot: the fast simulator's and the agent core's
    (fed a fix at the robot's start, at its layer), and the same planner stream after it."""
    from swarm_mission.sim.engine import simulate

    # no start jitter: case1's 1 cm is below GLOBAL_POSITION_INT's resolution (1e-7 deg, 1.1 cm), so
    # the agent's fix of a jittered start is the start quantized, and the fan moves with it
    cfg = config("mission.robots=4", f"mission.seed={seed}", "mission.t_max=1", "agent.start_barrier_s=0",
                 "world.start_jitter_m=0")
    sim_first: dict[int, tuple] = {}

    def recording_planner(position, X, y, peer_plans, params, mission_time, rng, **kw):
        plan = plan_next_waypoint(position, X, y, peer_plans, params, mission_time, rng, **kw)
        sim_first.setdefault(kw["robot_index"], plan.waypoint)
        return plan

    simulate(cfg, planner=recording_planner, mapping="none")
    assert sorted(sim_first) == [1, 2, 3, 4]
    for robot in range(1, 5):
        d = Drive(cfg, sysid=robot)
        x, y = map(float, cfg.world.start_of(robot - 1))
        d.to_layer(x, y)
        plan = next(a for a in d.actions if isinstance(a, ac.Plan))
        inputs = d.core.plan_inputs(plan.request_id, plan.first)
        assert inputs.decision_index == 0 and inputs.fan_position == robot
        decision = take_decision(plan_next_waypoint, inputs, d.core.params, d.core.rng)
        assert decision.waypoint == pytest.approx(sim_first[robot], abs=1e-6)
        # the planner stream is the fast simulator's for this robot (mission.streams)
        sim_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[0].spawn(4)[robot - 1])
        assert d.core.rng.random() == sim_rng.random()


def test_the_planner_keeps_a_peer_whose_sysid_equals_our_fan_position():
    from swarm_mission.planning.params import params_from_config
    from swarm_mission.types import PeerPlan

    cfg = config("mission.robots=3")
    params = params_from_config(cfg)
    rng = np.random.default_rng(0)
    X = np.array([[0.2, 0.2], [0.4, 0.3], [0.6, 0.5], [0.3, 0.8]])
    y = np.array([0.1, 0.2, 0.3, 0.2])
    peer = PeerPlan(2, (0.5, 0.5), (1.0, 1.0), 0.0)
    plan = plan_next_waypoint((0.5, 0.5), X, y, [peer], params, 1.0, rng, robot_index=2, n_robots=3,
                              decision_index=1)
    assert plan.pending_known > 0  # the peer's leg counts (before: dropped as if it were our own)


def test_escaped_plans_are_counted_in_the_agent_summary():
    """planner.optimizer = "algorithm1-escape": a Plan with escaped=True (the stalled line-8 solve
    handed to the global search) counts once in summary.json's ``escapes``."""
    from dataclasses import replace

    d = Drive(config("mission.robots=1", "planner.optimizer=algorithm1-escape"))
    d.searching()
    assert d.core.summary.escapes == 0  # the first decision is takeFirstDecision's fan
    x, y = d.core.last_plan.waypoint
    for _ in range(30):  # arrive at the first waypoint: the next decision is asked for
        out = d.fix(x, y, d.core.rules.altitude_m)
        if of(out, ac.Plan):
            break
    plan = of(out, ac.Plan)[0]
    inputs = d.core.plan_inputs(plan.request_id, plan.first)
    decision = take_decision(plan_next_waypoint, inputs, d.core.params, d.core.rng)
    d.feed(ac.PlanComputed(plan.request_id, replace(decision, escaped=True), 1.0, inputs))
    assert d.core.state.phase is P.TRANSIT
    assert d.core.fill_summary(1.0).escapes == 1


def test_a_heard_found_reaches_the_observer_with_the_hearers_mission_time():
    """The finder's stamp is on the finder's clock; the hearer's event log needs its own (when it heard)."""
    from swarm_mission.protocol import tunnel

    d = Drive(config("mission.robots=3", "agent.start_barrier_s=0"))
    d.searching()
    d.fix(0.6, 0.6, d.core.rules.altitude_m, dt_ms=5_000)
    now = d.core.tracker.mission_time()
    d.feed(ac.TunnelReceived(tunnel.FoundReceived(3, 0, now - 4.0, (1.9, 2.3))))
    (found,) = [a for a in d.actions if isinstance(a, ac.Observe) and a.method == "on_found"]
    assert found.args[:3] == (3, now - 4.0, (1.9, 2.3)) and found.args[3] == pytest.approx(now)
