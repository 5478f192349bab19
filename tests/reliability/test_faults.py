"""The fault matrix (issue 7; docs/reliability.md): each fault on the full stack — sitl_stub vehicles
and radio, one ``swarm-mission agent`` process per vehicle, over real MAVLink/UDP on 127.0.0.1 —
injected through sitl_stub's fault controls (the control interface at run time, or ``[[faults]]``
in the mission config), Case 1 with fixed seeds, and checked on what the run leaves behind: the
orchestrator's summary.json, each agent's journal and summary, the merged recording, the CLI's output.

Timeouts only catch hangs: a loaded or slow host costs wall time, never sim time. Lockstep is on (the default): the stub's clock holds while an agent decides, so planning wall
time and the host's load do not leak into sim time, and faults are scheduled in mission time
(``at_mission``) where the fault is about the mission. The assertions are about what the fault does
(counts, orderings, windows a few seconds wide), not tight timings, and not about the search's outcome:
whether the source is found is the planner's (chaotic) business, so each search may end by FOUND or by
T_max (``assert_search_ended``). Each test prints its measured outcome as a ``FAULT-MATRIX`` line
(``pytest -s``; ``FAULT_MATRIX_OUT=file.jsonl`` also collects them).
"""

from __future__ import annotations

import json
import math
import re
import signal
import statistics
import subprocess
import sys
import time

import pytest

from fault_helpers import (CASE1, FAST_RETURN, Processes, Run, agent_summary, assert_search_ended, free_base_port,
                           journal, mission_starts_sim, observation_keys, of_kind, plan_delays, radio_loss, report,
                           swarm_mission_cli, wait_for)
from sitl_stub.control import request
from swarm_mission.config import load_config

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SPEEDUP = 10.0
T_MAX = load_config(CASE1).mission.t_max


def _plans(run_dir, sysid):
    return of_kind(journal(run_dir, sysid), "plan")


def _vehicle(summary, sysid):
    return next(v for v in summary["per_vehicle"] if v["sysid"] == sysid)


def _recorded_events(run_dir):
    """The events of the merged recording (mission.rrd), read back with the Rerun SDK."""
    from swarm_mission.observe.rrd_reader import Recording, read_events

    return read_events(Recording(run_dir / "mission.rrd"))


# ------------------------------------------------------------------------------------------ 1


PEER_TIMEOUT_S = 10.0


KILL_AT_MISSION_S = 12.0  # every agent has made two or three decisions (legs of ≤ 5 s from t = 0)


@pytest.mark.timeout(360)
def test_two_of_five_vehicles_killed_the_rest_fly_on_and_the_dead_plans_expire(tmp_path):
    """Vehicles 4 and 5 die (stub ``kill``, ``[[faults]] at_mission``) 12 s into the mission, after
    every agent's first decisions. The three survivors search on to the end (FOUND by one of them, or
    T_max) and land. In their journals (``plan``
    records list the peers whose plans each decision used) a dead peer's plan shapes their
    decisions before the kill and while it has been silent for less than ``agent.peer_timeout_s``,
    and none after that. Under lockstep no hold outlives a dead vehicle."""
    out = tmp_path / "run"
    dead, alive = (4, 5), (1, 2, 3)
    faults = ", ".join(f'{{kind="kill", vehicle={d}, at_mission={KILL_AT_MISSION_S:g}}}' for d in dead)
    # the dead vehicles' agents hold (their autopilot link is gone for good) until the orchestrator
    # ends the mission at T_max + end_grace_sim_s and stops them (SIGTERM: an RTL that cannot go out)
    # about dead vehicles, not the optimizer: the survivors' search may end by FOUND or at T_max (the
    # literal Algorithm 1 solve can stall them at the local peak (1.559, 0.752); docs/algorithm.md,
    # "Known stall"); either way they decide on well past the dead plans' expiry
    run = Run(out, vehicles=5, speedup=SPEEDUP, overrides=[f"agent.peer_timeout_s={PEER_TIMEOUT_S:g}",
                                                           f"faults=[{faults}]"],
              end_grace_sim_s=45.0, stop_grace_s=20.0)
    s = run.run()

    assert_search_ended(out, alive, T_MAX, summary=s)  # and a find is by a survivor
    for sysid in alive:
        v = _vehicle(s, sysid)
        assert v["final_state"] == "done" and v["success"] and v["exit_code"] == 0, v
    lockstep = s["lockstep"]
    assert lockstep["enabled"] and lockstep["decisions_held"] >= sum(_vehicle(s, v)["decisions"] for v in alive)
    # no hold outlived its vehicle: a dead vehicle's open hold went at the kill, none waited for silence
    assert lockstep["released_silent"] == 0 and lockstep["holding_at_end"] == [], lockstep
    assert {e["vehicle"] for e in lockstep["releases"]} <= set(dead), lockstep["releases"]
    assert all(e["reason"] == "vehicle dead" for e in lockstep["releases"]), lockstep["releases"]
    # the kill came at the mission time asked for: the stub's mission start is the agents' t = 0
    stub_start = lockstep["mission_start_sim_s"]
    assert abs(stub_start - s["mission_start_sim_s"]) < 0.05, (stub_start, s["mission_start_sim_s"])
    t_kill_lo = t_kill_hi = stub_start + KILL_AT_MISSION_S
    expiry = {}
    starts = mission_starts_sim(out)
    for sysid in alive:
        records = journal(out, sysid)
        start = starts[sysid]  # on the stub's sim clock (each vehicle's boot clock differs)
        kill_t, kill_t_hi = t_kill_lo - start, t_kill_hi - start
        plans = of_kind(records, "plan")
        before = [p for p in plans if 1 <= p["n"] and p["t"] < kill_t]
        assert any(set(dead) <= set(p["peers"]) for p in before), \
            f"vehicle {sysid}: the doomed peers' plans never shaped a decision before the kill: {before}"
        for d in dead:
            # silence counts from the last frame heard (its last plan, with that leg's samples)
            last_heard = max(r["rx"] for r in of_kind(records, "peer") if r["veh"] == d)
            # frames already in flight still arrive after the kill: the stub's radio delivers what it
            # queued, and on a loaded machine the kill request's trip (wall) is more sim time at 10x
            assert last_heard <= kill_t_hi + 1.5
            expires = last_heard + PEER_TIMEOUT_S
            # kept while silent for less than the timeout (a plan's t is when it was sent, after the
            # planner read the table) ...
            kept = [p for p in plans if last_heard < p["t"] < expires - 0.2]
            assert all(d in p["peers"] for p in kept), (d, expires, kept)
            # ... dropped after it (+ slack for a planning step that started just before)
            later = [p for p in plans if p["t"] > expires + 3.0]
            assert later, f"vehicle {sysid}: no decision after {d}'s plan expired (plans end at {plans[-1]['t']})"
            for p in later:
                assert d not in p["peers"], f"vehicle {sysid} still used dead peer {d}'s plan: {p}"
                assert set(alive) - {sysid} <= set(p["peers"]), f"vehicle {sysid} lost a live peer: {p}"
            used = max(p["t"] for p in plans if d in p["peers"])
            without = min(p["t"] for p in plans if p["t"] > last_heard and d not in p["peers"])
            expiry[f"{sysid}<-{d}"] = dict(last_heard=round(last_heard - kill_t, 2), last_used=round(used - kill_t, 2),
                                           first_without=round(without - kill_t, 2), kept=len(kept))
            assert without >= expires - 0.2  # never dropped early
        a = agent_summary(out, sysid)
        for d in dead:
            assert f"peer {d} silent for {PEER_TIMEOUT_S:g} s: its plan no longer counts" in a["events"], a["events"]
        assert a["peers"]["plans_expired"] >= len(dead)
    for sysid in dead:  # their agents saw the autopilot go silent and held
        a = agent_summary(out, sysid)
        assert a["link_losses"] == 1 and any("link lost" in e for e in a["events"]), a["events"]
    report("kill 2 of 5", tau=s["tau"], t_found=s["t_found"], finder=s["finder"],
           t_kill=t_kill_lo - s["mission_start_sim_s"], peer_timeout_s=PEER_TIMEOUT_S,
           holds_released_dead=lockstep["released_vehicle_dead"], held_wall_s=lockstep["held_wall_s"],
           seconds_after_the_kill=expiry,
           survivors_decisions={v: _vehicle(s, v)["decisions"] for v in alive}, wall_s=s["wall_s"])


# ------------------------------------------------------------------------------------------ 2


@pytest.mark.timeout(360)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_radio_loss_30_percent_with_half_a_second_latency_loses_and_delays_but_the_swarm_shares(tmp_path, seed):
    """The same seed lossless and with radio.loss = 0.3, radio.latency_s = 0.5: the stub lost about
    30 % of the packets, plans reached the peers 0.5 s (sim) later, peers' samples still arrived and
    every search ended as a search ends (FOUND, or T_max; a vehicle that lost every FOUND repeat
    searches on to T_max)."""
    seeds = [f"mission.seed={seed}", f"sitl.seed={seed}"]
    runs = {}
    for name, radio in (("lossless", []), ("lossy", ["radio.loss=0.3", "radio.latency_s=0.5"])):
        out = tmp_path / name
        s = Run(out, vehicles=5, speedup=SPEEDUP, overrides=[*seeds, *radio]).run()
        assert not s["crashed_agents"], s["notes"]
        assert_search_ended(out, range(1, 6), T_MAX, summary=s, lossless=not radio)
        for v in s["per_vehicle"]:
            assert v["final_state"] == "done" and v["success"], v
            assert v["observations"] > v["observations_own"]  # peers' samples arrived
        lost, offered = radio_loss(s)
        delays = plan_delays(out, range(1, 6))
        runs[name] = dict(s=s, lost=lost, offered=offered, delay=statistics.median(delays), min_delay=min(delays),
                          max_delay=max(delays), p10_delay=statistics.quantiles(delays, n=10)[0],
                          heard_found=sum(1 for v in s["per_vehicle"] if v["found"]))
    assert runs["lossless"]["lost"] == 0 and runs["lossless"]["delay"] < 0.3
    lossy = runs["lossy"]
    assert lossy["offered"] > 200 and 0.2 < lossy["lost"] / lossy["offered"] < 0.4, (lossy["lost"], lossy["offered"])
    # Each delay is two agents' mission-time stamps apart, and a stamp is off by up to ~0.1 s of sim (the
    # lossless run: -0.09 to +0.04 s around 0 in a fresh-clone CI run; one lossy plan there read 0.314 s
    # against 0.43-0.56 s for the other 124). So: every plan slower than any lossless one (the latency
    # applies to all), nine in ten past 0.35 s, and the median at the 0.5 s latency.
    assert lossy["min_delay"] > runs["lossless"]["max_delay"] + 0.1, (lossy["min_delay"], runs["lossless"]["max_delay"])
    assert lossy["p10_delay"] > 0.35 and 0.45 < lossy["delay"] < 1.5, (lossy["p10_delay"], lossy["delay"])
    report(f"radio loss 0.3 + latency 0.5 s, seed {seed}",
           tau_lossless=runs["lossless"]["s"]["tau"], tau_lossy=lossy["s"]["tau"],
           t_found_lossless=runs["lossless"]["s"]["t_found"], t_found_lossy=lossy["s"]["t_found"],
           finder_lossless=runs["lossless"]["s"]["finder"], finder_lossy=lossy["s"]["finder"],
           packets_lost=lossy["lost"], packets_offered=lossy["offered"],
           plan_delay_median_s=lossy["delay"], plan_delay_lossless_s=runs["lossless"]["delay"],
           vehicles_knowing_found_lossy=lossy["heard_found"],
           wall_s=[runs["lossless"]["s"]["wall_s"], lossy["s"]["wall_s"]])


# ------------------------------------------------------------------------------------------ 3

FREEZE_S = 10.0  # sim seconds
FREEZE_SPEEDUP = 5.0  # 10 s of sim is 2 s of wall
LINK_TIMEOUT_S = 5.0  # the default watchdog, in the autopilot's seconds (1 s of wall at 5x)
SILENT = re.compile(r"autopilot silent for ([0-9.]+) s \(timeout ([0-9.]+) s\): link lost")


def _frozen_run(out, on_link_loss):
    run = Run(out, vehicles=2, speedup=FREEZE_SPEEDUP,
              overrides=[f"agent.link_timeout_s={LINK_TIMEOUT_S:g}", f"agent.on_link_loss={on_link_loss}",
                         "mission.t_max=40"])
    frozen = {}

    def freeze(r):
        at = r.sim_time() + 0.1
        r.control({"op": "fault", "kind": "freeze", "vehicle": 1, "at": at, "duration": FREEZE_S,
                   "links": ["autopilot"]})
        frozen["at"] = at

    run.when(lambda r: r.decisions(1) >= 2, freeze, "freeze vehicle 1's autopilot link")
    s = run.run()
    a = agent_summary(out, 1)
    silences = [float(m.group(1)) for m in map(SILENT.search, a["events"]) if m]
    assert a["link_losses"] == 1 and len(silences) == 1, a["events"]
    # noticed once the autopilot had been silent for the timeout (its seconds), one watchdog poll
    # later at most (≤ 0.25 s of wall = 1.25 s of sim at 5x, + slack for a loaded machine)
    assert LINK_TIMEOUT_S <= silences[0] < LINK_TIMEOUT_S + 2.0, silences
    freeze_t = frozen["at"] - mission_starts_sim(out)[1]  # vehicle 1's mission time
    return s, a, silences[0], freeze_t


@pytest.mark.timeout(300)
def test_frozen_autopilot_link_holds_then_resumes(tmp_path):
    """on_link_loss = hold: no decision while the link is down, a re-plan from where the vehicle is
    as soon as it is back, the mission finishes; the loss and the restore are in the summary's
    events and in the recording."""
    out = tmp_path / "run"
    s, a, silence, freeze_t = _frozen_run(out, "hold")
    plans = [p["t"] for p in _plans(out, 1)]
    during = [t for t in plans if freeze_t + 0.5 < t < freeze_t + FREEZE_S - 0.1]
    assert not during, f"decisions while the link was down: {during} (freeze {freeze_t:.1f} s + {FREEZE_S:g})"
    resumed = [t for t in plans if t >= freeze_t + FREEZE_S - 0.1]
    assert resumed and resumed[0] < freeze_t + FREEZE_S + 3.0, (freeze_t, plans)
    events = a["events"]
    lost = next(i for i, e in enumerate(events) if SILENT.search(e))
    restored = next(i for i, e in enumerate(events) if e.startswith("autopilot link restored (GUIDED, armed)"))
    assert lost < restored, events
    assert a["final_phase"] == "done" and a["success"], (a["final_phase"], a["reason"])
    assert _vehicle(s, 2)["final_state"] == "done" and _vehicle(s, 2)["success"]
    texts = [(e.vehicle, e.text) for e in _recorded_events(out)]
    assert (1, events[lost]) in texts and (1, events[restored]) in texts, texts[-20:]
    assert any(v == 1 and "link_lost_hold" in t for v, t in texts) and \
        any(v == 1 and "link restored: re-planning from here" in t for v, t in texts)
    report("autopilot link frozen 10 s, hold", silence_at_detection_s=silence, link_timeout_s=LINK_TIMEOUT_S,
           speedup=FREEZE_SPEEDUP, freeze_mission_t=freeze_t, first_plan_after_restore_s=resumed[0] - freeze_t - FREEZE_S,
           outcome=a["reason"], found=s["found"], events=a["events"], wall_s=s["wall_s"])


@pytest.mark.timeout(300)
def test_frozen_autopilot_link_with_on_link_loss_rtl_returns_and_lands(tmp_path):
    """on_link_loss = rtl: the agent ends its search on the loss, its RTL gets through once the link
    is back, the vehicle lands; the other vehicle searches on."""
    out = tmp_path / "run"
    s, a, silence, freeze_t = _frozen_run(out, "rtl")
    records = journal(out, 1)
    assert [r["reason"] for r in of_kind(records, "ending")] == ["autopilot link lost (on_link_loss = rtl)"]
    assert not [p for p in of_kind(records, "plan") if p["t"] > freeze_t + 0.5]
    assert a["final_phase"] == "done" and a["reason"] == "autopilot link lost (on_link_loss = rtl)", a["reason"]
    assert a["commands"]["accepted"] >= 4  # GUIDED, arm, takeoff, and the RTL
    v2 = _vehicle(s, 2)
    assert v2["final_state"] == "done" and v2["success"] and v2["decisions"] > a["decisions"]
    report("autopilot link frozen 10 s, rtl", silence_at_detection_s=silence, link_timeout_s=LINK_TIMEOUT_S,
           speedup=FREEZE_SPEEDUP, freeze_mission_t=freeze_t, outcome=a["reason"], final_phase=a["final_phase"],
           vehicle1_decisions=a["decisions"], vehicle2=(v2["reason"], v2["decisions"]), events=a["events"],
           wall_s=s["wall_s"])


# ------------------------------------------------------------------------------------------ 4

# The restarted agent must rejoin a mission that is still on, or it has nothing to resume (in one CI
# run the swarm had found the source before it was back: no new sample). No robot can detect the
# source before it has flown from the start to within the detection radius at V: 29.2 s of Case 1.
# The kill comes after the 3rd decision (t <= 10 s plus two samples), then 1 s of wall passes and a
# new process starts (1–3 s of wall to import and connect on the shared 2-core machine under load):
# at 2x that is 4–8 s of sim, a rejoin by about t = 20 s, 9 s of sim (4.5 s of wall) before the
# earliest find. The test asserts that margin instead of hoping for it. (At 10x the same 2–4 s of
# wall were 20–40 s of sim: the rejoin raced the find.)
RESTART_SPEEDUP = 2.0


@pytest.mark.timeout(420)
def test_agent_process_killed_and_restarted_resumes_from_its_journal(tmp_path):
    """The CLI, as a user runs it: ``sitl-stub`` and three ``swarm-mission agent`` processes.
    Agent 2 is SIGKILLed mid-leg after three decisions and started again with the same journal 1 s (2 s
    of sim) later. It resumes in the air, before anyone can have found the source; every sample it
    knew is still known, sample by sample; its own samples not yet broadcast at the kill reach the
    peers; its sequence numbers carry on; the search then ends as a search ends (FOUND or T_max).
    (tests/agent_shell/test_restart.py checks the same in one process, on the agent's memory.)"""
    config = load_config(CASE1)
    world = config.world
    earliest_find = (math.dist(world.start, world.source) - world.detection_radius - world.start_jitter_m) \
        / config.mission.speed
    procs = Processes(tmp_path / "logs")
    base = free_base_port(3)
    sets = [a for o in [*FAST_RETURN, "mission.robots=3", f"sitl.speedup={RESTART_SPEEDUP:g}"] for a in ("--set", o)]
    journals = {s: tmp_path / "agents" / str(s) for s in (1, 2, 3)}

    def agent_argv(s):
        port = base + 10 * (s - 1)
        return swarm_mission_cli("agent", "--config", "configs/case1.toml", "--sysid", str(s),
                                 "--autopilot", f"udpout:127.0.0.1:{port}", "--swarm", f"udpout:127.0.0.1:{port + 1}",
                                 "--journal", str(journals[s]), *sets)

    try:
        procs.start("stub", [sys.executable, "-m", "sitl_stub.cli", "--config", "configs/case1.toml", "--vehicles", "3",
                             "--speedup", f"{RESTART_SPEEDUP:g}", "--base-port", str(base), "--ground", "", *sets])
        assert wait_for(lambda: _ping(base - 1), 15), procs.log_text("stub")
        for s in (1, 2, 3):
            procs.start(f"agent-{s}", agent_argv(s))
        path2 = journals[2] / "agent-2.jsonl"

        def mid_leg():  # three decisions made, and two samples into the next leg (not broadcast yet)
            if not path2.exists():
                return False
            records = journal(tmp_path, 2)
            plans = [i for i, r in enumerate(records) if r["k"] == "plan"]
            return len(plans) >= 3 and sum(1 for r in records[plans[-1]:] if r["k"] == "obs" and r["veh"] == 2) >= 2

        assert wait_for(mid_leg, 60, step=0.02), procs.log_text("agent-2")
        procs.kill("agent-2")  # SIGKILL: no cleanup, no final broadcast, maybe a torn last line
        before_bytes = path2.read_bytes()
        before = observation_keys(journal(tmp_path, 2))
        plans_before = len(of_kind(journal(tmp_path, 2), "plan"))
        own_before = {k: v for k, v in before.items() if k[0] == 2}
        sent_through = max((r["seq"] for r in of_kind(journal(tmp_path, 2), "sent")), default=-1)
        time.sleep(1.0)
        state = request(base - 1, {"op": "state", "vehicle": 2})
        assert state["armed"] and not state["landed"] and state["mode"] == 4, state  # flying on in GUIDED
        procs.start("agent-2-restarted", agent_argv(2))
        for name in ("agent-1", "agent-3", "agent-2-restarted"):  # T_max + the return: 130 s of sim, 65 s of wall
            procs.procs[name].wait(150)
    finally:
        procs.stop_all()
    for name in ("agent-1", "agent-3", "agent-2-restarted"):
        assert procs.procs[name].returncode == 0, procs.log_text(name)

    a2 = agent_summary(tmp_path, 2)
    assert a2["resumed"] and a2["journal"]["replayed_records"] > 0
    assert f"resumed from journal: {len(before)} observations, {plans_before} decisions" in a2["events"], a2["events"]
    assert any(e.startswith("connected: GUIDED, armed, airborne") for e in a2["events"])  # no second takeoff
    after_records = journal(tmp_path, 2)
    after = observation_keys(after_records)
    # it rejoined a mission still on: its first decision after the restart came well before any find
    plans_after = of_kind(after_records, "plan")
    assert len(plans_after) > plans_before, a2["events"]
    rejoined = plans_after[plans_before]["t"]
    assert rejoined < earliest_find - 3.0, (rejoined, earliest_find)
    # the journal kept what was there (up to a line torn by the kill), and the agent appended to it
    intact = before_bytes[: before_bytes.rfind(b"\n") + 1]
    assert path2.read_bytes().startswith(intact)
    missing = [k for k, v in before.items() if after.get(k) != v]
    assert not missing, f"{len(missing)} samples known before the kill are gone or changed: {missing[:5]}"
    assert a2["observations_total"] == len(after) > len(before)  # what it held at the end = its journal
    new_own = sorted(k[1] for k in after if k[0] == 2 and k not in before)
    assert new_own and new_own[0] > max(k[1] for k in own_before)  # seq carries on
    assert a2["decisions"] > plans_before
    # the peers got every own sample of agent 2 from before the kill, including those it had not
    # broadcast yet (only the restarted agent could send them), with the codec's precision
    unsent = [k for k in own_before if k[1] > sent_through]
    assert unsent  # the kill came mid-leg: these only reach the peers if the restarted agent sends them
    for peer in (1, 3):
        theirs = observation_keys(journal(tmp_path, peer))
        for k, (x, y, value, t) in own_before.items():
            assert k in theirs, f"vehicle {peer} never got sample {k} of vehicle 2"
            px, py, pv, pt = theirs[k]
            assert abs(px - x) < 1e-3 and abs(py - y) < 1e-3 and abs(pv - value) < 1e-3 * max(1, abs(value))
    for s in (1, 3):
        assert agent_summary(tmp_path, s)["success"]
    assert_search_ended(tmp_path, (1, 2, 3), T_MAX)
    report("agent process killed and restarted", rejoined_mission_t=rejoined, earliest_find_t=earliest_find, samples_before=len(before), own_before=len(own_before),
           own_unsent_at_kill=len(unsent), samples_after=len(after), decisions_before=plans_before,
           decisions_after=a2["decisions"], found=a2["found"], found_by=a2["found_by"], torn_bytes=len(before_bytes) - len(intact))


def _ping(port):
    try:
        return request(port, {"op": "ping"}, timeout=0.3).get("ok")
    except (OSError, ValueError):
        return False


# ------------------------------------------------------------------------------------------ 5


@pytest.mark.timeout(300)
def test_arming_denied_on_one_vehicle_the_others_fly_on(tmp_path):
    """``[[faults]] kind = "deny_arm"`` on vehicle 2 (``swarm-mission sim`` as a user runs it): its
    agent gives up after its retries with the autopilot's answer in the reason, which the command
    prints and summary.json carries; the other two fly the search to its end (FOUND by one of them,
    or T_max); the exit status says a vehicle failed."""
    out = tmp_path / "run"
    argv = swarm_mission_cli("sim", "configs/case1.toml", "--vehicles", "3", "--speedup", f"{SPEEDUP:g}",
                             "--out", str(out), "--ground", "", "--no-display", "--base-port", str(free_base_port(3)),
                             "--set", 'faults=[{kind="deny_arm", vehicle=2}]', *[a for o in FAST_RETURN for a in ("--set", o)],
                             # a refused ARM is retried for arm_ready_timeout_s (90 s: the firmware's start-up); short here
                             "--set", "agent.arm_ready_timeout_s=4")
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=110)
    text = proc.stdout + proc.stderr
    s = json.loads((out / "summary.json").read_text())
    v2 = _vehicle(s, 2)
    reason = "arm rejected (MAV_RESULT_FAILED: Fault injected (deny_arm)) 3 times"  # with the autopilot's reason
    assert v2["final_state"] == "failed" and v2["success"] is False and v2["reason"] == reason, v2
    assert v2["exit_code"] == 1 and not v2["crashed"] and v2["commands_rejected"] >= 3
    assert v2["arming"]["reasons"] == ["Fault injected (deny_arm)"], v2["arming"]
    assert f"vehicle 2: failed (exit 1): {reason}" in text, text
    assert_search_ended(out, (1, 3), T_MAX, summary=s)  # about a refused arm: the search may end either way
    for sysid in (1, 3):
        v = _vehicle(s, sysid)
        assert v["final_state"] == "done" and v["success"] and v["decisions"] >= 3, v
    assert proc.returncode == 1, text  # docs/cli.md: an agent ended unsuccessfully
    report("arming denied on vehicle 2", message=f"vehicle 2: failed (exit 1): {reason}", tau=s["tau"],
           t_found=s["t_found"], finder=s["finder"], exit_status=proc.returncode, wall_s=s["wall_s"])


# ------------------------------------------------------------------------------------------ 6


@pytest.mark.timeout(300)
def test_rtl_all_during_a_mission_every_vehicle_acks_and_lands(tmp_path):
    """``swarm-mission rtl-all --connect udpout:127.0.0.1:B-2`` (the stub's ground socket) once every
    agent has made two decisions: every vehicle accepts, switches to RTL, lands and disarms; each
    agent ends its mission with "operator RTL"."""
    out = tmp_path / "run"
    run = Run(out, vehicles=3, speedup=SPEEDUP)
    rtl = {}
    states: dict[int, list] = {1: [], 2: [], 3: []}

    def rtl_all(r):
        rtl["proc"] = subprocess.Popen(
            swarm_mission_cli("rtl-all", "--connect", f"udpout:127.0.0.1:{r.ground_socket}", "--expect", "3",
                              "--wait", "5"), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        rtl["sim"] = r.sim_time()

    def watch(r):
        if "sim" in rtl:
            for sysid in states:
                st = r.control({"op": "state", "vehicle": sysid})
                states[sysid].append((r.sim_time(), st["mode"], st["armed"], st["landed"], st["position"], st["home"]))

    run.when(lambda r: r.all_decided(2), rtl_all, "rtl-all")
    run.ticks.append(watch)
    try:
        s = run.run()
        text, _ = rtl["proc"].communicate(timeout=30)
    finally:
        if "proc" in rtl and rtl["proc"].poll() is None:
            rtl["proc"].kill()
    assert rtl["proc"].returncode == 0, text
    assert "3 vehicle(s)" in text
    for sysid in (1, 2, 3):
        assert re.search(rf"vehicle {sysid}: ACCEPTED after [0-9.]+ s; mode now RTL", text), text
        v = _vehicle(s, sysid)
        assert v["final_state"] == "done" and v["success"] and v["reason"] == "operator RTL", v
        assert [r["reason"] for r in of_kind(journal(out, sysid), "ending")] == ["operator RTL"]
        last = states[sysid][-1]
        assert not last[2] and last[3], last  # disarmed, on the ground
        assert abs(last[4][0] - last[5][0]) < 0.3 and abs(last[4][1] - last[5][1]) < 0.3, last  # at home
        assert any(m == 6 for _, m, *_ in states[sysid])  # flew in RTL
    assert not s["found"]  # the operator ended the search before anyone found the source
    landed_at = {sysid: next(t for t, _, armed, landed, *_ in states[sysid] if landed and not armed) - rtl["sim"]
                 for sysid in states}
    report("rtl-all during the mission", rtl_all_output=[line.strip() for line in text.splitlines() if "vehicle" in line],
           landed_and_disarmed_after_sim_s=landed_at, wall_s=s["wall_s"])
