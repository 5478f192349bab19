"""The Rerun observer: a mission, as the simulator or an agent reports it, into one ``.rrd`` file.

Each observer owns an explicit ``rr.RecordingStream`` (never the global one), so several
observers live in one process (agents as tasks of one process) and write several files that
share the mission's recording id; ``rrd_merge.merge_recordings`` later combines them into one
``mission.rrd``. The entity layout and the blueprint are in ``rerun_layout`` and
docs/recordings.md.

Costs are bounded: GP images are logged only at replans, every ``gp_every``-th one, on a grid of
at most 64 × 64, and they are computed from the hyperparameters the planner fitted (no refit),
after the planner's timings were taken.

Only ``observe/`` imports rerun; the core and the simulator see the observer protocol only.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import rerun as rr

from swarm_mission.planning.gp import GaussianProcess
from swarm_mission.planning.planner import downsample

from . import rerun_layout as layout
from .base import NullObserver
from .rerun_streams import cell_centres, image_transform, log_arena, log_frames, log_truth, open_recording, value_colors
from .rerun_streams import new_recording_id  # noqa: F401 - callers take it with the observer

MAX_GP_GRID = 64
# Free-form agent events are graded by what they say (a failsafe or a rejected command stands out).
WARN_WORDS = re.compile(r"\b(failsafe|reject\w*|denied|lost|timeout|timed out|warn\w*|geofence|rtl)\b", re.I)
ERROR_WORDS = re.compile(r"\b(error\w*|crash\w*|failed)\b", re.I)


class RerunObserver(NullObserver):
    """Writes one mission (or one agent's part of it) into ``path``.

    ``recording_id``: the mission's id, shared by all its agents. ``vehicles``: the vehicles this
    file records (an agent: its own id; None: all, as for the fast simulator). ``log_truth``:
    the ground truth, when the caller passes one. ``gp_grid`` (≤ 64) and ``gp_every``: the GP
    images' size and how often (every k-th replan of each vehicle). ``log_wall_time``: keep
    Rerun's wall-clock ``log_time`` timeline (useful live; noise for a simulated mission).
    ``config``: set the recording up at once (arena, blueprint) rather than at ``on_mission_start``.
    ``sample_batch``: samples are buffered and written as columns at each replan, FOUND, the end,
    or every ``sample_batch`` samples (logging them one by one cost ~1 ms each).
    ``background_models``: draw GP images on a worker thread (agents: keeps the event loop free).
    ``compact``: rewrite the file with compacted chunks when it is closed (about half the size).
    """

    def __init__(self, path: str | Path, *, recording_id: str, application_id: str = layout.APPLICATION_ID,
                 vehicles: Iterable[int] | None = None, log_truth: bool = True, gp_grid: int = 32,
                 gp_every: int = 1, truth_grid: int = 100, blueprint: bool = True, log_wall_time: bool = True,
                 config: Any = None, sample_batch: int = 64, background_models: bool = False,
                 compact: bool = True, live_url: str | None = None):
        if not 2 <= gp_grid <= MAX_GP_GRID:
            raise ValueError(f"gp_grid must be in [2, {MAX_GP_GRID}], got {gp_grid}")
        if gp_every < 1:
            raise ValueError(f"gp_every must be >= 1, got {gp_every}")
        self.path = Path(path)
        self.recording_id = recording_id
        self.vehicles = None if vehicles is None else set(int(v) for v in vehicles)
        self.log_truth = log_truth
        self.gp_grid = gp_grid
        self.gp_every = gp_every
        self.truth_grid = truth_grid
        self.blueprint = blueprint
        self.live_url = live_url
        self.stream = open_recording(self.path, recording_id, application_id=application_id,
                                     log_wall_time=log_wall_time, live_url=live_url)
        self.closed = False
        self.config = None
        self.arena = None
        self.n_max = None
        self.value_range = (0.0, 1.0)
        self.steps: dict[int, int] = {}  # vehicle -> index of its latest decision
        self.decisions: dict[int, int] = {}
        self.replans: dict[int, int] = {}
        self.paths: dict[int, list[tuple[float, float]]] = {}
        self.missed: dict[int, int] = {}
        self.gp_images = 0
        self.marker = 0.02  # marker radius (m), rescaled to the arena at mission start
        self.sample_batch = sample_batch
        self.compact = compact
        # An agent's event loop should not wait ~10-50 ms per GP image: draw them on a worker thread
        # (numpy releases the GIL in the linear algebra).
        self._worker = ThreadPoolExecutor(1, thread_name_prefix="rerun-gp") if background_models else None
        self._jobs: list = []
        self._samples: dict[int, list[tuple]] = {}  # vehicle -> buffered (t, step, x, y, value)
        self._fixes: dict[int, list[tuple]] = {}  # vehicle -> buffered (t, step, x, y): on_position
        self._styled: set[int] = set()  # vehicles whose static look is logged
        self._named: set[str] = set()  # scalar entities whose legend is logged
        self._image_frames: set[int] = set()  # vehicles whose GP image transforms are logged
        self._last_t = 0.0
        if config is not None:
            self.setup(config)

    # --- helpers ------------------------------------------------------------------------------

    @property
    def owner(self) -> int | None:
        """The one vehicle this file records (an agent's own file), else None."""
        return next(iter(self.vehicles)) if self.vehicles is not None and len(self.vehicles) == 1 else None

    @property
    def prefix(self) -> str:
        return f"v{self.owner}: " if self.owner is not None else ""

    def wants(self, vehicle: int | None) -> bool:
        return vehicle is None or self.vehicles is None or int(vehicle) in self.vehicles

    def at(self, t: float, vehicle: int | None = None) -> None:
        """Set both timelines: mission time, and the vehicle's step (none for mission-level data)."""
        self._last_t = max(self._last_t, float(t))
        self.stream.set_time(layout.MISSION_TIME, duration=float(t))
        if vehicle is None:
            self.stream.disable_timeline(layout.STEP)
        else:
            self.stream.set_time(layout.STEP, sequence=self.steps.get(vehicle, 0))

    def scalar_style(self, vehicle: int, name: str) -> str:
        entity = layout.scalar(vehicle, name)
        if entity not in self._named:  # a legend name and the vehicle's colour, once
            self._named.add(entity)
            self.stream.log(entity, rr.SeriesLines(names=[f"v{vehicle} {name}"], colors=[layout.vehicle_color(vehicle)]),
                            static=True)
        return entity

    def scalar(self, vehicle: int, name: str, value: float | None) -> None:
        if value is None or not math.isfinite(float(value)):
            return
        self.stream.log(self.scalar_style(vehicle, name), rr.Scalars([float(value)]))

    def event(self, t: float, text: str, *, vehicle: int | None = None, kind: str = "event",
              level: str = "INFO", finder: int | None = None, t_found: float | None = None) -> None:
        """One line of the event log; ``kind``, ``vehicle`` (and ``finder``, a heard FOUND's
        ``t_found`` on the finder's clock) ride along for readers."""
        self.at(t, vehicle)
        extra = {"kind": kind}
        if vehicle is not None:
            extra["vehicle"] = int(vehicle)
        if finder is not None:
            extra["finder"] = int(finder)
        if t_found is not None:
            extra["t_found"] = float(t_found)
        self.stream.log(layout.EVENTS, rr.TextLog(text, level=level), rr.AnyValues(**extra))

    def style(self, vehicle: int) -> None:
        """Static look of a vehicle's entities, once: the rows over time then carry only data."""
        if vehicle in self._styled:
            return
        self._styled.add(vehicle)
        color, m = [layout.vehicle_color(vehicle)], self.marker
        log = self.stream.log
        log(layout.position(vehicle), rr.Points2D.from_fields(radii=[m], colors=color, labels=[f"v{vehicle}"],
                                                              draw_order=layout.DRAW_POSITION), static=True)
        log(layout.path(vehicle), rr.LineStrips2D.from_fields(radii=[m / 4], colors=color,
                                                              draw_order=layout.DRAW_PATH), static=True)
        log(layout.plan(vehicle), rr.Arrows2D.from_fields(radii=[m / 3], colors=color,
                                                          draw_order=layout.DRAW_PLAN), static=True)
        log(layout.x_star(vehicle), rr.Points2D.from_fields(radii=[m * 0.8], colors=color,
                                                            labels=[f"x* v{vehicle}"], draw_order=layout.DRAW_PLAN),
            static=True)
        log(layout.observations(vehicle), rr.Points2D.from_fields(radii=[m / 2], draw_order=layout.DRAW_OBSERVATIONS),
            static=True)

    def log_position(self, vehicle: int, point) -> None:
        self.style(vehicle)
        self.stream.log(layout.position(vehicle), rr.Points2D.from_fields(
            positions=[[float(point[0]), float(point[1])]]))

    def log_path(self, vehicle: int, points) -> None:
        self.style(vehicle)
        self.stream.log(layout.path(vehicle), rr.LineStrips2D.from_fields(
            strips=[np.asarray(points, float).reshape(-1, 2)]))

    def flush_observations(self, vehicle: int | None = None) -> None:
        """Send buffered samples, then buffered positions (``on_position``), as columns (one chunk
        per flush instead of three log calls per sample)."""
        for v in [vehicle] if vehicle is not None else sorted({*self._samples, *self._fixes}):
            self._flush_samples(v)
            rows = self._fixes.pop(v, None)
            if rows:
                self.style(v)
                data = np.array(rows, float)  # t, step, x, y
                self.stream.send_columns(layout.position(v), [
                    rr.TimeColumn(layout.MISSION_TIME, duration=data[:, 0]),
                    rr.TimeColumn(layout.STEP, sequence=data[:, 1].astype(np.int64))],
                    rr.Points2D.columns(positions=data[:, 2:4]))

    def _flush_samples(self, v: int) -> None:
        rows = self._samples.pop(v, None)
        if not rows:
            return
        self.style(v)
        data = np.array(rows, float)  # t, step, x, y, value
        indexes = [rr.TimeColumn(layout.MISSION_TIME, duration=data[:, 0]),
                   rr.TimeColumn(layout.STEP, sequence=data[:, 1].astype(np.int64))]
        points, values = data[:, 2:4], data[:, 4]
        send = self.stream.send_columns
        send(layout.observations(v), indexes, [
            *rr.Points2D.columns(positions=points, colors=value_colors(values, *self.value_range)),
            *rr.AnyValues.columns(value=values)])
        send(layout.position(v), indexes, rr.Points2D.columns(positions=points))  # where it was at each sample
        self.scalar_style(v, "signal")
        send(layout.scalar(v, "signal"), indexes, rr.Scalars.columns(scalars=values))

    # --- the observer protocol ----------------------------------------------------------------

    def setup(self, config: Any, n_robots: int | None = None) -> None:
        """The static part of the recording (arena, frames, blueprint, mission property), once.

        Runs at ``on_mission_start``, or at construction when the observer is given ``config=``
        (an agent that starts observing before its mission starts)."""
        if self.config is not None:
            return
        self.config = config
        n_robots = int(n_robots or config.mission.robots)
        world = config.world
        self.arena = world.arena
        self.n_max = int(config.planner.n_max)
        self.value_range = (0.0, float(config.planner.max_signal))
        (x0, x1), (y0, y1) = self.arena
        self.marker = 0.012 * max(x1 - x0, y1 - y0)  # marker radius in metres: visible in any arena size
        ids = sorted(self.vehicles) if self.vehicles is not None else list(range(1, n_robots + 1))
        self.stream.send_recording_name(f"{config.name} seed {config.mission.seed}")
        self.stream.send_property(layout.MISSION_PROPERTY, rr.AnyValues(
            config=config.name, robots=n_robots, variant=config.planner.variant,
            seed=int(config.mission.seed), t_max=float(config.mission.t_max), recording_id=self.recording_id))
        log_frames(self.stream)
        log_arena(self.stream, self.arena)
        if self.blueprint:
            self.stream.send_blueprint(layout.mission_blueprint(ids, arena=self.arena))

    def on_mission_start(self, config: Any, n_robots: int, truth: Any) -> None:
        self.setup(config, n_robots)
        if truth is not None and self.log_truth:
            log_truth(self.stream, truth, grid=self.truth_grid, value_range=self.value_range)
        self.event(0.0, f"{self.prefix}mission start: {config.name}, {n_robots} vehicles, variant "
                        f"{config.planner.variant}, seed {config.mission.seed}", vehicle=self.owner, kind="start")

    def on_observation(self, robot: int, obs: Any) -> None:
        sampler = int(getattr(obs, "vehicle", robot) or robot)  # observations are filed under who took them
        if not self.wants(sampler):
            return
        self._last_t = max(self._last_t, float(obs.t))
        buffer = self._samples.setdefault(sampler, [])
        buffer.append((float(obs.t), self.steps.get(sampler, 0), float(obs.x), float(obs.y), float(obs.value)))
        if len(buffer) >= self.sample_batch:
            self.flush_observations(sampler)

    def on_position(self, robot: int, t: float, position: Any) -> None:
        """An agent's vehicle where a fix puts it after its search (the return, the landing): buffered
        behind its samples and sent with them, as columns, on ``world/vehicles/<v>/position``."""
        if not self.wants(robot):
            return
        self._last_t = max(self._last_t, float(t))
        buffer = self._fixes.setdefault(int(robot), [])
        buffer.append((float(t), self.steps.get(int(robot), 0), float(position[0]), float(position[1])))
        if len(buffer) >= self.sample_batch:
            self.flush_observations(int(robot))

    def on_plan(self, robot: int, t: float, position: Any, plan: Any, leg: Any) -> None:
        if not self.wants(robot):
            return
        self.flush_observations(robot)  # the samples of the leg just flown, in the step they were taken
        self.steps[robot] = self.decisions.get(robot, 0)
        self.decisions[robot] = self.steps[robot] + 1
        self.at(t, robot)
        self.paths.setdefault(robot, []).append((float(position[0]), float(position[1])))
        self.log_path(robot, self.paths[robot])
        self.log_position(robot, position)
        start, end = np.asarray(leg.start, float), np.asarray(leg.end, float)
        self.stream.log(layout.plan(robot), rr.Arrows2D.from_fields(origins=[start], vectors=[end - start]))
        if plan.x_star is not None:
            self.stream.log(layout.x_star(robot), rr.Points2D.from_fields(positions=[plan.x_star]))
        if plan.first_decision:
            return
        for name, value in (("alpha", plan.alpha), ("omega", plan.omega), ("sigma", plan.sigma),
                            ("gamma", plan.gamma), ("acquisition", plan.acquisition),
                            ("samples", plan.samples_seen), ("samples_used", plan.samples_used),
                            ("pending_used", plan.pending_used),
                            ("planning_ms", (plan.timings_ms or {}).get("total")),
                            ("length_scale", plan.hyper.length_scale if plan.hyper is not None else None)):
            self.scalar(robot, name, value)

    def on_model(self, robot: int, t: float, X: Any, y: Any, hyper: Any) -> None:
        """The robot's GP at a replan, from the data and hyperparameters it planned with.

        ``X``/``y`` are valid only during the call: the (down-sampled) copy is what is drawn, here
        or, with ``background_models``, on the observer's worker thread."""
        if not self.wants(robot) or hyper is None or self.arena is None:
            return
        replan = self.replans.get(robot, 0)
        self.replans[robot] = replan + 1
        if replan % self.gp_every:
            return
        X = np.asarray(X, float).reshape(-1, 2)
        y = np.asarray(y, float).ravel()
        finite = np.all(np.isfinite(X), axis=1) & np.isfinite(y)
        X, y = downsample(X[finite], y[finite], self.n_max or len(y))  # the planner's own N_max thinning
        if len(y) < 2:
            return
        X, y = np.array(X), np.array(y)
        if robot not in self._image_frames:
            self._image_frames.add(robot)
            for entity in (layout.gp_mean(robot), layout.gp_std(robot)):
                self.stream.log(entity, image_transform(self.arena, self.gp_grid), static=True)
        job = (robot, float(t), self.steps.get(robot, 0), X, y, hyper)
        if self._worker is not None:
            self._jobs = [j for j in self._jobs if not j.done()] + [self._worker.submit(self.draw_model, *job)]
        else:
            self.draw_model(*job)

    def draw_model(self, robot: int, t: float, step: int, X: np.ndarray, y: np.ndarray, hyper: Any) -> None:
        """Mean and std of the GP conditioned on (X, y) with ``hyper``, on the image grid, at (t, step)."""
        try:
            gp = GaussianProcess(optimize=False, hyper=hyper).fit(X, y)
            n = self.gp_grid
            mean, std = gp.predict(cell_centres(self.arena, n)[2], return_std=True)
        except (ValueError, np.linalg.LinAlgError) as exc:
            self.event(t, f"v{robot}: GP image skipped ({exc})", vehicle=robot, kind="observer", level="WARN")
            return
        mean = mean.astype(np.float32).reshape(n, n)
        std = std.astype(np.float32).reshape(n, n)
        # Times are per thread in Rerun: set both here, whichever thread this runs on.
        self.stream.set_time(layout.MISSION_TIME, duration=t)
        self.stream.set_time(layout.STEP, sequence=step)
        self.stream.log(layout.gp_mean(robot), rr.DepthImage(mean, meter=1.0, colormap="viridis",
                                                             depth_range=self.value_range, draw_order=layout.DRAW_GP))
        self.stream.log(layout.gp_std(robot), rr.DepthImage(std, meter=1.0, colormap="magma",
                                                            depth_range=(0.0, max(float(std.max()), 1e-9)),
                                                            draw_order=layout.DRAW_GP))
        self.gp_images += 1

    def on_message(self, message: Any, receiver: int, t: float, outcome: str) -> None:
        # Per-message events would flood the log (n² per round); a running count per receiver does not.
        if outcome == "delivered" or not self.wants(receiver):
            return
        self.missed[receiver] = self.missed.get(receiver, 0) + 1
        self.at(t, receiver)
        self.scalar(receiver, "messages_missed", self.missed[receiver])

    def on_found(self, robot: int, t: float, position: Any, heard_at: float | None = None) -> None:
        if not self.wants(robot):
            if self.owner is not None:  # an agent heard a peer's FOUND: its file says so, under its own id
                # on the hearer's mission clock (when it heard), never before what it logged already: the
                # finder's stamp is on the finder's clock and rides along as ``t_found``
                heard = max(float(t if heard_at is None else heard_at), self._last_t)
                self.event(heard, f"v{self.owner}: FOUND heard from v{robot} (found at t={t:.2f} s on its clock), "
                                  f"at ({float(position[0]):.3f}, {float(position[1]):.3f})", vehicle=self.owner,
                           kind="found_heard", finder=robot, t_found=t)
            return
        self.flush_observations(robot)
        self.at(t, robot)
        self.log_position(robot, position)
        self.event(t, f"FOUND: v{robot} within ε of the source at t={t:.2f} s, at "
                      f"({float(position[0]):.3f}, {float(position[1]):.3f})", vehicle=robot, kind="found",
                   finder=robot)

    def on_state(self, robot: int, t: float, phase: Any, reason: str = "") -> None:
        if self.wants(robot):
            why = f" ({reason})" if reason else ""
            self.event(t, f"v{robot} → {getattr(phase, 'name', phase)}{why}", vehicle=robot, kind="state")

    def on_event(self, robot: int | None, t: float, text: str, *, level: str | None = None,
                 kind: str | None = None) -> None:
        """A free-form event (failsafe, command rejection, ...): the level follows from its first word."""
        if not self.wants(robot):
            return
        word = text.split(maxsplit=1)[0].strip(":").lower() if text.strip() else "event"
        if level is None:
            level = "ERROR" if ERROR_WORDS.search(text) else "WARN" if WARN_WORDS.search(text) else "INFO"
        self.event(t, text, vehicle=robot, kind=kind or word, level=level)

    def on_mission_end(self, result: Any) -> None:
        """``result``: the simulator's ``MissionResult``, or an agent's summary (an object or a dict with
        at least ``found``, ``t_end``; ``finder``, ``t_found`` when found)."""
        def get(key, default=None):
            return result.get(key, default) if isinstance(result, dict) else getattr(result, key, default)

        self.flush_observations()
        t_end = float(get("t_end", self._last_t))
        for summary in get("per_robot") or []:
            vehicle = summary.robot
            if not self.wants(vehicle) or not summary.path:
                continue
            points = [(p[1], p[2]) for p in summary.path]  # (t, x, y): every waypoint, then the end
            self.steps[vehicle] = max(self.decisions.get(vehicle, 1) - 1, 0)
            self.at(t_end, vehicle)
            self.log_path(vehicle, points)
            self.log_position(vehicle, points[-1])
        flat = (result.summary() if hasattr(result, "summary") else result.to_dict() if hasattr(result, "to_dict")
                else result if isinstance(result, dict) else {})
        values = {k: v for k, v in flat.items() if isinstance(v, (bool, int, float, str))}
        if values:
            self.stream.send_property(layout.RESULT_PROPERTY, rr.AnyValues(**values))
        if get("found", False):
            finder = get("finder", get("found_by"))  # MissionResult.finder, AgentSummary.found_by
            text = f"mission end: found by v{finder} at t={float(get('t_found') or t_end):.2f} s"
            if get("tau") is not None:
                text += f" (τ={get('tau'):.3f})"
        else:
            text = f"mission end: source not found by t={t_end:.2f} s"
        self.event(t_end, self.prefix + text, vehicle=self.owner, kind="end")
        self.close()

    def close(self) -> None:
        """Flush and write the file's footer; further events are ignored by Rerun."""
        if not self.closed:
            if self._worker is not None:  # the last GP images first
                self._worker.shutdown(wait=True)
                for job in self._jobs:
                    if job.exception() is not None:  # reported, never raised: closing must finish
                        warnings.warn(f"{self.path}: a GP image failed ({job.exception()!r})", RuntimeWarning)
            self.flush_observations()
            self.closed = True
            self.stream.flush()
            self.stream.disconnect()
            if self.compact:
                self.compact_file()

    def compact_file(self) -> None:
        """Rewrite the closed file with its chunks compacted (the batcher flushes every 200 ms of
        wall time, so a mission that replans every few seconds leaves ~one row per chunk, ~1.7 kB
        of overhead each): about half the size, a few tens of ms. The original stays on failure."""
        from .rrd_merge import merge_recordings  # the chunk reader and pyarrow, only when compacting

        scratch = self.path.with_name(self.path.name + ".compacting")
        try:
            merge_recordings([self.path], scratch, blueprint=self.blueprint)
            os.replace(scratch, self.path)
        except Exception as exc:  # a recording must never take a mission down
            warnings.warn(f"{self.path}: left uncompacted ({type(exc).__name__}: {exc})", RuntimeWarning)
            scratch.unlink(missing_ok=True)

