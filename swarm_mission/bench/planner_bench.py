"""``swarm-mission bench planner``: time plan_next_waypoint on a Case-2-like problem.

N observations of the Case-2 field along realistic legs (five robots flying straight legs of
up to V·T from the centre, sampled at the sensor rate), M peers each announcing a leg of
V·T, repeated decisions on a sliding window of the newest N samples with the previous
fit as warm start. In the same process: one Cholesky of an N×N kernel matrix (the floor of
any exact GP decision), and the optimality gap of each decision against a dense
brute-force search of the reachable disk with the exact σ (every pending point, no spline).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from swarm_mission.config import load_config
from swarm_mission.planning.gp import PendingConditioned, se_kernel
from swarm_mission.planning.optimize import disk_candidates, project_into_disk
from swarm_mission.planning.params import params_from_config
from swarm_mission.planning.pending import ExactSigma, pending_samples
from swarm_mission.planning.planner import decide
from swarm_mission.types import PeerPlan
from swarm_mission.world import SignalField


def realistic_legs(params, field: SignalField, total: int, rng: np.random.Generator, robots: int = 5):
    """Observations from ``robots`` robots flying legs of 0.3–1.0 × V·T in random directions
    (reflected off the arena walls), one sample per 1/f s; interleaved leg by leg."""
    (x0, x1), (y0, y1) = params.arena
    spacing = params.speed / params.sensor_rate
    positions = [np.zeros(2) for _ in range(robots)]
    headings = [2 * math.pi * r / robots for r in range(robots)]
    samples, ends = [], []
    while sum(len(s) for s in samples) < total:
        for r in range(robots):
            headings[r] += rng.normal(0.0, 0.8)
            length = params.reach * rng.uniform(0.3, 1.0)
            target = positions[r] + length * np.array([math.cos(headings[r]), math.sin(headings[r])])
            if not (x0 <= target[0] <= x1 and y0 <= target[1] <= y1):
                headings[r] += math.pi
                target = np.clip(target, [x0, y0], [x1, y1])
            n = max(1, int(math.ceil(np.linalg.norm(target - positions[r]) / spacing - 1e-9)))
            u = np.arange(1, n + 1)[:, None] / n
            samples.append(u * target + (1 - u) * positions[r])
            ends.append((r, sum(len(s) for s in samples), target.copy()))
            positions[r] = target
    X = np.vstack(samples)
    return X, field(X), ends


def random_peer_legs(params, peers: int, rng: np.random.Generator) -> list[PeerPlan]:
    (x0, x1), (y0, y1) = params.arena
    plans = []
    for i in range(peers):
        start = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        theta = rng.uniform(0, 2 * math.pi)
        end = np.clip(start + params.reach * np.array([math.cos(theta), math.sin(theta)]), [x0, y0], [x1, y1])
        plans.append(PeerPlan(vehicle=i + 2, leg_start=tuple(start), waypoint=tuple(end)))
    return plans


def time_cholesky(X: np.ndarray, hyper, repeats: int = 15) -> float:
    K = se_kernel(X, X, hyper.signal_var, hyper.length_scale)
    K[np.diag_indices_from(K)] += hyper.noise_var
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        sla.cholesky(K, lower=True, check_finite=False)
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1e3)


def optimality_gap(decision, peers, params, dense: int = 4000, shortlist: int = 40) -> float:
    """How far the chosen acquisition falls below the brute-force best, as a fraction.

    Brute force: ``dense`` points evenly over the reachable disk ∩ arena scored with the
    planner's own objective, then the best ``shortlist`` and the chosen waypoint re-scored
    with the exact σ (conditioned on every pending point, evaluated at every node)."""
    obj = decision.acquisition
    x_r = obj.position
    pool = project_into_disk(disk_candidates(x_r, params.reach, dense), x_r, params.reach, params.arena)
    if params.variant == "sync":
        phi = np.linspace(0, 2 * math.pi, dense, endpoint=False)
        pool = x_r + params.reach * np.column_stack([np.cos(phi), np.sin(phi)])
        (ax0, ax1), (ay0, ay1) = params.arena
        pool = pool[(pool[:, 0] >= ax0) & (pool[:, 0] <= ax1) & (pool[:, 1] >= ay0) & (pool[:, 1] <= ay1)]
    top = pool[np.argsort(-obj(pool))[:shortlist]]
    exact_sigma = ExactSigma(PendingConditioned(decision.model, pending_samples(peers, params.speed,
                                                                                params.sensor_rate)))
    exact = replace_sigma(obj, exact_sigma)
    scores = exact(np.vstack([decision.maximum.point[None, :], top]))
    chosen, best = float(scores[0]), float(scores.max())
    return max(0.0, (best - chosen) / best) if best > 0 else 0.0


def replace_sigma(obj, sigma_field):
    clone = object.__new__(type(obj))
    clone.__dict__.update(obj.__dict__)
    clone.sigma_field = sigma_field
    return clone


def run(samples: int, peers: int, decisions: int = 10, seed: int = 0, *, config_path: Path,
        mission_time: float = 200.0, gap: bool = True, variant: str | None = None, optimizer: str | None = None) -> dict:
    """One optimizer's figures (the config's, or ``optimizer``)."""
    return run_interleaved([optimizer], samples, peers, decisions, seed, config_path=config_path,
                           mission_time=mission_time, gap=gap, variant=variant)[0]


def run_interleaved(optimizers, samples: int, peers: int, decisions: int = 10, seed: int = 0, *, config_path: Path,
                    mission_time: float = 200.0, gap: bool = True, variant: str | None = None) -> list[dict]:
    """Each optimizer's figures on the same problem, its decisions interleaved with the others'.

    Decision k is taken by every optimizer in turn (the order rotated by one at each k) before
    decision k + 1: a drift of the machine's speed over the run (another job starting, the CPU
    clocking down) falls on every optimizer alike. Run one after another, the shared stages (fit,
    pending, σ grid: the same work for every optimizer) drifted by up to 20 % between the first
    optimizer and the last (docs/performance.md, "bench planner"). Each optimizer has its own warm start
    and its own copy of the random stream, so its decisions are the ones it takes alone."""
    config = load_config(config_path)
    base = params_from_config(config, variant)
    field = SignalField(config.world)
    rng = np.random.default_rng(seed)
    X_all, y_all, ends = realistic_legs(base, field, samples + 40 * decisions, rng)
    peer_plans = random_peer_legs(base, peers, rng)
    window_ends = [e for e in ends if e[1] >= samples][:decisions]
    runs = [_OptimizerRun(base if name is None else replace(base, optimizer=name), copy.deepcopy(rng))
            for name in optimizers]
    for k, (robot, end, position) in enumerate(window_ends):
        X, y = X_all[end - samples : end], y_all[end - samples : end]
        for i in range(len(runs)):
            one = runs[(i + k) % len(runs)]
            decision = decide(tuple(position), X, y, peer_plans, one.params, mission_time, one.rng, robot_index=1,
                              n_robots=peers + 1, decision_index=5, warm_start=one.hyper, clock=time.perf_counter)
            one.record(decision.plan)
            if gap:
                one.gaps.append(optimality_gap(decision, peer_plans, one.params))
    return [one.figures(samples, peers, seed, cholesky_ms=time_cholesky(X_all[-samples:], one.hyper)) for one in runs]


class _OptimizerRun:
    """One optimizer's state and timings in an interleaved benchmark."""

    def __init__(self, params, rng: np.random.Generator):
        self.params, self.rng, self.hyper = params, rng, None
        self.times, self.gaps, self.used, self.pending, self.stages, self.waypoints = [], [], [], [], [], []

    def record(self, plan) -> None:
        self.hyper = plan.hyper
        self.times.append(plan.timings_ms["total"])
        self.stages.append(plan.timings_ms)
        self.used.append(plan.samples_used)
        self.pending.append(plan.pending_used)
        self.waypoints.append([round(float(v), 6) for v in plan.waypoint])

    def figures(self, samples: int, peers: int, seed: int, cholesky_ms: float) -> dict:
        params, times, gaps, hyper = self.params, self.times, self.gaps, self.hyper
        median_ms = float(np.median(times))
        return {
            "samples": samples,
            "peers": peers,
            "decisions": len(times),
            "variant": params.variant,
            "optimizer": params.optimizer,
            "median_ms": round(median_ms, 3),
            "p95_ms": round(float(np.percentile(times, 95)), 3),
            "stages_median_ms": {k: round(float(np.median([s.get(k, 0.0) for s in self.stages])), 3)
                                 for k in ("fit", "x_star", "pending", "sigma_grid", "optimize")},
            "cholesky_ms": round(cholesky_ms, 3),
            "ratio_to_cholesky": round(median_ms / cholesky_ms, 2),
            "optimality_gap_median": round(float(np.median(gaps)), 5) if gaps else None,
            "optimality_gap_max": round(float(np.max(gaps)), 5) if gaps else None,
            "samples_used": int(np.median(self.used)),
            "pending_known": peers * int(math.ceil(params.reach * params.sensor_rate / params.speed - 1e-9)),
            "pending_used_median": int(np.median(self.pending)),
            "length_scale": round(hyper.length_scale, 3) if hyper else None,
            "seed": seed,
            "interleaved": True,
            "waypoints": self.waypoints,
        }
