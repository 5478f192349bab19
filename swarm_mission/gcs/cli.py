"""The ``swarm-mission`` ground-station CLI.

Each subcommand lives in its own module under ``swarm_mission.gcs.commands`` and exposes
``register(subparsers)``, which adds a parser whose ``func(args) -> int`` runs it. User
errors (bad config, unreachable vehicle) are one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys

from swarm_mission.config import ConfigError

from . import commands
from .errors import UserError  # noqa: F401  (re-exported: commands raise it)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarm-mission",
        description="Bayes-Swarm drone-swarm source search over MAVLink: simulate, fly, monitor, reproduce.",
    )
    from .help_text import version_text

    parser.add_argument("--version", action="version", version=version_text("swarm-mission"))
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def limit_blas_threads() -> None:
    """One BLAS thread per process unless the user says otherwise (SWARM_MISSION_BLAS_THREADS).

    Agents, simulator workers and the stub run side by side; multithreaded OpenBLAS on small
    GP matrices then oversubscribes the cores and busy-waits: a 250-point likelihood took
    90 ms instead of 3 ms on this 2-core machine under load (docs/performance.md).
    """
    threads = os.environ.get("SWARM_MISSION_BLAS_THREADS", "1")
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, threads)  # inherited by worker processes
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a core dependency; the env vars still apply
        return
    threadpool_limits(int(threads))


EXIT_CLOSED_PIPE = 141  # 128 + SIGPIPE: what a process the closed pipe had killed would return


def silence_stdout() -> None:
    """Point stdout at /dev/null, so nothing more (the interpreter's last flush) meets the closed pipe."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout without a file descriptor (a test's capture)
        pass


def main(argv: list[str] | None = None) -> int:
    limit_blas_threads()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        status = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's last flush
        return status
    except BrokenPipeError:  # `swarm-mission ... | head -1`: the reader has what it wanted
        silence_stdout()
        return EXIT_CLOSED_PIPE
    except ConfigError as exc:
        print(f"swarm-mission: config error: {exc}", file=sys.stderr)
        return 2
    except UserError as exc:
        print(f"swarm-mission: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("swarm-mission: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
