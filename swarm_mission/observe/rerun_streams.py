"""The recording streams and the static entities every recording shares, written once for the
observer (``rerun_observer``), the merge (``rrd_merge``) and the live viewer's layout: a mission's
recording id, a file stream (teed to a live viewer on request: ``observe.live``), the y-up frames,
the arena, the ground truth (simulation only), the event log's outside lines, and the value
colours and image grids in metres.
"""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from . import rerun_layout as layout


def new_recording_id(mission_name: str = "mission") -> str:
    """A fresh recording id for one mission: every agent of the mission logs with it."""
    return f"{mission_name}-{uuid.uuid4().hex[:12]}"


def open_recording(path: str | Path, recording_id: str, *, application_id: str = layout.APPLICATION_ID,
                   log_wall_time: bool = True, send_properties: bool = True,
                   live_url: str | None = None) -> rr.RecordingStream:
    """A recording stream of its own that writes ``path`` (the footer is written on disconnect) and,
    with ``live_url``, mirrors every call to a viewer there on a stream of its own, which never
    makes the file's wait (``observe.live.TeeStream``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stream = rr.RecordingStream(application_id, recording_id=recording_id, send_properties=send_properties)
    stream.save(path)
    if not log_wall_time:
        stream.set_log_time_enabled(False)
    if live_url:
        from .live import TeeStream, open_live

        live = open_live(application_id, recording_id, live_url, send_properties=send_properties)
        if not log_wall_time:
            live.call("set_log_time_enabled", False)
        return TeeStream(stream, live)
    return stream


_VIRIDIS: np.ndarray | None = None


def value_colors(values, lo: float, hi: float) -> np.ndarray:
    """Viridis colours (uint8 RGB) of ``values`` scaled into [lo, hi]: observations coloured by value."""
    global _VIRIDIS
    if _VIRIDIS is None:  # a 256-entry table once: matplotlib per point costs ~0.5 ms
        from matplotlib import colormaps

        _VIRIDIS = (colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)
    span = hi - lo if hi > lo else 1.0
    scaled = np.clip((np.asarray(values, float) - lo) / span, 0.0, 1.0)
    return _VIRIDIS[np.rint(scaled * 255).astype(int)]


def cell_centres(arena, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An n × n grid of cell centres over the arena: (xs, ys, points (n*n, 2)), rows running along y."""
    (x0, x1), (y0, y1) = arena
    xs = x0 + (np.arange(n) + 0.5) * (x1 - x0) / n
    ys = y0 + (np.arange(n) + 0.5) * (y1 - y0) / n
    gx, gy = np.meshgrid(xs, ys)
    return xs, ys, np.column_stack([gx.ravel(), gy.ravel()])


def image_transform(arena, n: int) -> rr.Transform3D:
    """Pixels of an n × n image over the arena into metres: pixel (i, j) covers cell (i, j)."""
    (x0, x1), (y0, y1) = arena
    return rr.Transform3D(translation=[x0, y0, 0.0], scale=[(x1 - x0) / n, (y1 - y0) / n, 1.0])


def log_frames(stream: rr.RecordingStream) -> None:
    """The static y-up flip of both roots (see rerun_layout)."""
    for root in (layout.WORLD, layout.GP_ROOT):
        stream.log(root, rr.Transform3D(mat3x3=layout.Y_UP), static=True)


def log_arena(stream: rr.RecordingStream, arena) -> None:
    (x0, x1), (y0, y1) = arena
    stream.log(layout.ARENA, rr.Boxes2D(mins=[[x0, y0]], sizes=[[x1 - x0, y1 - y0]], colors=[(200, 200, 200)],
                                        draw_order=layout.DRAW_ARENA), static=True)


def log_events(stream: rr.RecordingStream, events, *, kind: str = "lockstep", level: str = "WARN") -> None:
    """Lines of the event log from outside the agents: (mission time, text, vehicle or None)."""
    for t, text, vehicle in events:
        stream.set_time(layout.MISSION_TIME, duration=float(t))
        extra = {"kind": kind} if vehicle is None else {"kind": kind, "vehicle": int(vehicle)}
        stream.log(layout.EVENTS, rr.TextLog(text, level=level), rr.AnyValues(**extra))


def log_truth(stream: rr.RecordingStream, truth: Any, *, grid: int = 100, value_range=None) -> None:
    """Ground truth (simulation only), static: the true field as an image in metres, the source as its ε-disc.

    ``truth`` is a ``swarm_mission.world.SignalField`` (anything with ``.world`` and ``.grid(n)``).
    """
    world = truth.world
    _, values = truth.grid(grid)
    image = np.asarray(values, np.float32).reshape(grid, grid)
    lo, hi = value_range if value_range else (float(image.min()), float(image.max()))
    stream.log(layout.TRUTH_FIELD, rr.DepthImage(image, meter=1.0, colormap="viridis", depth_range=(lo, hi),
                                                 draw_order=layout.DRAW_FIELD),
               image_transform(world.arena, grid), static=True)
    sx, sy = world.source
    stream.log(layout.TRUTH_SOURCE, rr.Points2D([[sx, sy]], radii=[world.detection_radius], colors=[(255, 40, 40)],
                                                labels=["source"], draw_order=layout.DRAW_SOURCE), static=True)


def send_live_layout(url: str, recording_id: str, vehicles, config, truth=None) -> None:
    """The swarm's blueprint (and, in simulation, the ground truth) to the viewer, under the mission's
    recording id: the agents stream their own entities, the ground adds what only it knows. Never
    blocks the caller longer than ``CLOSE_WAIT_S`` (a viewer that went away costs only this)."""
    from .live import Nowhere, TeeStream, open_live

    live = open_live(layout.APPLICATION_ID, recording_id, url, send_properties=False)
    stream = TeeStream(Nowhere(), live)
    arena = config.world.arena
    log_frames(stream)
    log_arena(stream, arena)
    if truth is not None:
        log_truth(stream, truth)
    stream.send_blueprint(layout.mission_blueprint(list(vehicles), arena=arena))
    stream.disconnect()
