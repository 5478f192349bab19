"""A still picture of a recorded mission, drawn from the ``.rrd`` alone (matplotlib, headless).

The true field (when the recording has it), every vehicle's flown path and samples, the
source and the finder — what the Rerun viewer's arena view shows at the end of the mission,
for places without a viewer (a README, a report, CI artefacts).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .rrd_reader import Recording, depth_image, mission_report


def _static_image(recording: Recording, entity: str):
    buffer = recording.static(entity, "DepthImage:buffer")
    fmt = recording.static(entity, "DepthImage:format")
    if buffer is None or fmt is None:
        return None
    shape = (int(fmt[0]["height"]), int(fmt[0]["width"]))
    image = depth_image(buffer).reshape(shape)
    origin = (recording.static(entity, "Transform3D:translation") or [[0.0, 0.0, 0.0]])[0]
    scale = (recording.static(entity, "Transform3D:scale") or [[1.0, 1.0, 1.0]])[0]
    extent = (origin[0], origin[0] + scale[0] * shape[1], origin[1], origin[1] + scale[1] * shape[0])
    return image, extent


def _flown_path(recording: Recording, vehicle: int, samples: list) -> np.ndarray | None:
    """The vehicle's positions over time (its logged positions, else its sample points), (n, 2)."""
    positions = recording.column(f"world/vehicles/{vehicle}/position", "Points2D:positions")
    points = [row[0] for row in positions.values if row]
    if len(points) < 2:
        points = samples
    return np.asarray(points, dtype=float)[:, :2] if len(points) >= 2 else None


def mission_title(report) -> str:
    """What happened, on the swarm's clock: found (by whom, when), interrupted, or not found."""
    mission = report.mission or {}
    head = f"{mission.get('config', '')} {mission.get('variant', '')}".strip()
    result = report.result or {}
    if report.found:
        what = f"found by vehicle {report.finder} at t = {report.t_found:.1f} s (swarm mission time)"
    elif result.get("interrupted"):
        what = f"interrupted at t = {report.t_end or 0.0:.1f} s, before the source was found"
    else:
        what = "source not found"
    return f"{head}: {what}" if head else what


def render_mission(paths, out: str | Path, title: str | None = None) -> Path:
    """Draw the recording(s) ``paths`` (or a ``Recording`` read already) to the PNG ``out``; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    recording = paths if isinstance(paths, Recording) else Recording(paths)
    fig, ax = plt.subplots(figsize=(6.4, 6.0))
    field = _static_image(recording, "world/truth/field")
    if field is not None:
        image, extent = field
        shown = ax.imshow(image, origin="lower", extent=extent, cmap="viridis", alpha=0.85)
        fig.colorbar(shown, ax=ax, fraction=0.046, pad=0.04, label="true signal")
    centers = recording.static("world/arena", "Boxes2D:centers")
    halves = recording.static("world/arena", "Boxes2D:half_sizes")
    if centers and halves:
        (cx, cy), (hx, hy) = centers[0], halves[0]
        ax.plot([cx - hx, cx + hx, cx + hx, cx - hx, cx - hx], [cy - hy, cy - hy, cy + hy, cy + hy, cy - hy],
                color="black", lw=1)
        ax.set_xlim(cx - hx * 1.03, cx + hx * 1.03)
        ax.set_ylim(cy - hy * 1.03, cy + hy * 1.03)
    for vehicle in recording.vehicles():
        samples = recording.column(f"world/vehicles/{vehicle}/observations", "Points2D:positions")
        points = [p for row in samples.values for p in row]
        flown = _flown_path(recording, vehicle, points)
        strips = recording.column(f"world/vehicles/{vehicle}/path", "LineStrips2D:strips")
        planned = np.asarray(strips.values[-1][0], dtype=float) if len(strips) and strips.values[-1] else None
        colour = None
        if flown is not None:  # where it flew, whether or not it ever planned (a vehicle cut short)
            (line,) = ax.plot(flown[:, 0], flown[:, 1], lw=1.4, label=f"vehicle {vehicle}")
            colour = line.get_color()
            ax.plot(flown[-1, 0], flown[-1, 1], "o", ms=4, color=colour)
        if planned is not None:
            ax.plot(planned[:, 0], planned[:, 1], lw=0.8, ls="--", color=colour,
                    label=None if colour else f"vehicle {vehicle} (planned)")
        if points:
            pts = np.asarray(points, dtype=float)
            ax.scatter(pts[:, 0], pts[:, 1], s=3, color="white", edgecolors="none", alpha=0.7)
    source = recording.static("world/truth/source", "Points2D:positions")
    if source:
        ax.plot(source[0][0], source[0][1], "x", color="red", ms=10, mew=2, label="source")
    report = mission_report(recording)
    if report.found_position is not None:
        ax.plot(*report.found_position[:2], "*", color="white", ms=14, mec="black", label="found here")
    if title is None:
        title = mission_title(report)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_aspect("equal")
    # below the axes: inside, the legend covered vehicle 1's lane along the arena's lower edge
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, fontsize=7, frameon=False)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out
