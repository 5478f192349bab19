"""The experiment figures read as a paper's would: plain-number ticks, labelled axes, legends."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from swarm_mission.sim.plots import plain_number, tau_figure, trajectories_figure

CASE1 = str(Path(__file__).resolve().parents[2] / "configs" / "case1.toml")
PLAIN = re.compile(r"^[−-]?\d+(\.\d+)?$")


def tick_labels(ax, which: str = "y") -> tuple[list[str], list[str]]:
    ax.figure.canvas.draw()
    axis = ax.yaxis if which == "y" else ax.xaxis
    major = [t.get_text() for t in axis.get_ticklabels() if t.get_text()]
    minor = [t.get_text() for t in axis.get_ticklabels(minor=True) if t.get_text()]
    return major, minor


def rows(taus, variant="bayes-swarm"):
    return [dict(label="case1", variant=variant, found=True, tau=t) for t in taus]


@pytest.mark.parametrize("taus", [[0.154, 0.18, 0.21, 0.29], [0.2, 0.4, 3.0], [0.1, 1.5, 40.0, 250.0]])
def test_tau_ticks_are_plain_numbers(taus):
    import matplotlib.pyplot as plt

    fig = tau_figure(rows(taus), paper={("case1", "bayes-swarm"): (0.2, None)}, labels={})
    (ax,) = fig.axes
    major, minor = tick_labels(ax)
    plt.close(fig)
    assert len(major) >= 3 and all(PLAIN.match(label) for label in major), major
    assert minor == []  # no 2.91735×10⁻¹ between the majors


def test_tau_figure_has_labelled_axes_and_a_legend():
    import matplotlib.pyplot as plt

    fig = tau_figure(rows([0.2, 0.3]), paper={}, labels={"bayes-swarm": "Bayes-Swarm"})
    (ax,) = fig.axes
    assert ax.get_ylabel() and ax.get_xlabel() and ax.get_legend() is not None
    plt.close(fig)


def test_trajectories_have_axes_in_metres_and_a_legend():
    import matplotlib.pyplot as plt

    example = {"per_robot": [{"robot": 1, "path": [(0.0, 0.1, 0.1), (5.0, 0.5, 0.6)]},
                             {"robot": 2, "path": [(0.0, 0.2, 0.1), (5.0, 0.9, 0.4)]}],
               "tau": 0.21, "found": True, "variant": "bayes-swarm", "seed": 0, "robots": 2}
    fig = trajectories_figure(CASE1, [], [example], labels={})
    ax = fig.axes[0]
    assert ax.get_xlabel() == "x east (m)" and ax.get_ylabel() == "y north (m)"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[:2] == ["robot 1", "robot 2"] and any("source" in t for t in legend)
    major, _ = tick_labels(ax, "x")
    assert all(PLAIN.match(label) for label in major), major
    plt.close(fig)


def test_plain_number():
    assert [plain_number(v) for v in (0.2, 1.0, 15.0, 0.05, 291.735)] == ["0.2", "1", "15", "0.05", "291.735"]
