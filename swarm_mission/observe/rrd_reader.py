"""Read a mission recording back with the Rerun SDK (``rerun.chunk.RrdReader``) and say what happened.

``Recording`` loads the chunks of one or several ``.rrd`` files of one recording id, grouped by
entity, and converts a component column to Python values only when asked for.
``mission_report`` turns it into a ``MissionReport``: vehicles, duration, whether and by whom
the source was found, samples and decisions per vehicle, the event log.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

from . import rerun_layout as layout
from .rrd_files import RrdContent, looks_like_rrd, read_rrd

_NS = 1e-9


def _entity(path: str) -> str:
    return "/" + path.strip("/")


@dataclass
class Column:
    """One component of one entity over time, sorted by mission time: ``values[i]`` is the row's
    batch of instances (a list), logged at ``times[i]`` s (NaN: no mission time) and ``steps[i]``
    (-1: no step)."""

    times: np.ndarray
    steps: np.ndarray
    values: list

    def __len__(self) -> int:
        return len(self.values)


class Recording:
    """The chunks of ``paths`` (one path or several files of the same recording id)."""

    def __init__(self, paths: str | Path | Iterable[str | Path] | None = None, *,
                 contents: Iterable[RrdContent] = ()):
        if isinstance(paths, (str, Path)):
            paths = [paths]
        contents = [*(read_rrd(p) for p in paths or ()), *contents]
        if not contents:
            raise ValueError("no recording files given")
        self.paths = [c.path for c in contents]
        self.application_id, self.recording_id = contents[0].application_id, contents[0].recording_id
        self.blueprints = 0
        self.lost: dict[str, str] = {}  # file: what of it could not be read (rrd_files.read_rrd)
        self._batches: dict[str, list[pa.RecordBatch]] = {}
        for content in contents:
            if content.recording_id != self.recording_id:
                raise ValueError(f"{content.path}: recording id {content.recording_id!r} is not {self.recording_id!r}")
            self.blueprints += content.blueprints
            batches = [(chunk.entity_path, chunk.to_record_batch()) for chunk in content.chunks]
            for entity, batch in batches:
                self._batches.setdefault(entity, []).append(batch)
            if content.lost:
                span = _time_range(batch for _, batch in batches)
                reach = f"; what was read reaches mission time {span[1]:.1f} s" if span else "; no timed data read"
                self.lost[str(content.path)] = content.lost + reach

    # --- structure ----------------------------------------------------------------------------

    def entities(self) -> list[str]:
        return sorted(self._batches)

    def batches(self, entity: str) -> list[pa.RecordBatch]:
        return self._batches.get(_entity(entity), [])

    def has(self, entity: str) -> bool:
        return _entity(entity) in self._batches

    def components(self, entity: str) -> set[str]:
        names = set()
        for batch in self.batches(entity):
            names.update(f.name for f in batch.schema if (f.metadata or {}).get(b"rerun:kind") == b"data")
        return names

    def vehicles(self) -> list[int]:
        return layout.vehicles_in(self._batches)

    # --- values -------------------------------------------------------------------------------

    def column(self, entity: str, component: str) -> Column:
        """The temporal rows of ``component`` on ``entity`` (rows where it is null are left out)."""
        rows = []
        for batch in self.batches(entity):
            names = batch.schema.names
            if component not in names or layout.MISSION_TIME not in names and layout.STEP not in names:
                continue
            data = batch.column(component).to_pylist()
            n = len(data)
            t = (batch.column(layout.MISSION_TIME).cast(pa.int64()).to_numpy(zero_copy_only=False) * _NS
                 if layout.MISSION_TIME in names else np.full(n, np.nan))
            s = batch.column(layout.STEP).to_pylist() if layout.STEP in names else [None] * n
            ids = _row_ids(batch)
            for i, value in enumerate(data):
                if value is not None:
                    rows.append((t[i], ids[i], -1 if s[i] is None else s[i], value))
        rows.sort(key=lambda r: (r[0], r[1]))  # mission time, then logging order (row ids are time-ordered)
        return Column(np.array([r[0] for r in rows], float), np.array([r[2] for r in rows], int),
                      [r[3] for r in rows])

    def static(self, entity: str, component: str) -> Any:
        """The static value (a batch of instances) of ``component`` on ``entity``, or None."""
        value = None
        for batch in self.batches(entity):
            names = batch.schema.names
            if component in names and layout.MISSION_TIME not in names and layout.STEP not in names:
                rows = [v for v in batch.column(component).to_pylist() if v is not None]
                if rows:
                    value = rows[-1]  # the latest static write wins, as in the viewer
        return value

    def property(self, name: str) -> dict:
        """A recording property (``send_property``) as a plain dict of its single values."""
        entity = f"/__properties/{name}"
        return {c: _single(self.static(entity, c)) for c in sorted(self.components(entity))}

    def time_range(self) -> tuple[float, float] | None:
        """First and last mission time of any temporal row."""
        return _time_range(batch for batches in self._batches.values() for batch in batches)


def _time_range(batches: Iterable[pa.RecordBatch]) -> tuple[float, float] | None:
    lo, hi = np.inf, -np.inf
    for batch in batches:
        if layout.MISSION_TIME in batch.schema.names and batch.num_rows:
            t = batch.column(layout.MISSION_TIME).cast(pa.int64()).to_numpy(zero_copy_only=False) * _NS
            t = t[np.isfinite(t)]
            if t.size:
                lo, hi = min(lo, float(t.min())), max(hi, float(t.max()))
    return (lo, hi) if np.isfinite(lo) else None


def _row_ids(batch: pa.RecordBatch) -> list[bytes]:
    """Rerun's row ids (TUIDs: increasing in logging order within a process), for ordering ties."""
    for f in batch.schema:
        if (f.metadata or {}).get(b"rerun:kind") == b"control":
            return batch.column(f.name).to_pylist()
    return [b""] * batch.num_rows


def _single(value):
    return value[0] if isinstance(value, list) and len(value) == 1 else value


def depth_image(row) -> np.ndarray:
    """Decode one row of a ``DepthImage:buffer`` column (float32 images only, as the observer writes)."""
    if not row:
        raise ValueError("empty image row")
    return np.frombuffer(bytes(row[0]), dtype=np.float32)


def image_shapes(recording: Recording, entity: str) -> list[tuple[int, int]]:
    """(height, width) of every image logged on ``entity``, in time order."""
    formats = recording.column(entity, "DepthImage:format")
    return [(int(f[0]["height"]), int(f[0]["width"])) for f in formats.values]


def images(recording: Recording, entity: str) -> tuple[np.ndarray, list[np.ndarray]]:
    """(times, images) of a float32 DepthImage entity, each image shaped (height, width)."""
    buffers = recording.column(entity, "DepthImage:buffer")
    shapes = image_shapes(recording, entity)
    return buffers.times, [depth_image(b).reshape(shape) for b, shape in zip(buffers.values, shapes)]


@dataclass
class Event:
    t: float
    level: str
    text: str
    kind: str | None = None
    vehicle: int | None = None  # whose event (None: the mission's)
    finder: int | None = None  # FOUND events: who found the source
    t_found: float | None = None  # a heard FOUND: the finder's stamp, on the finder's own mission clock


@dataclass
class VehicleReport:
    vehicle: int
    samples: int  # own sensor samples logged
    decisions: int  # planning instances (plans logged)
    gp_images: int  # GP mean images logged
    path_points: int  # points of its last logged path (waypoints, then the end)
    final_position: tuple[float, float] | None


@dataclass
class MissionReport:
    recording_id: str | None
    application_id: str | None
    files: list[str]
    vehicles: list[int]
    t_start: float | None
    t_end: float | None
    duration_s: float | None
    found: bool
    finder: int | None
    t_found: float | None  # rerun_layout.T_FOUND_DEFINITION
    found_position: tuple[float, float] | None
    has_truth: bool
    blueprints: int
    mission: dict = field(default_factory=dict)  # the mission property (config, robots, variant, seed)
    result: dict = field(default_factory=dict)  # the fast simulator's result summary, if recorded
    clock: dict = field(default_factory=dict)  # clock_info: the merged recording's common clock
    lost: dict = field(default_factory=dict)  # {file: what of it could not be read} (damaged files)
    per_vehicle: list[VehicleReport] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)

    def to_dict(self) -> dict:
        return json.loads(json.dumps(asdict(self), default=_jsonable))


def _jsonable(value):
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    return str(value)


def read_events(recording: Recording) -> list[Event]:
    """The event log in time order: text and level (TextLog), kind and vehicle (the observer's AnyValues)."""
    rows = []
    for batch in recording.batches(layout.EVENTS):
        names = batch.schema.names
        if "TextLog:text" not in names or layout.MISSION_TIME not in names:
            continue
        n = batch.num_rows
        t = batch.column(layout.MISSION_TIME).cast(pa.int64()).to_numpy(zero_copy_only=False) * _NS

        def col(name):
            return batch.column(name).to_pylist() if name in names else [None] * n

        texts, levels, kinds, vehicles = col("TextLog:text"), col("TextLog:level"), col("kind"), col("vehicle")
        finders, stamps = col("finder"), col("t_found")
        ids = _row_ids(batch)
        for i in range(n):
            if texts[i] is not None:
                vehicle, finder, stamp = _single(vehicles[i]), _single(finders[i]), _single(stamps[i])
                rows.append(((float(t[i]), ids[i]),
                             Event(float(t[i]), _single(levels[i]) or "INFO", _single(texts[i]), _single(kinds[i]),
                                   None if vehicle is None else int(vehicle), None if finder is None else int(finder),
                                   None if stamp is None else float(stamp))))
    rows.sort(key=lambda r: r[0])
    return [event for _, event in rows]


def clock_info(recording: Recording) -> dict:
    """The ``clock`` property of a merged full-stack recording, read: ``reference`` (summary.json's
    ``clock_reference``, None in files older than it), ``applied`` (the offsets were added to the
    data at the merge, ``rrd_merge``), ``offsets`` {vehicle: s from its own mission clock to the
    swarm's}, ``own_clock`` (vehicles left on their own clock). Empty without the property: the
    fast simulator (one clock) or per-agent files read directly (each on its own clock)."""
    if not recording.has(f"__properties/{layout.CLOCK_PROPERTY}"):
        return {}
    prop = recording.property(layout.CLOCK_PROPERTY)
    own = str(prop.get("own_clock") or "")
    return {"reference": prop.get("reference"), "applied": bool(prop.get("applied", False)),
            "offsets": {int(k[1:]): float(v) for k, v in prop.items() if k.startswith("v") and k[1:].isdigit()
                        and v is not None},
            "own_clock": [int(v) for v in own.split(",") if v.strip().isdigit()]}


def clock_offsets(recording: Recording) -> dict[int, float]:
    """{vehicle: s still to add to its mission time for the swarm's}: only a recording merged before
    the merge applied them (its ``clock`` property without ``applied``); empty where the timeline
    already is the swarm's (a merge that applied them, the fast simulator) or is read as it is
    (per-agent files, each on its own clock)."""
    clock = clock_info(recording)
    return {} if not clock or clock["applied"] else clock["offsets"]


def mission_report(recording: Recording) -> MissionReport:
    clock = clock_info(recording)
    offsets = clock_offsets(recording)  # older merged files only: newer merges shifted the data
    events = read_events(recording)
    for e in events:  # every agent's events on the swarm's clock (the ground's are on it already)
        if e.vehicle in offsets and e.kind != "lockstep":
            e.t += offsets[e.vehicle]
    events.sort(key=lambda e: e.t)
    # The finder's own FOUND; else (its file missing from a merge) the first FOUND a peer heard.
    found_events = [e for e in events if e.kind == "found"] or [e for e in events if e.kind == "found_heard"]
    span = recording.time_range()
    per_vehicle = []
    for v in recording.vehicles():
        samples = len(recording.column(layout.observations(v), "Points2D:positions"))
        decisions = len(recording.column(layout.plan(v), "Arrows2D:vectors"))
        gp = len(recording.column(layout.gp_mean(v), "DepthImage:buffer"))
        paths = recording.column(layout.path(v), "LineStrips2D:strips")
        path_points = len(paths.values[-1][0]) if paths.values else 0
        positions = recording.column(layout.position(v), "Points2D:positions")
        final = tuple(float(c) for c in positions.values[-1][0]) if positions.values else None
        per_vehicle.append(VehicleReport(v, samples, decisions, gp, path_points, final))
    mission = recording.property(layout.MISSION_PROPERTY) if recording.has(f"__properties/{layout.MISSION_PROPERTY}") else {}
    result = recording.property(layout.RESULT_PROPERTY) if recording.has(f"__properties/{layout.RESULT_PROPERTY}") else {}
    first = found_events[0] if found_events else None
    found_position = None
    finder = None if first is None else first.finder if first.finder is not None else first.vehicle
    if first is not None and first.kind == "found" and finder is not None:
        positions = recording.column(layout.position(finder), "Points2D:positions")
        own_t = first.t - offsets.get(finder, 0.0)  # in older merged files its positions are on its own clock
        at = [p for t, p in zip(positions.times, positions.values) if t <= own_t + 1e-9]
        if at:
            found_position = tuple(float(c) for c in at[-1][0])
    return MissionReport(
        recording_id=recording.recording_id, application_id=recording.application_id,
        files=[str(p) for p in recording.paths], vehicles=recording.vehicles(),
        t_start=span[0] if span else None, t_end=span[1] if span else None,
        duration_s=(span[1] - span[0]) if span else None,
        found=first is not None, finder=finder, t_found=_t_found(first, clock),
        found_position=found_position, has_truth=recording.has(layout.TRUTH_SOURCE),
        blueprints=recording.blueprints, mission=mission, result=result, clock=clock, per_vehicle=per_vehicle,
        events=events, lost=dict(recording.lost))


def _t_found(first: Event | None, clock: dict) -> float | None:
    """The find's mission time: the finder's FOUND event; a heard one (the finder's file missing)
    gives the finder's stamp, moved onto the swarm's clock when the recording knows the finder's
    offset (older files without the stamp: the time it was heard)."""
    if first is None:
        return None
    if first.kind != "found_heard" or first.t_found is None:
        return first.t
    return first.t_found + (clock.get("offsets") or {}).get(first.finder, 0.0)


def recording_files(path: str | Path) -> list[Path]:
    """The recording files of ``path``: an ``.rrd`` file, or a run folder's ``mission.rrd`` (else
    every ``*.rrd`` in it, else its agents' ``agents/*/agent.rrd``: per-agent files of one
    mission, read together)."""
    path = Path(path)
    if path.is_dir():
        merged = path / "mission.rrd"
        if merged.is_file():
            return [merged]
        files = sorted(path.glob("*.rrd")) or agent_files(path)
        if not files:
            raise FileNotFoundError(f"{path}: no mission.rrd, *.rrd or agents/*/agent.rrd in this folder")
        return files
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file or folder")
    if path.stat().st_size and not looks_like_rrd(path):
        raise ValueError(f"{path}: not a Rerun recording (.rrd); give an .rrd file or a run folder")
    return [path]


def agent_files(run_dir: str | Path) -> list[Path]:
    """The per-agent recordings of a full-stack run folder (``agents/<sysid>/agent.rrd``), by sysid."""
    found = [p for p in Path(run_dir).glob("agents/*/agent.rrd") if p.is_file()]
    return sorted(found, key=lambda p: (not p.parent.name.isdigit(),
                                        int(p.parent.name) if p.parent.name.isdigit() else 0, p.parent.name))


@dataclass
class ReadRecordings:
    """What ``read_recordings`` made of some files: ``recordings`` (one per recording id, in the
    order first seen), ``unreadable`` {file: why nothing of it could be read}."""

    recordings: list[Recording]
    unreadable: dict[str, str]


def read_recordings(paths: Iterable[str | Path]) -> ReadRecordings:
    """Read every file as far as it goes and group the files by recording id (the per-agent files
    of one mission become one ``Recording``); a file with nothing readable is left out and named."""
    groups: dict[str | None, list[RrdContent]] = {}
    unreadable = {}
    for p in paths:
        try:
            content = read_rrd(p)
        except ValueError as exc:
            unreadable[str(p)] = str(exc)
            continue
        groups.setdefault(content.recording_id, []).append(content)
    return ReadRecordings([Recording(contents=group) for group in groups.values()], unreadable)


def blueprint_views(path: str | Path) -> list[tuple[str, str]]:
    """(view class, name) of every view in the file's blueprint(s): '2D', 'TimeSeries', 'TextLog', ..."""
    reader = RrdReader(path)
    views = []
    for store in reader.blueprints():
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            if "ViewBlueprint:class_identifier" not in batch.schema.names:
                continue
            classes = batch.column("ViewBlueprint:class_identifier").to_pylist()
            names = (batch.column("ViewBlueprint:display_name").to_pylist()
                     if "ViewBlueprint:display_name" in batch.schema.names else [None] * len(classes))
            views += [(_single(c), _single(n)) for c, n in zip(classes, names) if c is not None]
    return sorted(views, key=lambda v: (v[0], v[1] or ""))
