"""Merge the per-agent ``.rrd`` files of one mission into one recording (``mission.rrd``).

Every agent logs its own file with the mission's shared recording id. Rerun 0.41 has no file
concatenation tool in the SDK, but its chunk API does the job: the chunks of all inputs are
read with ``rerun.chunk.RrdReader``, compacted into one store (``LazyChunkStream.collect``:
small per-agent chunks of one entity become fewer, larger ones) and re-sent into a fresh
``RecordingStream`` with the same application and recording id, together with the ground
truth (simulation only) and a blueprint for all the vehicles found in the data.

One mission clock: each agent stamps its rows with its own mission time (seconds since
its own mission start, on its own autopilot's boot clock). Given each vehicle's offset to the
swarm's clock (summary.json's ``mission_start_sim_s`` per vehicle minus the swarm's, on its
``clock_reference``), the merge moves every temporal row of that vehicle's file by it on the
``mission_time`` timeline *before* the files are combined, so the merged timeline is the swarm's
for every entity and event. Which offset a file gets is read from the file itself (the one
vehicle whose entities it holds), never from the order of the inputs. The ``clock`` property
says what was done (reference, offsets, ``applied``), so readers do not add the offsets again.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import pyarrow as pa
import rerun as rr
from rerun.chunk import Chunk, LazyChunkStream

from . import rerun_layout as layout
from .rerun_streams import log_arena, log_events, log_frames, log_truth, open_recording
from .rrd_files import read_rrd


@dataclass(frozen=True)
class MergedRecording:
    path: Path
    application_id: str
    recording_id: str
    vehicles: list[int]
    chunks: int  # in the merged recording (after compaction)
    inputs: int
    shifted: dict[int, float] | None = None  # {vehicle: s} added to its mission_time (None: no clock given)
    lost: dict[str, str] | None = None  # {input: what of it could not be read} (inputs a killed writer left)


def recording_identity(path: str | Path) -> tuple[str, str]:
    """(application id, recording id) of the first recording in ``path`` (read as far as it goes)."""
    content = read_rrd(path)
    return content.application_id, content.recording_id


def merge_recordings(paths: Iterable[str | Path], out_path: str | Path, *, truth: Any = None,
                     blueprint: bool = True, compact: bool = True, events=(),
                     clock_offsets: Mapping[int, float] | None = None, clock_reference: str | None = None,
                     result: dict | None = None, skip_unreadable: bool = False,
                     positions: Mapping[int, Any] | None = None) -> MergedRecording:
    """Merge ``paths`` (files of one recording id) into ``out_path``.

    ``truth``: the ground-truth field (a ``swarm_mission.world.SignalField``; simulation only) to add
    as static ``world/truth/*`` entities, with the arena. ``events``: (mission time, text, vehicle)
    lines added to the event log (what the ground station saw, on the swarm's clock already, e.g.
    lockstep releases). ``clock_offsets``: {vehicle: s} from each agent's own mission clock to the
    swarm's; each input file holding one vehicle's entities is moved by that vehicle's offset on
    ``mission_time`` (static data and the ``step`` timeline as they are); a file of a vehicle
    without an offset (or of none) stays on its own clock, and the ``clock`` property says so
    (``own_clock``). ``clock_reference``: the common reference the offsets come from (summary.json's
    ``clock_reference``), recorded in the ``clock`` property. ``result``: the swarm's figures
    (summary.json's flat fields), replacing each agent's own ``result`` property. Raises
    ``ValueError`` if an input has nothing readable, the inputs belong to different recordings,
    the output is one of them, or offsets are given and one file holds several vehicles (one
    clock per file). A damaged input (cut off, not closed) is merged as far as it reads; the
    result's ``lost`` says what of it could not be read. ``skip_unreadable``: an input with nothing
    readable is left out (and named in ``lost``) instead of raising, unless all are.
    ``positions``: {vehicle: [(mission time, x, y), ...]} seen from outside the agents (the
    ground's fixes, on the swarm's clock): added to ``world/vehicles/<v>/position`` after the
    last position the vehicle's own data holds (never one it holds: ``log_positions_after``), so
    the recording follows the vehicle home after its agent stopped logging (an agent logs its
    fixes through the return and the landing, but one that died, was killed or lost its link
    stops early); none are added for a vehicle the data does not hold.
    """
    paths = [Path(p) for p in paths]
    out_path = Path(out_path)
    if not paths:
        raise ValueError("nothing to merge")
    if out_path.resolve() in {p.resolve() for p in paths}:
        raise ValueError(f"{out_path} is also an input: write the merge elsewhere")
    contents, lost = [], {}
    for p in paths:  # a damaged input (a killed agent's) as far as it goes
        try:
            contents.append(read_rrd(p))
        except ValueError as exc:
            if not skip_unreadable:
                raise
            lost[str(p)] = str(exc)
    if not contents:
        raise ValueError("no input has anything readable: " + "; ".join(lost.values()))
    paths = [c.path for c in contents]
    identities = {(c.application_id, c.recording_id) for c in contents}
    if len(identities) != 1:
        raise ValueError("inputs belong to different recordings: " + ", ".join(sorted(f"{a}/{r}" for a, r in identities)))
    (application_id, recording_id), = identities

    offsets = (None if clock_offsets is None and clock_reference is None
               else {int(v): float(s) for v, s in (clock_offsets or {}).items()})
    shifted, own_clock, inputs = (None if offsets is None else {}), set(), []
    for p, content in zip(paths, contents):
        file_chunks = content.chunks
        if offsets is not None:  # shifted per file, before the files' chunks of one entity are compacted together
            vehicle = file_vehicle(p, file_chunks)
            if vehicle in offsets:
                file_chunks = [shift_mission_time(c, offsets[vehicle]) for c in file_chunks]
                shifted[vehicle] = offsets[vehicle]
            elif vehicle is not None:
                own_clock.add(vehicle)
        inputs += file_chunks
    stream = LazyChunkStream.from_iter(inputs)
    chunks = stream.collect().stream().to_chunks() if compact else stream.to_chunks()
    chunks = [sort_on_mission_time(c) for c in chunks]  # the agents' events interleave in one chunk
    entity_paths = {c.entity_path for c in chunks}
    vehicles = layout.vehicles_in(entity_paths)
    arena = truth.world.arena if truth is not None else _arena_of(chunks)

    out = open_recording(out_path, recording_id, application_id=application_id, send_properties=False)
    try:
        if truth is not None:
            log_frames(out)
            log_arena(out, arena)
            log_truth(out, truth)
        out.send_chunks(chunks)
        if shifted is not None:
            out.send_property(layout.CLOCK_PROPERTY, clock_property(clock_reference, shifted, own_clock))
        if result:
            flat = {k: v for k, v in result.items() if isinstance(v, (bool, int, float, str))}
            out.send_property(layout.RESULT_PROPERTY, rr.AnyValues(**flat))
        if events:
            log_events(out, events)
        if positions:
            log_positions_after(out, positions, last_position_times(chunks, vehicles))
        if blueprint:
            out.send_blueprint(layout.mission_blueprint(vehicles, arena=arena))
    finally:
        out.flush()
        out.disconnect()
    lost.update({str(c.path): c.lost for c in contents if c.lost})
    return MergedRecording(out_path, application_id, recording_id, vehicles, len(chunks), len(paths), shifted,
                           lost or None)


def last_position_times(chunks, vehicles) -> dict[int, float]:
    """{vehicle: the latest mission time of its logged positions} (the vehicles that logged one)."""
    last: dict[int, float] = {}
    by_path = {"/" + layout.position(v).strip("/"): v for v in vehicles}  # a chunk's path has the leading /
    for chunk in chunks:
        vehicle = by_path.get(chunk.entity_path)
        if vehicle is None or chunk.is_static or layout.MISSION_TIME not in chunk.timeline_names:
            continue
        t = chunk.to_record_batch().column(layout.MISSION_TIME).cast(pa.int64()).to_numpy(zero_copy_only=False)
        if len(t):
            last[vehicle] = max(last.get(vehicle, float("-inf")), float(t.max()) / 1e9)
    return last


SAME_FIX_S = 0.0005  # a ground fix this close after the agent's last logged one is that fix (half a time_boot_ms)


def log_positions_after(stream: rr.RecordingStream, positions: Mapping[int, Any], after: Mapping[int, float]) -> None:
    """Each vehicle's ``positions`` (mission time, x, y) later than ``after[vehicle]``, as columns, in
    time order. The agent logs its fixes through the landing: a ground row of its last fix carries
    the same stamp, through another path's rounding (float seconds here, the file's nanoseconds),
    so rows within ``SAME_FIX_S`` of it are that fix, not a later one."""
    for vehicle, rows in positions.items():
        if vehicle not in after:
            continue
        data = np.array([r for r in rows if r[0] > after[vehicle] + SAME_FIX_S], float).reshape(-1, 3)
        if not len(data):
            continue
        data = data[np.argsort(data[:, 0], kind="stable")]  # in time order, whatever order they were heard in
        stream.send_columns(layout.position(vehicle), [rr.TimeColumn(layout.MISSION_TIME, duration=data[:, 0])],
                            rr.Points2D.columns(positions=data[:, 1:3]))


def file_vehicle(path: Path, chunks) -> int | None:
    """The one vehicle whose entities ``chunks`` (one input file) hold; None if none."""
    held = layout.vehicles_in(c.entity_path for c in chunks)
    if len(held) > 1:
        raise ValueError(f"{path}: holds vehicles {', '.join(map(str, held))}; clock offsets need one vehicle per file")
    return held[0] if held else None


def shift_mission_time(chunk: Chunk, seconds: float) -> Chunk:
    """``chunk`` with every ``mission_time`` stamp moved by ``seconds`` (its dtype, row ids and
    other timelines kept); a static chunk, or one without that timeline, as it is."""
    if chunk.is_static or layout.MISSION_TIME not in chunk.timeline_names or seconds == 0.0:
        return chunk
    batch = chunk.to_record_batch()
    index = batch.schema.get_field_index(layout.MISSION_TIME)
    column = batch.column(index)
    if column.type != pa.duration("ns"):
        raise ValueError(f"{chunk.entity_path}: {layout.MISSION_TIME} is {column.type}, not duration[ns]")
    moved = pa.array(column.cast(pa.int64()).to_numpy(zero_copy_only=False) + round(seconds * 1e9),
                     pa.int64()).cast(column.type)
    # same field (its rerun:* metadata; a constant shift keeps it sorted) and the chunk id: one chunk back
    (out,) = Chunk.from_record_batch(batch.set_column(index, batch.schema.field(index), moved))
    return out


def sort_on_mission_time(chunk: Chunk) -> Chunk:
    """``chunk`` with its rows in ``mission_time`` order (ties in logging order), as the event log
    of several agents must be once their rows share chunks; a sorted chunk as it is. The row ids
    (TUIDs: big-endian, so byte order is logging order) are handed out again in the new row order,
    so the chunk stays sorted by row id too, as the SDK's store requires of a chunk it collects;
    the other sort flags are dropped for the SDK to set anew."""
    if chunk.is_static or layout.MISSION_TIME not in chunk.timeline_names:
        return chunk
    batch = chunk.to_record_batch()
    t = batch.column(layout.MISSION_TIME).cast(pa.int64()).to_numpy(zero_copy_only=False)
    if len(t) < 2 or bool((t[1:] >= t[:-1]).all()):
        return chunk
    row_id = next(i for i, f in enumerate(batch.schema) if (f.metadata or {}).get(b"rerun:kind") == b"control")
    ids = batch.column(row_id)
    by_id = sorted(range(len(ids)), key=lambda i: ids[i].as_py())
    rank = {row: k for k, row in enumerate(by_id)}
    rows = sorted(range(len(t)), key=lambda i: (t[i], rank[i]))  # time, then logging order
    ordered = batch.take(pa.array(rows))
    ordered = ordered.set_column(row_id, batch.schema.field(row_id), ids.take(pa.array(by_id)))
    fields = [f if i == row_id else f.with_metadata({k: v for k, v in (f.metadata or {}).items()
                                                      if k != b"rerun:is_sorted"})
              for i, f in enumerate(ordered.schema)]
    (out,) = Chunk.from_record_batch(pa.RecordBatch.from_arrays(
        ordered.columns, schema=pa.schema(fields, metadata=ordered.schema.metadata)))
    return out


def clock_property(reference: str | None, shifted: Mapping[int, float], own_clock: Iterable[int]) -> rr.AnyValues:
    """The ``clock`` property of a merge: ``reference``, ``applied`` (the offsets are in the data:
    readers must not add them), ``v<sysid>`` = s added to that vehicle's mission time, and
    ``own_clock``: the vehicles left on their own clock (no offset known), comma-separated."""
    fields: dict[str, Any] = {"applied": True, **{f"v{v}": float(s) for v, s in sorted(shifted.items())}}
    if reference is not None:
        fields["reference"] = str(reference)
    if own_clock:
        fields["own_clock"] = ",".join(str(v) for v in sorted(own_clock))
    return rr.AnyValues(**fields)


def _arena_of(chunks) -> tuple | None:
    """The arena box an observer logged (static ``world/arena``), for the blueprint's view bounds."""
    for chunk in chunks:
        if chunk.entity_path.strip("/") != layout.ARENA:
            continue
        batch = chunk.to_record_batch()
        if "Boxes2D:mins" in batch.schema.names and "Boxes2D:sizes" in batch.schema.names:
            (x0, y0), = batch.column("Boxes2D:mins").to_pylist()[-1]
            (w, h), = batch.column("Boxes2D:sizes").to_pylist()[-1]
            return ((x0, x0 + w), (y0, y0 + h))
    return None


__all__ = ["MergedRecording", "clock_property", "merge_recordings", "recording_identity", "shift_mission_time",
           "sort_on_mission_time"]
