"""Rich tables for the ground station: the fleet (``monitor``) and a running mission (``sim``)."""

from __future__ import annotations

import time

from rich.table import Table

from .groundlink import Fleet, VehicleView


def _num(value, fmt: str, missing: str = "-") -> str:
    return missing if value is None else format(value, fmt)


def _age(view: VehicleView, now: float) -> str:
    age = view.heartbeat_age(now)
    if age is None:
        return "-"
    text = f"{age:.1f} s"
    return f"[red]{text}[/red]" if age > 3.0 else text


def fleet_table(fleet: Fleet, title: str, arena: bool = False, now: float | None = None) -> Table:
    """One row per vehicle: what ``swarm-mission monitor`` shows."""
    now = time.monotonic() if now is None else now
    table = Table(title=title, title_justify="left", expand=False)
    for name in ("sysid", "mode", "armed", "lat", "lon", "alt m"):
        table.add_column(name, justify="right" if name not in ("mode",) else "left")
    if arena:
        table.add_column("x m", justify="right")
        table.add_column("y m", justify="right")
    for name in ("battery", "heartbeat", "mission state", "last message"):
        table.add_column(name, justify="left" if name in ("mission state", "last message") else "right")
    for v in fleet.sorted():
        row = [str(v.sysid), v.mode, "[bold]ARMED[/bold]" if v.armed else "disarmed",
               _num(v.lat, ".7f"), _num(v.lon, ".7f"), _num(v.alt_rel, ".2f")]
        if arena:
            row += [_num(v.arena_xy and v.arena_xy[0], ".2f"), _num(v.arena_xy and v.arena_xy[1], ".2f")]
        battery = "-" if v.battery_pct is None else f"{v.battery_pct}%" + (
            f" {v.voltage:.1f} V" if v.voltage is not None else "")
        row += [battery, _age(v, now), v.mission_state or "-", (v.last_text or "")[:40]]
        table.add_row(*row)
    if not fleet.vehicles:
        table.caption = "no vehicle heard yet"
    return table


def fleet_lines(fleet: Fleet, elapsed_s: float, arena: bool = False, now: float | None = None) -> list[str]:
    """``monitor`` without a terminal: one plain line per vehicle, every value in full (no table to
    squeeze), stamped with the seconds since the monitor started; one line when none is heard yet."""
    now = time.monotonic() if now is None else now
    stamp = f"[{elapsed_s:7.1f} s]"
    if not fleet.vehicles:
        return [f"{stamp} no vehicle heard yet"]
    lines = []
    for v in fleet.sorted():
        parts = [f"vehicle {v.sysid}:", v.mode, "ARMED" if v.armed else "disarmed",
                 f"lat {_num(v.lat, '.7f')}", f"lon {_num(v.lon, '.7f')}", f"alt {_num(v.alt_rel, '.2f')} m"]
        if arena:
            xy = v.arena_xy or (None, None)
            parts += [f"x {_num(xy[0], '.2f')} m", f"y {_num(xy[1], '.2f')} m"]
        battery = "-" if v.battery_pct is None else f"{v.battery_pct}%" + (
            f" {v.voltage:.1f} V" if v.voltage is not None else "")
        age = v.heartbeat_age(now)
        parts += [f"battery {battery}", f"heartbeat {'-' if age is None else f'{age:.1f} s'} ago",
                  f"mission {v.mission_state or '-'}"]
        if v.last_text:
            parts.append(f"last message {v.last_text!r}")
        lines.append(f"{stamp} " + " ".join(parts[:1] + [", ".join(parts[1:])]))
    return lines


def mission_table(rows: list[dict], title: str, caption: str = "") -> Table:
    """The ``sim`` display: one row per vehicle of a running mission (see orchestrator.vehicle_rows)."""
    table = Table(title=title, title_justify="left", caption=caption, caption_justify="left")
    for name, justify in (("sysid", "right"), ("agent", "left"), ("mission state", "left"), ("mode", "left"),
                          ("armed", "left"), ("x m", "right"), ("y m", "right"), ("alt m", "right"),
                          ("radio out", "right"), ("radio in", "right"), ("detector", "left")):
        table.add_column(name, justify=justify)
    for r in rows:
        table.add_row(str(r["sysid"]), r["agent"], r["state"], r["mode"], "ARMED" if r["armed"] else "-",
                      _num(r["x"], ".2f"), _num(r["y"], ".2f"), _num(r["alt"], ".2f"),
                      _num(r["radio_out"], "d"), _num(r["radio_in"], "d"),
                      "[bold green]SOURCE[/bold green]" if r["detected"] else "")
    return table
