"""PNG figures for the experiments (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from swarm_mission.world import SignalField  # noqa: E402
from swarm_mission.config import VARIANTS, load_config  # noqa: E402


def plain_number(value: float, _position=None) -> str:
    """A tick label as a person writes it: 0.2, 1, 15, 0.05 (never 2.0×10⁻¹)."""
    return f"{value:.6g}"


TAU_TICKS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0)


def tau_axis(ax, values: Sequence[float]) -> None:
    """τ's y axis in plain numbers: linear while τ stays below 10; beyond, symlog (linear below 1) with
    ticks at 0, 0.2, 0.5, 1, 2, 5, 10, ... so a few large τ do not squash the rest."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, MaxNLocator, NullFormatter

    top = max([abs(v) for v in values if np.isfinite(v)], default=1.0)
    if top > 10.0:
        ax.set_yscale("symlog", linthresh=1.0)
        ax.yaxis.set_major_locator(FixedLocator([t for t in TAU_TICKS if t <= top * 1.5]))
    else:
        ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
    ax.yaxis.set_major_formatter(FuncFormatter(plain_number))
    ax.yaxis.set_minor_formatter(NullFormatter())


def tau_figure(rows: Sequence[dict], *, paper: dict, labels: dict):
    """τ of every successful mission per variant (one panel per case), the paper's τ as a red bar."""
    from matplotlib.lines import Line2D

    cases = sorted({r["label"] for r in rows})
    fig, axes = plt.subplots(1, len(cases), figsize=(6 * len(cases), 4.5), squeeze=False)
    for ax, case in zip(axes[0], cases):
        variants = [v for v in VARIANTS if any(r["label"] == case and r["variant"] == v for r in rows)]
        shown = []
        for i, variant in enumerate(variants):
            members = [r for r in rows if r["label"] == case and r["variant"] == variant]
            taus = [r["tau"] for r in members if r["found"]]
            if taus:
                jitter = np.linspace(-0.15, 0.15, len(taus)) if len(taus) > 1 else [0.0]
                ax.scatter(i + np.asarray(jitter), taus, s=14, alpha=0.7, color="tab:blue")
                ax.hlines(np.median(taus), i - 0.3, i + 0.3, color="tab:blue", lw=2)
                shown += taus
            failed = len(members) - len(taus)
            if failed:
                ax.annotate(f"{failed}/{len(members)} failed", (i, 0.02), xycoords=("data", "axes fraction"),
                            ha="center", fontsize=8, color="tab:red")
            reference = paper.get((case, variant), (None, None))[0]
            if reference is not None:
                ax.hlines(reference, i - 0.35, i + 0.35, color="tab:red", lw=1.5, linestyles="--")
                shown.append(reference)
        ax.set_xticks(range(len(variants)), [labels.get(v, v) for v in variants], rotation=20, ha="right", fontsize=8)
        tau_axis(ax, shown)
        ax.set_ylabel("relative completion time τ")
        ax.set_xlabel("variant")
        ax.set_title(f"{case}: τ per variant", fontsize=9)
        ax.legend(handles=[Line2D([], [], marker="o", ls="", color="tab:blue", alpha=0.7, label="a mission"),
                           Line2D([], [], color="tab:blue", lw=2, label="median"),
                           Line2D([], [], color="tab:red", lw=1.5, ls="--", label="paper")], fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def tau_by_variant(rows: Sequence[dict], path: Path, *, paper: dict, labels: dict) -> None:
    """``tau_figure`` to the PNG ``path``."""
    fig = tau_figure(rows, paper=paper, labels=labels)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def trajectories_figure(config_path: str, overrides: Sequence[str], examples: Sequence[dict], *, labels: dict):
    """One panel per variant: every robot's path over the true field's contours, in metres."""
    config = load_config(config_path, list(overrides))
    field = SignalField(config.world)
    (x0, x1), (y0, y1) = config.world.arena
    gx, gy = np.meshgrid(np.linspace(x0, x1, 120), np.linspace(y0, y1, 120))
    values = field(np.stack([gx, gy], axis=-1))
    fig, axes = plt.subplots(1, len(examples), figsize=(4 * len(examples), 4.6), squeeze=False)
    for ax, result in zip(axes[0], examples):
        shaded = ax.contourf(gx, gy, values, levels=20, cmap="Greys", alpha=0.6)
        for robot in result["per_robot"]:
            pts = np.array([(x, y) for _, x, y in robot.get("path", [])])
            if len(pts):
                (line,) = ax.plot(pts[:, 0], pts[:, 1], lw=0.8, label=f"robot {robot['robot']}")
                ax.plot(pts[-1, 0], pts[-1, 1], "o", ms=3, color=line.get_color())
        sx, sy = config.world.source
        ax.add_patch(plt.Circle((sx, sy), config.world.detection_radius, color="tab:green", fill=False, lw=1.5))
        ax.plot(sx, sy, "x", color="tab:green", label="source (circle: ε)")
        outcome = f"τ = {result['tau']:.2f}" if result["found"] else "not found"
        ax.set_title(f"{labels.get(result['variant'], result['variant'])}: {outcome}", fontsize=9)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("x east (m)")
        ax.set_ylabel("y north (m)")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3, fontsize=7, frameon=False)
    fig.colorbar(shaded, ax=list(axes[0]), fraction=0.03, pad=0.02, label="true signal")
    fig.suptitle(f"{config.name}, seed {examples[0]['seed']}, {examples[0]['robots']} robots", fontsize=10)
    return fig


def trajectories(config_path: str, overrides: Sequence[str], examples: Sequence[dict], path: Path, *, labels: dict) -> None:
    """``trajectories_figure`` to the PNG ``path``."""
    fig = trajectories_figure(config_path, overrides, examples, labels=labels)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def scaling(cells, path: Path) -> None:
    """τ, δ and planning time per decision against swarm size (median, IQR as error bars)."""
    sizes = [c.robots for c in cells]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))

    def with_iqr(ax, medians, iqrs, label):
        ms = [np.nan if m is None else m for m in medians]
        lo = [0 if (m is None or q is None) else m - q[0] for m, q in zip(medians, iqrs)]
        hi = [0 if (m is None or q is None) else q[1] - m for m, q in zip(medians, iqrs)]
        ax.errorbar(sizes, ms, yerr=[lo, hi], marker="o", capsize=3, label=label)

    with_iqr(axes[0], [c.tau_median for c in cells], [c.tau_iqr for c in cells], "τ")
    axes[0].set_ylabel("relative completion time τ")
    for c in cells:
        if c.success is not None and c.success < 1:
            axes[0].annotate(f"{c.success:.0%}", (c.robots, 0), textcoords="offset points", xytext=(0, 5), fontsize=7, color="tab:red")
    with_iqr(axes[1], [c.delta_median for c in cells], [c.delta_iqr for c in cells], "δ")
    axes[1].set_ylabel("mapping error δ (swarm mean)")
    axes[2].plot(sizes, [np.nan if c.planning_ms_median is None else c.planning_ms_median for c in cells], "o-", label="median")
    axes[2].plot(sizes, [np.nan if c.planning_ms_p95 is None else c.planning_ms_p95 for c in cells], "s--", label="p95")
    axes[2].set_ylabel("planning time per decision, ms")
    axes[2].legend()
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("robots")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
