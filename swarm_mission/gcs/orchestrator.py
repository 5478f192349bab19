"""Full-stack simulation: sitl_stub vehicles and radio, N mission agents, the ground watching.

``Mission(request).run()`` does, in order:

1. loads the config (``--set`` overrides, ``mission.robots`` = vehicles, ``sitl.speedup``) and
   picks the stub's port range (its default, or a free one if that is busy);
2. starts ``sitl-stub`` as a child process and waits until its control interface answers;
3. starts the agents — one ``swarm-mission agent`` process per vehicle, or one
   ``agent_host`` process running them all as asyncio tasks (``in_process``);
4. watches from the stub's ground socket (as a ground peer, so a QGC on 14550 still sees the
   vehicles) and the agents' journals, with a live table, until every agent has exited, or a
   deadline passes (then the agents are told to stop: SIGTERM, i.e. RTL);
5. stops everything — also on Ctrl-C, SIGTERM or a crash — agents first, then the autopilots,
   SIGTERM then SIGKILL per process group (``processes.ProcessSet``);
6. writes ``summary.json`` (``run_summary``) and, when the agents left recordings, ``mission.rrd``.

Every child runs in its own session and is recorded in ``pids.json``; on Linux each also gets
SIGTERM should the orchestrator die without cleaning up (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from swarm_mission.config import DEFAULT_CONFIG, load_config
from swarm_mission.geo import arena_frame

from .ardupilot_backend import AUTOPILOT_PREFIX
from .groundlink import Fleet, FleetWatcher, GroundLink
from .journal_tail import JournalTail
from .parent_death import die_with_parent
from .ports import claim_ground, reserve_ports
from .processes import ProcessSet
from .run_summary import agent_dir, build_summary
from .stop_signals import StopSignals

ROOT = Path(__file__).resolve().parents[2]
# ``python -m swarm_mission.gcs.cli`` would run cli.py as __main__, a second copy of the module
# whose UserError the commands (importing swarm_mission.gcs.cli) do not raise: errors would be
# tracebacks instead of one line and exit 2. Calling main() of the imported module avoids that.
CLI = ["-c", "import sys; from swarm_mission.gcs.cli import main; sys.exit(main(sys.argv[1:]))"]
STUB = "stub"
HOST = "agents"  # the one child of --in-process
# how long sim listens at its ground destination for other vehicles first: autopilots send HEARTBEAT at 1 Hz
GROUND_LISTEN_S = 1.2


class MissionError(Exception):
    """The mission could not run (the stub did not come up); one line for the user."""


@dataclass
class SimRequest:
    config_path: Path = DEFAULT_CONFIG
    overrides: list = field(default_factory=list)
    vehicles: int | None = None
    speedup: float | None = None
    out_dir: Path | None = None  # None: ./runs/<timestamp>
    in_process: bool = False
    base_port: int | None = None  # None: sitl.base_port, or a free range if that is busy
    ground_url: str | None = None  # None: sitl.ground_url (QGC's 14550); "" sends nowhere
    display: bool | None = None  # None: a live table when stdout is a terminal
    wall_timeout_s: float | None = None  # None: from T_max and the speedup
    live_url: str | None = None  # a Rerun viewer's gRPC URL: the agents stream their recordings there too
    end_grace_sim_s: float = 400.0  # after T_max: RTL and landing time before the agents are told to stop
    stop_grace_s: float = 10.0  # SIGTERM -> SIGKILL, wall s


def default_run_dir() -> Path:
    return Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")


class Mission:
    def __init__(self, request: SimRequest, console=None):
        self.req = request
        self.console = console
        path = Path(request.config_path)
        overrides = list(request.overrides)
        base = load_config(path, overrides)
        self.vehicles = int(request.vehicles or base.sitl.vehicles or base.mission.robots)
        self.speedup = float(request.speedup if request.speedup is not None else base.sitl.speedup)
        # every process reads the same mission: the agents need the swarm size (first-decision fan)
        self.overrides = overrides + [f"mission.robots={self.vehicles}", f"sitl.speedup={self.speedup}"]
        self.config = load_config(path, self.overrides)
        self.config_path = path
        self.run_dir = Path(request.out_dir) if request.out_dir else default_run_dir()
        self.sysids = list(range(1, self.vehicles + 1))
        # SIGINT/SIGTERM from the first spawn to the summary (stop_signals): never lost mid-spawn
        self.stop = StopSignals()
        self.procs = ProcessSet(self.run_dir / "logs", self.run_dir / "pids.json", spawning=self.stop.spawning)
        geo = self.config.geo
        # tracks: every fix the ground hears, so mission.rrd holds the flights past the agents' last
        # logged position (the return and the landing after a find or T_max)
        self.fleet = Fleet(arena_frame(geo.origin_lat, geo.origin_lon, geo.origin_alt),
                           signal_name=self.config.sitl.signal_name, detector_name=self.config.sitl.detector_name,
                           tracks={})
        self.tails = {s: JournalTail(self._journal_path(s), s) for s in self.sysids}
        self.exit_codes: dict[int, int | None] = {}
        self.crashed: dict[int, bool] = {}
        self.notes: list[str] = []  # what happened, for the report and summary.json
        self.radio: dict = {}
        self.lockstep: dict = {}  # the stub's lockstep counters, as last polled
        self.link_counts: dict = {}  # the stub's per-vehicle link counters ("ap_rx": heard from the agent)
        self.sim_time = 0.0
        self.epoch_unix_s: float | None = None  # the stub's SYSTEM_TIME at sim time 0 (its stats)
        self.boot_offsets: dict[int, float] = {}  # per vehicle: its boot clock minus the stub's sim clock
        self.ended_by = ""
        self.base_port = None
        self.ground = None  # ports.GroundClaim once the run has claimed its ground destination
        self.stub_name = STUB
        from .recording import new_recording_id

        self.recording_id = new_recording_id(self.config.name or "mission")
        self._reported: set[str] = set()
        self.autopilot_exits: dict[int, dict] = {}  # the ArduPilot backend: binaries that exited, by sysid

    # ------------------------------------------------------------------ setup
    def _journal_path(self, sysid: int) -> Path:
        from swarm_mission.agent.journal import journal_path

        return journal_path(agent_dir(self.run_dir, sysid), sysid)

    def _env(self) -> dict:
        env = dict(os.environ)
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        env.setdefault("OMP_NUM_THREADS", "1")
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
        return env

    def _spawn(self, name: str, argv: list[str], pass_fds=()):
        return self.procs.start(name, argv, env=self._env(), preexec=die_with_parent, pass_fds=pass_fds)

    def claim_ground(self) -> None:
        """This run's ground destination: the requested one, or the next one no other run holds."""
        if self.ground is not None:
            return
        sitl = self.config.sitl
        requested = sitl.ground_url if self.req.ground_url is None else self.req.ground_url
        # listen a moment first: a real SITL (or another tool) already sending vehicles there
        self.ground = claim_ground(requested, listen_s=GROUND_LISTEN_S)
        if self.ground.moved:
            holder = self.ground.taken_by or ""
            by = holder if holder.startswith("vehicles") else f"another swarm-mission run (pid {holder})"
            self.notes.append(f"ground traffic goes to {self.ground.url}: {requested} is used by {by}; a GCS "
                              f"there would merge both swarms' vehicles 1..{self.vehicles}")

    def start_stub(self) -> None:
        """Reserve the stub's ports by binding them here, then hand the bound sockets to the stub
        (``--inherit-sockets``): no other process can take one between our choice and its use."""
        sitl = self.config.sitl
        last = ""
        for attempt in range(3):  # the stub failed for another reason (its log says): once more
            reservation = reserve_ports(self.req.base_port or sitl.base_port, sitl.port_step, self.vehicles)
            self.base_port = reservation.base_port
            name = STUB if attempt == 0 else f"{STUB}-{attempt}"
            argv = [sys.executable, "-m", "sitl_stub.cli", "--config", str(self.config_path),
                    "--vehicles", str(self.vehicles), "--speedup", str(self.speedup),
                    "--base-port", str(self.base_port), "--ground", self.ground.url,
                    "--inherit-sockets", reservation.handover()]
            for o in self.overrides:
                argv += ["--set", o]
            try:
                child = self._spawn(name, argv, pass_fds=reservation.fds())
            finally:
                reservation.release()  # the stub holds its own copies now
            if self._wait_stub_ready(child):
                self.stub_name = name
                return
            last = child.tail()
            self.procs.stop([name], 2.0)
        raise MissionError(f"sitl-stub did not start: {last or 'no output'}")

    def start_autopilots(self) -> None:
        """The backend (sitl.autopilot): sitl-stub, or the ArduPilot SITL binaries behind a payload relay."""
        if self.config.sitl.autopilot != "ardupilot":
            return self.start_stub()
        from .ardupilot_backend import BackendError, start

        try:
            self.stub_name = start(self)
        except BackendError as exc:
            raise MissionError(str(exc)) from None

    def _wait_stub_ready(self, child, timeout_s: float = 15.0) -> bool:
        from sitl_stub.control import request

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.stop.check()
            if child.returncode() is not None:
                return False
            try:
                if request(self.base_port - 1, {"op": "ping"}, timeout=0.3).get("ok"):
                    return True
            except (OSError, ValueError):
                time.sleep(0.1)
        return False

    def start_agents(self) -> None:
        step = self.config.sitl.port_step
        sets = [a for o in self.overrides for a in ("--set", o)]
        if self.req.in_process:
            argv = [sys.executable, "-m", "swarm_mission.gcs.agent_host", "--config", str(self.config_path),
                    "--base-port", str(self.base_port), "--run-dir", str(self.run_dir),
                    "--sysids", ",".join(map(str, self.sysids)), "--recording-id", self.recording_id, *sets]
            if self.req.live_url:
                argv += ["--live-url", self.req.live_url]
            self._spawn(HOST, argv)
            self._send_live_layout()
            return
        from .recording import agent_command_options, agent_rrd

        record = {"--rrd", "--recording-id"} <= agent_command_options()
        for s in self.sysids:
            port = self.base_port + step * (s - 1)
            directory = agent_dir(self.run_dir, s)
            argv = [sys.executable, *CLI, "agent", "--config", str(self.config_path),
                    "--sysid", str(s), "--autopilot", f"udpout:127.0.0.1:{port}",
                    "--swarm", f"udpout:127.0.0.1:{port + 1}", "--journal", str(directory),
                    "--summary", str(directory / "summary.json"), *sets]
            if record:
                argv += ["--rrd", str(agent_rrd(self.run_dir, s)), "--recording-id", self.recording_id]
                if self.req.live_url:
                    argv += ["--live-url", self.req.live_url]
            self._spawn(f"agent-{s}", argv)
        self._send_live_layout()

    def _send_live_layout(self) -> None:
        """With a live viewer: the swarm's blueprint and the ground truth, which no agent sends."""
        if not self.req.live_url:
            return
        from swarm_mission.world import SignalField
        from swarm_mission.observe.rerun_streams import send_live_layout

        try:
            send_live_layout(self.req.live_url, self.recording_id, self.sysids, self.config,
                             SignalField(self.config.world))
        except Exception as exc:  # noqa: BLE001 - the viewer is a nicety: the mission flies on without it
            self.notes.append(f"live viewer at {self.req.live_url}: {exc}")

    def agent_names(self) -> list[str]:
        return [HOST] if self.req.in_process else [f"agent-{s}" for s in self.sysids]

    # ------------------------------------------------------------------ watching
    def watch(self, on_tick=None) -> None:
        link = GroundLink(f"udpout:127.0.0.1:{self.base_port - 2}")  # a ground peer of the stub
        watcher = FleetWatcher(link, self.fleet, rate_hz=1.0)
        t_max = self.config.mission.t_max
        # the limit counts wall time the clock ran: a lockstep hold (agents deciding) costs wall, not sim
        wall_limit = self.req.wall_timeout_s or ((t_max + self.req.end_grace_sim_s + 120.0) / self.speedup + 60.0)
        wall_deadline = time.monotonic() + wall_limit
        next_stats = 0.0
        try:
            while True:
                self.stop.check()
                watcher.run_for(0.2)
                now = time.monotonic()
                if now >= next_stats:
                    next_stats = now + 0.5
                    self._poll_stats()
                for tail in self.tails.values():
                    tail.poll()
                self._check_agents()
                if on_tick is not None:
                    on_tick(self)
                if self._check_autopilots():
                    self.ended_by = "every ArduPilot SITL instance exited"
                    return
                stub = self.procs.children[self.stub_name]
                if stub.returncode() is not None:
                    self.ended_by = "the stub exited"
                    self.notes.append(f"sitl-stub exited early with status {stub.returncode()} (logs/{stub.log_path.name})")
                    return
                if not self.procs.alive(self.agent_names()):
                    self.ended_by = "every agent finished"
                    return
                mission_t = self.mission_time() or 0.0
                if mission_t > t_max + self.req.end_grace_sim_s:
                    self.ended_by = f"mission time past T_max + {self.req.end_grace_sim_s:g} s"
                    return
                if now - float(self.lockstep.get("held_wall_s") or 0.0) > wall_deadline:
                    held = self.lockstep.get("held_wall_s") or 0.0
                    self.ended_by = f"wall-clock limit of {wall_limit:.0f} s" + (
                        f" (plus {held:.0f} s held by lockstep)" if held else "")
                    return
        finally:
            link.close()

    def _poll_stats(self) -> None:
        """The stub's sim time, radio and lockstep counters (control interface); kept if it does not answer."""
        if self.base_port is None or self.stub_name not in self.procs.children:
            return
        from sitl_stub.control import request

        try:
            stats = request(self.base_port - 1, {"op": "stats"}, timeout=0.5)
        except (OSError, ValueError):
            return
        self.sim_time, self.radio = stats.get("sim_time", self.sim_time), stats.get("radio", self.radio)
        self.link_counts = stats.get("per_vehicle") or self.link_counts
        self.epoch_unix_s = stats.get("epoch_unix_s", self.epoch_unix_s)
        per = stats.get("per_vehicle") or {}
        self.boot_offsets = {int(s): float(v["boot_offset_s"]) for s, v in per.items() if "boot_offset_s" in v} \
            or self.boot_offsets
        self.lockstep = stats.get("lockstep") or self.lockstep

    def _check_agents(self) -> None:
        for name in self.agent_names():
            child = self.procs.children.get(name)
            if child is None:  # interrupted before it was started
                continue
            rc = child.returncode()
            if rc is None or name in self._reported:
                continue
            self._reported.add(name)
            ids = self.sysids if name == HOST else [int(name.split("-")[1])]
            for s in ids:
                self.exit_codes[s] = rc
            # exit 1 is a mission that ended without success (the agent's summary says why);
            # anything else, or no summary at all, is a crash
            wrote = all((agent_dir(self.run_dir, s) / "summary.json").exists() for s in ids)
            if rc not in (0, 1) or not wrote:
                for s in ids:
                    self.crashed[s] = not child.stop_requested
                tail = child.tail(3)
                why = "stopped before it reported" if child.stop_requested else "exited"
                self.notes.append(f"{name} {why} (status {rc})" + ("" if wrote else ", no summary")
                                  + (f": {tail}" if tail else ""))

    def _check_autopilots(self) -> bool:
        """The ArduPilot backend's binaries (one per vehicle): note each that exits, with its sim
        time and status. Its agent sees the link fall silent and holds for it to come back (a real
        link may); a simulator's binary does not, so the agent is asked to stop (SIGTERM: its stop
        policy, not a crash) instead of holding until T_max. True once every binary has exited."""
        names = [n for n in self.procs.children if n.startswith(AUTOPILOT_PREFIX)]
        for name in names:
            rc = self.procs.children[name].returncode()
            if rc is None or name in self._reported:
                continue
            self._reported.add(name)
            sysid = int(name[len(AUTOPILOT_PREFIX):])
            self.autopilot_exits[sysid] = {"status": rc, "sim_time_s": self.sim_time}
            log_name = self.procs.children[name].log_path.name
            agent = self.procs.children.get(f"agent-{sysid}")  # none with --in-process: one host for all
            stopping = agent is not None and agent.returncode() is None
            if stopping:
                self.procs.signal([f"agent-{sysid}"], signal.SIGTERM)
            self.notes.append(f"vehicle {sysid}'s ArduPilot SITL exited with status {rc} at sim time "
                              f"{self.sim_time:.1f} s (logs/{log_name})" + ("; its agent was asked to stop" if stopping else ""))
        return bool(names) and all(self.procs.children[n].returncode() is not None for n in names)

    # ------------------------------------------------------------------ the whole run
    def run(self, on_tick=None) -> dict:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        started = time.monotonic()
        interrupted = False
        sim_start = None
        self.stop.install()  # before the first child: Ctrl-C and SIGTERM stop a start-up as they stop a mission
        try:
            try:
                self.claim_ground()
                self.start_autopilots()
                sim_start = self.sim_time
                self._write_run_json()
                self.start_agents()
                self.watch(on_tick)
                if self.procs.alive(self.agent_names()):  # a deadline: ask the agents to end (RTL) first
                    self.stop.closing()
                    self.procs.stop(self.agent_names(), self.req.stop_grace_s)
            except KeyboardInterrupt:
                interrupted = True
                self.ended_by = "interrupted"
            finally:
                self.stop.closing()  # a second signal does not cut the shutdown or the summary short
                self._shutdown()
                if self.ground is not None:
                    self.ground.release()
            self._check_agents()
            wall_s = time.monotonic() - started
            return self.write_summary(wall_s, interrupted, sim_start)
        finally:
            self.stop.restore()

    def _shutdown(self) -> None:
        """Agents first (they land their vehicles on SIGTERM), then the autopilots. A second Ctrl-C
        while this runs must not cut it short: SIGINT is ignored until everything is reaped."""
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
        try:
            self.procs.stop_all([self.agent_names()], self.req.stop_grace_s)
            self._poll_stats()  # the stub's last word (lockstep, radio) once every agent is gone
            agents = set(self.agent_names())  # the autopilots: the stub, or the relay and the SITL binaries
            self.procs.stop_all([[n for n in self.procs.children if n not in agents]], self.req.stop_grace_s)
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)

    def _write_run_json(self) -> None:
        data = {"config": str(self.config_path), "overrides": self.overrides, "vehicles": self.vehicles,
                "speedup": self.speedup, "base_port": self.base_port, "in_process": self.req.in_process,
                "control_port": self.base_port - 1, "ground_socket": self.base_port - 2,
                "ground_url": self.ground.url if self.ground else None,
                "started": datetime.now().isoformat(timespec="seconds")}
        (self.run_dir / "run.json").write_text(json.dumps(data, indent=1))

    def write_summary(self, wall_s: float, interrupted: bool, sim_start) -> dict:
        from .recording import merge_agent_recordings

        lockstep = self._lockstep_report(wall_s)
        sim_elapsed = self.sim_time - (sim_start or 0.0)
        extra = {"speedup": self.speedup, "wall_s": wall_s, "sim_time_s": self.sim_time,
                 # achieved: sim seconds per wall second over the whole run; with lockstep the
                 # speedup is a ceiling the clock reaches only while no agent is deciding
                 "real_time_factor": sim_elapsed / wall_s if wall_s > 0 else None,
                 "lockstep": lockstep,
                 "in_process": self.req.in_process, "ended_by": self.ended_by, "interrupted": interrupted,
                 "crashed_agents": sorted(s for s, c in self.crashed.items() if c), "notes": self.notes,
                 "autopilot_exits": {str(s): e for s, e in sorted(self.autopilot_exits.items())},
                 "radio": self.radio, "rrd": None, "rrd_note": "",
                 "run_dir": str(self.run_dir), "base_port": self.base_port,
                 "ground_url": self.ground.url if self.ground else None}
        ground = {"first_detection": self.fleet.first_detection, "epoch_unix_s": self.epoch_unix_s,
                  "boot_offsets": self.boot_offsets,
                  "detections": {s: v.detected_at_boot_s for s, v in self.fleet.vehicles.items()}}
        summary = build_summary(self.config, self.run_dir, self.sysids, self.exit_codes, self.crashed, ground, extra)
        # the recording after the summary: it carries the swarm's figures and each agent's clock offset
        rrd, summary["rrd_note"] = merge_agent_recordings(self.run_dir, self.sysids, self.config,
                                                          events=self._lockstep_events(), summary=summary,
                                                          positions=self._ground_tracks(summary))
        summary["rrd"] = str(rrd) if rrd else None
        (self.run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
        return summary

    def _lockstep_report(self, wall_s: float) -> dict:
        """summary.json's ``lockstep``: on or off, how much wall time the clock was held, how many
        decisions held it and how many holds had to be released for a dead or silent agent."""
        ls = self.lockstep
        enabled = bool(ls.get("enabled", self.config.sitl.lockstep))
        released = ls.get("released") or {}
        held = float(ls.get("held_wall_s") or 0.0)
        return {"enabled": enabled, "held_wall_s": held, "held_fraction": held / wall_s if wall_s > 0 else None,
                "decisions_held": ls.get("decisions", 0), "longest_hold_wall_s": ls.get("longest_hold_wall_s"),
                "released_vehicle_dead": released.get("vehicle dead", 0),
                "released_silent": released.get("silent", 0),
                "late_sim_s_mean": (ls["late_sim_s_total"] / ls["decisions"]) if ls.get("decisions") else None,
                "late_sim_s_max": ls.get("late_sim_s_max"), "releases": ls.get("events", []),
                "holding_at_end": ls.get("holding", []),
                "mission_start_sim_s": ls.get("mission_start")}

    def _ground_tracks(self, summary: dict) -> dict[int, list[tuple[float, float, float]]]:
        """{vehicle: [(swarm mission time, x, y)]}: the fixes the ground heard, for the vehicles
        whose boot clock the stub's sim clock relates to the swarm's (its boot offset known)."""
        start = summary.get("mission_start_sim_s")
        if start is None:
            return {}
        return {s: [(boot - self.boot_offsets[s] - start, x, y) for boot, x, y in track]
                for s, track in (self.fleet.tracks or {}).items() if s in self.boot_offsets}

    def _lockstep_events(self) -> list[tuple[float, str, int]]:
        """(mission time, text, vehicle) for the recording: each hold released for a dead or silent agent."""
        start = self.lockstep.get("mission_start") or 0.0
        return [(float(e["sim_time"]) - start,
                 f"lockstep: vehicle {e['vehicle']}'s hold released ({e['reason']}) after "
                 f"{e['held_wall_s']:.1f} s of wall", int(e["vehicle"]))
                for e in self.lockstep.get("events", [])]

    # ------------------------------------------------------------------ for the display
    def vehicle_rows(self) -> list[dict]:
        rows = []
        out = {s: 0 for s in self.sysids}
        into = {s: 0 for s in self.sysids}
        for key, st in self.radio.items():
            sender, receiver = (int(v) for v in key.split("->"))
            out[sender] = max(out.get(sender, 0), st.get("sent", 0))
            into[receiver] = into.get(receiver, 0) + st.get("delivered", 0)
        for s in self.sysids:
            view = self.fleet.vehicles.get(s)
            tail = self.tails[s]
            name = HOST if self.req.in_process else f"agent-{s}"
            child = self.procs.children.get(name)
            rc = child.returncode() if child else None
            agent = "-" if child is None else ("running" if rc is None else f"exit {rc}")
            if self.crashed.get(s):
                agent = f"[red]CRASHED ({rc})[/red]"
            state = view.mission_state if view and view.mission_state else tail.state_label()
            if state == "preflight" and child is not None and rc is None:
                state = preflight_phase(self._heard_from_agent(s), view)
            rows.append({"sysid": s, "agent": agent, "sim_s": self.sim_of(s, view.boot_s) if view else None,
                         "state": state,
                         "mode": view.mode if view else "?", "armed": bool(view and view.armed),
                         "x": view.arena_xy[0] if view and view.arena_xy else None,
                         "y": view.arena_xy[1] if view and view.arena_xy else None,
                         "alt": view.alt_rel if view else None, "radio_out": out.get(s), "radio_in": into.get(s),
                         "detected": bool(view and view.detected_at_boot_s is not None),
                         "samples_own": tail.own_samples, "samples_peer": tail.peer_samples})
        return rows

    def _heard_from_agent(self, sysid: int) -> bool:
        """Whether the autopilot side has heard the vehicle's agent on its autopilot link: the
        stub's ``ap_rx``, the payload relay's ``to_autopilot`` (the ArduPilot backend)."""
        counts = self.link_counts.get(str(sysid)) or self.link_counts.get(sysid) or {}
        return bool(counts.get("ap_rx") or counts.get("to_autopilot"))

    def sim_of(self, sysid: int, boot_s: float | None) -> float | None:
        """A vehicle's boot-clock stamp on the stub's sim clock (each vehicle booted boot_offset_s
        before the stub's t = 0)."""
        return None if boot_s is None else boot_s - self.boot_offsets.get(sysid, 0.0)

    def mission_time(self) -> float | None:
        return self.mission_time_at(self.sim_time)

    def mission_time_at(self, sim_s: float) -> float | None:
        """Mission time of the sim clock's ``sim_s``: from the first agent's mission start (the
        swarm's t = 0, as summary.json's t_found), each agent's start taken off its own boot clock
        (the stub's boot offsets); None before any agent started."""
        started = [t.mission_start_ms / 1000.0 - self.boot_offsets.get(s, 0.0)
                   for s, t in self.tails.items() if t.mission_start_ms is not None]
        return sim_s - min(started) if started else None


TAKING_OFF_ALT_M = 0.5  # armed and this high above home: the climb has begun


def preflight_phase(heard: bool, view) -> str:
    """What a vehicle still in preflight is doing, from what the ground knows: its agent not yet
    heard on the autopilot link; connected, waiting for the autopilot (booting, or with the
    firmware's last reason for refusing ARM); armed; taking off. ``view``: its VehicleView or None."""
    if not heard:
        return "preflight: agent starting, not connected yet"
    if view is None or not view.armed:
        if view is not None and view.arm_refusal:
            return f"preflight: connected, waiting for the autopilot ({view.arm_refusal})"
        if view is not None and view.system_status in (0, 1):  # MAV_STATE_UNINIT / BOOT
            return "preflight: connected, waiting for the autopilot (booting)"
        return "preflight: connected"
    if view.alt_rel is not None and view.alt_rel >= TAKING_OFF_ALT_M:
        return "preflight: armed, taking off"
    return "preflight: armed"


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()
