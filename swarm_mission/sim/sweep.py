"""Sweeps: many missions mapped over a ``concurrent.futures.Executor``, with a progress bar.

A mission is a picklable ``MissionSpec`` (config path + overrides), so the same sweep runs on a
process pool (the default) or on a Dask distributed cluster (``distributed.Client.get_executor``),
and each worker loads its own config. Results come back as plain dicts (``MissionResult.to_dict``)
in spec order. This module is a shell: it owns the wall clock the planner's timings use.
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator, Sequence

from swarm_mission.config import load_config

from .engine import simulate


@dataclass(frozen=True)
class MissionSpec:
    config_path: str
    variant: str
    seed: int
    robots: int
    overrides: tuple[str, ...] = ()
    mapping: str = "swarm"
    mapping_robots: int | None = None
    planner: str | None = None  # "module:attribute"; None: the real planner (or the lawnmower)
    label: str = ""  # free text carried into the result (e.g. the case name)
    keep_paths: bool = True
    row: str = ""  # the table row this mission belongs to (e.g. "bayes-swarm/global"); default the variant
    abandon_after_trap: int = 0  # simulate's: end a mission whose robots are all trapped this long (0: never)

    def all_overrides(self) -> list[str]:
        return [*self.overrides, f"planner.variant={self.variant}", f"mission.seed={self.seed}",
                f"mission.robots={self.robots}"]


def resolve(dotted: str):
    module, _, attribute = dotted.partition(":")
    return getattr(importlib.import_module(module), attribute)


def run_spec(spec: MissionSpec) -> dict:
    """Run one mission in this process; returns ``MissionResult.to_dict()`` plus the spec's label."""
    config = load_config(spec.config_path, spec.all_overrides())
    planner = resolve(spec.planner) if spec.planner else None
    started = time.perf_counter()
    result = simulate(config, planner=planner, clock=time.perf_counter, mapping=spec.mapping,
                      mapping_robots=spec.mapping_robots, abandon_after_trap=spec.abandon_after_trap)
    result.wall_s = time.perf_counter() - started
    data = result.to_dict(with_paths=spec.keep_paths)
    data["label"] = spec.label or config.name
    data["row"] = spec.row or spec.variant
    data["noise_floor"], data["lipschitz"] = config.planner.noise_floor, config.planner.lipschitz
    return data


@contextmanager
def make_executor(workers: int = 1, dask_address: str | None = None) -> Iterator[cf.Executor]:
    """A process pool of ``workers`` (1: missions run in this process), or a Dask cluster's executor."""
    if dask_address:
        try:
            from distributed import Client
        except ImportError as exc:  # dask is an optional extra
            raise RuntimeError("--dask needs the 'dask' extra: pip install 'swarm-mission[dask]'") from exc
        with Client(dask_address) as client:
            with client.get_executor() as executor:
                yield executor
    elif workers <= 1:
        with InlineExecutor() as executor:
            yield executor
    else:
        with cf.ProcessPoolExecutor(max_workers=workers) as executor:
            yield executor


class InlineExecutor(cf.Executor):
    """Runs each submission at once in the calling process (no pickling, easy to debug)."""

    def submit(self, fn, /, *args, **kwargs):
        future: cf.Future = cf.Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # the caller sees it through future.result()
            future.set_exception(exc)
        return future


def run_sweep(specs: Sequence[MissionSpec], executor: cf.Executor, *, description: str = "missions",
              progress: bool = True) -> list[dict]:
    """Run every spec on ``executor``; results in spec order. A failed mission raises after the rest finish."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    results: list[dict | None] = [None] * len(specs)
    errors: list[tuple[MissionSpec, BaseException]] = []
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns, disable=not progress, transient=False) as bar:
        task = bar.add_task(description, total=len(specs))
        if isinstance(executor, InlineExecutor):
            # Submitting runs the mission, so advance the bar as each one is submitted.
            futures = {}
            for i, spec in enumerate(specs):
                futures[executor.submit(run_spec, spec)] = i
                bar.advance(task)
            done: Sequence[cf.Future] = list(futures)
        else:
            futures = {executor.submit(run_spec, spec): i for i, spec in enumerate(specs)}
            done = _advance_as_completed(futures, bar, task)
        for future in done:
            i = futures[future]
            try:
                results[i] = future.result()
            except BaseException as exc:
                errors.append((specs[i], exc))
    if errors:
        spec, exc = errors[0]
        raise RuntimeError(f"{len(errors)} of {len(specs)} missions failed; first: {spec}: {exc!r}") from exc
    return results  # type: ignore[return-value]


def _advance_as_completed(futures, bar, task) -> list[cf.Future]:
    done = []
    for future in cf.as_completed(futures):
        bar.advance(task)
        done.append(future)
    return done
