"""One process hosting many mission agents as asyncio tasks (``swarm-mission sim --in-process``).

    python -m swarm_mission.gcs.agent_host --config CONFIG --base-port B --run-dir DIR
                                           --sysids 1,2,3 [--set k=v ...]

For big swarms one interpreter beats N: the agents share an event loop (``agent.runner.run_agents``, the one the tests run too)
and one BLAS thread (the CLI's rule, kept here with threadpoolctl). The orchestrator still owns
this as a child process, so its stop/kill rules cover every agent at once. SIGINT/SIGTERM ask
every agent to stop (RTL, as ``agent.on_signal`` says); a second signal exits at once. Each
agent's summary goes to ``DIR/agents/<sysid>/summary.json``, its journal next to it.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import os
import signal
import sys
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m swarm_mission.gcs.agent_host", description=__doc__.split("\n\n")[0])
    p.add_argument("--config", required=True)
    p.add_argument("--base-port", type=int, required=True, help="the stub's base port (vehicle 1's autopilot link)")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--run-dir", required=True)
    p.add_argument("--sysids", required=True, help="comma-separated vehicle ids")
    p.add_argument("--recording-id", help="record each agent to DIR/agents/<sysid>/agent.rrd under this id")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--live-url", metavar="URL", help="also stream each recording to the Rerun viewer there")
    p.add_argument("--verbose", "-v", action="store_true")
    return p


def main(argv=None) -> int:
    from swarm_mission.gcs.cli import limit_blas_threads

    limit_blas_threads()
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    from swarm_mission.agent.runner import run_agents, sitl_specs
    from swarm_mission.config import load_config
    from swarm_mission.gcs.run_summary import agent_dir

    config = load_config(args.config, args.overrides)
    run_dir = Path(args.run_dir)
    sysids = [int(s) for s in args.sysids.split(",") if s.strip()]
    specs = sitl_specs(config, sysids, host=args.host, base_port=args.base_port,
                       journal_dir_of=lambda s: agent_dir(run_dir, s))

    async def host() -> list:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()

        def on_signal() -> None:
            if stop.is_set():  # the second signal: no more waiting for landings
                os._exit(130)
            stop.set()

        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, on_signal)
        # an observer (a Rerun file, optionally streamed live) of its own per agent, closed when the agents are done
        return await run_agents(specs, stop=stop, observer_for=lambda spec: _observer(
            run_dir, spec.sysid, args.recording_id, spec.config, args.live_url))

    summaries = asyncio.run(host())
    failed = 0
    for summary in summaries:
        path = agent_dir(run_dir, summary.sysid) / "summary.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(summary.to_dict(), indent=1, default=str))
        print(summary.one_line(), flush=True)
        failed += bool(summary.error) or not summary.success
    return 1 if failed else 0


def _observer(run_dir: Path, sysid: int, recording_id: str | None, config=None, live_url: str | None = None):
    if not recording_id:
        return None
    from swarm_mission.gcs.recording import agent_rrd
    from swarm_mission.observe.rerun_observer import RerunObserver

    path = agent_rrd(run_dir, sysid)
    path.parent.mkdir(parents=True, exist_ok=True)
    # truth stays out: the orchestrator adds it when merging (agents never know it)
    # live: the ground sends the swarm's blueprint to the viewer (observe.rerun_streams.send_live_layout)
    return RerunObserver(path, recording_id=recording_id, vehicles=[sysid], log_truth=False, log_wall_time=False,
                         config=config, background_models=True, live_url=live_url, blueprint=not live_url)


if __name__ == "__main__":
    sys.exit(main())
