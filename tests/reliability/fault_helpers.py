"""Helpers for the fault matrix (tests/reliability/test_faults.py): full-stack missions through the
orchestrator (``gcs.orchestrator.Mission``: the stub and one agent process per vehicle over real
UDP on 127.0.0.1), faults through sitl_stub's control interface, and readers for what the run
leaves behind (journals, agent summaries, summary.json).

A uniquely named module (not conftest): several test folders have a conftest.py.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from sitl_stub.control import request
from swarm_mission.gcs.orchestrator import CLI, Mission, SimRequest
from swarm_mission.gcs.ports import choose_base_port

ROOT = Path(__file__).resolve().parents[2]
CASE1 = ROOT / "configs" / "case1.toml"
# Only for the wall time of a run: RTL climbs to RTL_ALT (15 m by default, in a 2.4 m arena) before
# flying home at 0.1 m/s. Nothing measured here happens during the return.
FAST_RETURN = ("sitl.rtl_alt_m=3",)


def free_base_port(vehicles: int) -> int:
    """A free stub port range in 20000..60000 (never the defaults other runs may hold)."""
    return choose_base_port(random.randrange(20000, 59000, 10), 10, vehicles)


def wait_for(pred, timeout: float, step: float = 0.05) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return False


# ---------------------------------------------------------------- reading a run


def journal(run_dir: Path, sysid: int) -> list[dict]:
    """Every complete record of agent ``sysid``'s journal (a torn last line is skipped)."""
    path = Path(run_dir) / "agents" / str(sysid) / f"agent-{sysid}.jsonl"
    records = []
    for line in path.read_bytes().split(b"\n"):
        try:
            records.append(json.loads(line))
        except ValueError:
            continue
    return records


def of_kind(records, kind: str) -> list[dict]:
    return [r for r in records if r.get("k") == kind]


def mission_start_s(records) -> float:
    """The agent's mission start on its own autopilot's boot clock, seconds (each vehicle has its own)."""
    return of_kind(records, "start")[0]["ms"] / 1000.0


def mission_starts_sim(run_dir: Path) -> dict[int, float]:
    """Every agent's mission start on the stub's sim clock (summary.json maps each boot clock onto it)."""
    s = json.loads((Path(run_dir) / "summary.json").read_text())
    return {int(v["sysid"]): v["mission_start_sim_s"] for v in s["per_vehicle"] if v["mission_start_sim_s"] is not None}


def agent_summary(run_dir: Path, sysid: int) -> dict:
    return json.loads((Path(run_dir) / "agents" / str(sysid) / "summary.json").read_text())


def observation_keys(records) -> dict[tuple[int, int], tuple[float, float, float, float]]:
    """(vehicle, seq) -> (x, y, value, t) of every obs record (first one wins, as in the agent's log)."""
    out = {}
    for r in of_kind(records, "obs"):
        out.setdefault((int(r["veh"]), int(r["seq"])), (r["x"], r["y"], r["v"], r["t"]))
    return out


def plan_delays(run_dir: Path, sysids) -> list[float]:
    """Sim seconds from each peer plan's broadcast to its receipt, from the receivers' journals: the
    plan's stamp is the sender's mission time, ``rx`` the receiver's; both are the stub's sim clock
    minus each agent's own mission start (on the sim clock: the vehicles' boot clocks differ)."""
    starts = {s: t for s, t in mission_starts_sim(run_dir).items() if s in set(sysids)}
    delays = []
    for s in sysids:
        for r in of_kind(journal(run_dir, s), "peer"):
            sender = int(r["veh"])
            if sender in starts:
                delays.append((r["rx"] + starts[s]) - (r["ts"] + starts[sender]))
    return delays


def radio_loss(summary: dict) -> tuple[int, int]:
    """(lost, offered) over every radio link of the run (the stub's counters)."""
    links = summary["radio"].values()
    return sum(v["lost"] for v in links), sum(v["sent"] - v["out_of_range"] for v in links)


SEARCH_ENDINGS = ("source_detected", "peer_found", "t_max")  # the journal's `ending` why of a search that ran out


def assert_search_ended(run_dir: Path, sysids, t_max: float, summary: dict | None = None, lossless: bool = True) -> bool:
    """Each agent in ``sysids`` ended its search as a search ends: its own detection, a peer's FOUND, or
    T_max (one ``ending`` record in its journal, its summary agreeing). Whether the source was found is
    the planner's outcome, which flips on centimetres of one sample's position; the mechanics tests
    take either. With a find, every agent that ended on a FOUND names a finder among ``sysids`` whose
    own detection ended its search inside (0, T_max), and so does ``summary`` (summary.json). On a
    lossless radio an agent reaches T_max beside a find only if the find came within a second of it
    (the FOUND still in flight); on a lossy one it may also have lost every repeat. Returns whether the
    source was found."""
    endings = {s: [r["why"] for r in of_kind(journal(run_dir, s), "ending")] for s in sysids}
    assert all(len(e) == 1 and e[0] in SEARCH_ENDINGS for e in endings.values()), endings
    agents = {s: agent_summary(run_dir, s) for s in sysids}
    finders = {s for s in sysids if endings[s] == ["source_detected"]}
    for s, a in agents.items():
        assert a["found"] == (endings[s] != ["t_max"]) and (not a["found"] or a["found_by"] in finders), \
            (s, endings[s], a["found"], a["found_by"], finders)
    for s in finders:
        assert 0 < agents[s]["t_found"] < t_max, (s, agents[s]["t_found"])
    if finders and lossless:
        late = [s for s in sysids if endings[s] == ["t_max"]]
        assert not late or min(agents[s]["t_found"] for s in finders) > t_max - 1.0, (late, endings)
    if summary is not None:
        assert summary["found"] == bool(finders) and (not finders or summary["finder"] in finders), \
            (summary["found"], summary["finder"], finders)
    return bool(finders)


# ---------------------------------------------------------------- running a mission


class Run:
    """One full-stack mission through the orchestrator, with faults scheduled on its progress.

    ``when(predicate, action)``: on each orchestrator tick (~0.2 s wall) the first pending
    predicate that holds (``predicate(run)``) has its action run once (``action(run)``), e.g. a
    fault sent to the stub's control interface once every agent has made two decisions."""

    def __init__(self, out: Path, vehicles: int, speedup: float, overrides=(), **request_kwargs):
        self.out = Path(out)
        self.overrides = [*FAST_RETURN, *overrides]
        self.request = SimRequest(config_path=CASE1, overrides=self.overrides, vehicles=vehicles, speedup=speedup,
                                  out_dir=self.out, base_port=free_base_port(vehicles), ground_url="",
                                  display=False, **request_kwargs)
        self.mission: Mission | None = None
        self.pending: list = []
        self.log: list[tuple[str, float, float]] = []  # (what, sim time, wall time) of each action
        self.ticks: list = []  # extra per-tick callbacks

    def when(self, predicate, action, name: str = "") -> "Run":
        self.pending.append((predicate, action, name or getattr(action, "__name__", "action")))
        return self

    def _tick(self, mission: Mission) -> None:
        for i, (predicate, action, name) in enumerate(self.pending):
            if predicate(self):
                del self.pending[i]
                action(self)
                self.log.append((name, self.sim_time(), time.monotonic()))
                break
        for cb in self.ticks:
            cb(self)

    def run(self) -> dict:
        self.mission = Mission(self.request)
        summary = self.mission.run(on_tick=self._tick)
        assert not self.pending, f"scheduled actions never ran: {[n for *_, n in self.pending]}"
        return summary

    # --- what an action or predicate may use
    @property
    def control_port(self) -> int:
        return self.mission.base_port - 1

    @property
    def ground_socket(self) -> int:
        return self.mission.base_port - 2

    def control(self, req: dict) -> dict:
        reply = request(self.control_port, req, timeout=2.0)
        assert reply.get("ok"), reply
        return reply

    def sim_time(self) -> float:
        return float(self.control({"op": "ping"})["sim_time"])

    def decisions(self, sysid: int) -> int:
        return self.mission.tails[sysid].decisions

    def all_decided(self, n: int, sysids=None) -> bool:
        return all(self.decisions(s) >= n for s in (sysids or self.mission.sysids))

    def fault(self, kind: str, vehicle: int, **fields) -> tuple[int, float]:
        """Inject a fault now (or at ``at``); returns (fault id, the sim time it was sent)."""
        t = self.sim_time()
        reply = self.control({"op": "fault", "kind": kind, "vehicle": vehicle, **fields})
        return reply["id"], t


def cli_env() -> dict:
    env = dict(os.environ)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault("OMP_NUM_THREADS", "1")
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def swarm_mission_cli(*args: str) -> list[str]:
    """argv for ``swarm-mission ARGS`` with this interpreter (as the orchestrator starts agents)."""
    return [sys.executable, *CLI, *args]


class Processes:
    """Children started for a test (each in its own session), stopped per group at the end."""

    def __init__(self, log_dir: Path):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = (self.log_dir / f"{name}.log").open("ab")
        proc = subprocess.Popen(argv, cwd=ROOT, env=cli_env(), stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        log.close()
        self.procs[name] = proc
        return proc

    def log_text(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text(errors="replace")

    def kill(self, name: str, sig=signal.SIGKILL) -> None:
        proc = self.procs[name]
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        proc.wait(10)

    def stop_all(self, grace: float = 10.0) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        end = time.monotonic() + grace
        for proc in self.procs.values():
            try:
                proc.wait(max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait(5)


# ---------------------------------------------------------------- reporting the measured outcome


def report(fault: str, **numbers) -> None:
    """One line per measured outcome (shown with ``pytest -s``; docs/reliability.md quotes them);
    also appended as JSON to ``$FAULT_MATRIX_OUT`` when that is set."""
    clean = {k: (round(v, 3) if isinstance(v, float) and math.isfinite(v) else v) for k, v in numbers.items()}
    print(f"\nFAULT-MATRIX {fault}: {json.dumps(clean)}")
    target = os.environ.get("FAULT_MATRIX_OUT")
    if target:
        with open(target, "a") as handle:
            handle.write(json.dumps({"fault": fault, **clean}) + "\n")
