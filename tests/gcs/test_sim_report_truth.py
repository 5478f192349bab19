"""``swarm-mission sim``'s closing report tells the truth: no ``None`` for a person, counts that
say what they count, and a run whose agents were killed is not a success."""

from __future__ import annotations

from swarm_mission.gcs.sim_report import exit_status, report_lines


def vehicle(sysid, **kw):
    base = {"sysid": sysid, "final_state": "done", "crashed": False, "exit_code": 0, "success": True, "reason": None,
            "decisions": 11, "observations": 120, "tunnel_frames_sent": 30, "tunnel_frames_received": 90,
            "tunnel_frames_dropped": 0, "commands_rejected": 0, "agent_summary": True, "mission_start_sim_s": 12.0}
    return {**base, **kw}


KILLED = dict(final_state=None, crashed=True, exit_code=-9, success=None, decisions=None, observations=None,
              tunnel_frames_sent=None, tunnel_frames_received=None, tunnel_frames_dropped=None,
              commands_rejected=None, agent_summary=False)


def summary(**kw):
    base = {"found": True, "t_found": 40.2, "tau": 0.31, "finder": 2, "mapping_rmse": 0.003, "decisions": 55,
            "wall_s": 30.0, "real_time_factor": 4.8, "speedup": 5.0, "ended_by": "every agent finished",
            "interrupted": False, "notes": [], "rrd": "runs/x/mission.rrd", "rrd_note": "merged 5 agent recordings",
            "crashed_agents": [], "lockstep": {"enabled": True, "held_wall_s": 6.5, "decisions_held": 55},
            "per_vehicle": [vehicle(v) for v in range(1, 6)]}
    return {**base, **kw}


def text(s) -> str:
    return "\n".join(report_lines(s, "runs/x/summary.json"))


def test_a_killed_agent_is_reported_in_words_not_none():
    out = text(summary(per_vehicle=[vehicle(1), vehicle(2, **KILLED)]))
    assert "None" not in out
    assert "vehicle 2: CRASHED (exit -9), no summary from its agent" in out and "tunnel and command counts unknown" in out


def test_agents_killed_at_the_deadline_make_a_failed_run_even_if_none_was_called_crashed():
    """Every agent SIGKILLed after T_max + 400 s: no summaries, crashed_agents [] — not exit 0."""
    s = summary(found=True, finder=None, t_found=None, tau=None, decisions=None,
                ended_by="mission time past T_max + 400 s",
                per_vehicle=[vehicle(v, **{**KILLED, "crashed": False}) for v in range(1, 4)])
    out = text(s)
    assert exit_status(s) == 1
    assert "None" not in out and "sim: found (no agent reported by whom or when)" in out and "decisions=-" in out


def test_a_find_only_the_detector_saw_says_so():
    s = summary(finder=None, t_found=None, tau=None, detector_first={"sysid": 3, "mission_time_s": 38.0})
    assert "found (by vehicle 3's detector at 38.0 s; no agent reported the find)" in text(s)


def test_lockstep_holds_and_decisions_say_what_they_count():
    out = text(summary(decisions=55, lockstep={"enabled": True, "held_wall_s": 6.5, "decisions_held": 56}))
    assert "decisions=55" in out and "in 56 holds, one per decision begun; 55 completed" in out
    same = text(summary())
    assert "in 55 holds, one per decision begun)" in same and "completed" not in same


def test_an_interrupted_run_without_the_stubs_figures_does_not_claim_zero_holds():
    s = summary(interrupted=True, found=False, decisions=52, ended_by="interrupted",
                lockstep={"enabled": True, "held_wall_s": 0.0, "decisions_held": 0})
    out = text(s)
    assert "0 decisions" not in out and "0 holds" not in out and "hold figures were not collected" in out
    assert exit_status(s) == 130


def test_a_clean_run_exits_0_and_failures_exit_1():
    assert exit_status(summary()) == 0
    assert exit_status(summary(crashed_agents=[3])) == 1
    assert exit_status(summary(per_vehicle=[vehicle(1, success=False, reason="link lost")])) == 1
    assert exit_status(summary(ended_by="the stub exited")) == 1


def test_no_none_anywhere_for_an_all_unknown_summary():
    s = {k: None for k in summary()} | {"wall_s": 1.0, "speedup": 5.0, "found": False, "interrupted": False,
                                        "per_vehicle": [{k: None for k in vehicle(1)} | {"sysid": 1}]}
    assert "None" not in text(s)
