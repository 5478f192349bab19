"""plan_next_waypoint: Algorithm 1 of the paper (takeDecision / takeFirstDecision).

Pure: data in (position, observations, peers' plans, parameters, mission time, a
Generator), a ``Plan`` out. Timings are measured only with a ``clock`` the caller passes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.optimize import minimize

from swarm_mission.types import PeerPlan, Point

from . import acquisition as acq
from .gp import GaussianProcess, GPBounds, GPHyper
from .optimize import (Maximum, local_max_in_disk, local_max_on_circle, maximize_in_disk, maximize_on_circle,
                       project_into_disk)
from .params import LIPSCHITZ_ESTIMATE, PlannerParams
from .pending import SigmaSpline, conditioned_model, sigma_grid_size
from .robust import SearchMemory, leaves_no_trap


@dataclass(frozen=True)
class Plan:
    """The next waypoint and why: the acquisition's terms at the chosen point."""

    waypoint: Point
    first_decision: bool
    x_star: Point | None = None  # argmax μ over the arena (Eq. sourceSeeking)
    alpha: float = 0.0  # Eq. alpha-adapt (0 for the explorative variant)
    omega: float = 0.0  # Ω at the waypoint
    sigma: float = 0.0  # Σ at the waypoint
    gamma: float = 1.0  # Γ at the waypoint
    acquisition: float = 0.0  # (αΩ + (1-α)βΣ)Γ at the waypoint
    samples_seen: int = 0
    samples_used: int = 0  # after down-sampling to N_max
    pending_used: int = 0  # pending (pseudo-)samples σ was conditioned on, after relevance and merging
    pending_known: int = 0  # peers' pending samples before reduction
    clipped: bool = False  # Sync only: the leg had to be shortened to stay in the arena
    lipschitz: float | None = None  # the L the penalty used (planner.lipschitz, or its estimate)
    optimizer: str = ""  # which acquisition search chose the waypoint ("algorithm1", "global", or the robust
    # optimizer's "explore" (a trap's decision) and "peak" (a leg at x̄*)); first decisions: planner.optimizer
    escaped: bool = False  # "algorithm1-escape": line 8's solve stalled (``stalled``), the global search chose;
    # "robust": the decision was in a trap (planning/robust.py) and explored
    memory: SearchMemory | None = None  # "robust" only: pass back as memory next time (planning/robust.py)
    hyper: GPHyper | None = None  # fitted GP hyperparameters: pass back as warm_start next time
    timings_ms: dict = field(default_factory=dict)


class _Stopwatch:
    def __init__(self, clock: Callable[[], float] | None):
        self.clock = clock
        self.times: dict[str, float] = {}
        self._start = self._last = clock() if clock else 0.0

    def lap(self, name: str) -> None:
        if self.clock:
            now = self.clock()
            self.times[name] = (now - self._last) * 1e3
            self._last = now

    def finish(self) -> dict:
        if self.clock:
            self.times["total"] = (self.clock() - self._start) * 1e3
        return self.times


def first_decision(position: Point, robot_index: int, n_robots: int, params: PlannerParams) -> Point:
    """takeFirstDecision: robots fan out over Δθ, a full leg d = V·T each.

    θ = rΔθ/m for Δθ = 360° (evenly around), else rΔθ/(m + 1) (strictly inside the fan).
    """
    fan = params.first_fan_deg
    r, m = robot_index, max(1, n_robots)
    theta = math.radians(r * fan / m if fan >= 360.0 else r * fan / (m + 1))
    d = params.reach
    target = np.array([[position[0] + d * math.cos(theta), position[1] + d * math.sin(theta)]])
    x = project_into_disk(target, np.asarray(position, float), d, params.arena)[0]
    return float(x[0]), float(x[1])


def downsample(X: np.ndarray, y: np.ndarray, n_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm 1: keep every k-th observation, k = ⌈n / N_max⌉, so at most N_max remain."""
    n = X.shape[0]
    if n <= n_max:
        return X, y
    factor = -(-n // n_max)
    return X[::factor], y[::factor]


def fit_model(X: np.ndarray, y: np.ndarray, params: PlannerParams, warm_start: GPHyper | None = None
              ) -> GaussianProcess:
    """The robot's GP on its (down-sampled) data: what the planner models the signal with."""
    X, y = downsample(np.asarray(X, float).reshape(-1, 2), np.asarray(y, float).ravel(), params.n_max)
    gp = GaussianProcess(bounds=GPBounds.for_arena(params.arena, params.noise_floor), max_iter=params.hyper_maxiter,
                         rel_tol=1e-8, grad_tol=1e-3)
    subset = None
    if params.hyper_fit_points and X.shape[0] > params.hyper_fit_points:
        subset = np.arange(0, X.shape[0], -(-X.shape[0] // params.hyper_fit_points))
    return gp.fit(X, y, warm_start=warm_start, fit_subset=subset)


def model_argmax(gp: GaussianProcess, arena, best_observed: np.ndarray, grid: int = 25, starts: int = 4,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """x̄* = argmax μ over the arena: L-BFGS-B from the best observed location (Algorithm 1's
    x̂₀), from the best points of a coarse grid of μ and (with ``rng``) from one random point."""
    (x0, x1), (y0, y1) = arena
    gx, gy = np.meshgrid(np.linspace(x0, x1, grid), np.linspace(y0, y1, grid))
    coarse = np.column_stack([gx.ravel(), gy.ravel()])
    mu = gp.predict(coarse)
    seeds = [best_observed] + [coarse[i] for i in np.argsort(-mu)[: starts - 1]]
    if rng is not None:
        seeds.append(np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)]))

    def negative(x):
        m, g = gp.mean_and_gradient(x.reshape(1, 2))
        return -float(m[0]), -g[0]

    best_x, best_v = coarse[int(np.argmax(mu))], float(mu.max())
    for seed in seeds:
        res = minimize(negative, np.asarray(seed, float), jac=True, method="L-BFGS-B",
                       bounds=[(x0, x1), (y0, y1)], options={"maxiter": 50})
        if -res.fun > best_v:
            best_x, best_v = res.x, -float(res.fun)
    return np.asarray(best_x, dtype=float)


def least_known_point(gp: GaussianProcess, peer_plans, params: PlannerParams, grid: int = 25, near=None
                      ) -> tuple[np.ndarray, float]:
    """A little-known place the swarm is not already flying to, and the arena's largest σ.

    σ is conditioned on every peer's pending samples, as Σ is (Eq. knowledgeGain), on a ``grid`` ×
    ``grid`` lattice over the arena. Without ``near`` the node where σ is largest; with it the node
    nearest ``near`` among those at least FAR_EXPLORATION of the largest σ (the nearest frontier:
    the largest σ usually sits in a corner, and crossing the arena to it leaves everything unknown
    on the way for later)."""
    (x0, x1), (y0, y1) = params.arena
    gx, gy = np.meshgrid(np.linspace(x0, x1, grid), np.linspace(y0, y1, grid))
    nodes = np.column_stack([gx.ravel(), gy.ravel()])
    diagonal = math.hypot(x1 - x0, y1 - y0)
    everywhere, _, _ = conditioned_model(gp, peer_plans, nodes.mean(0), diagonal, params.speed, params.sensor_rate,
                                         params.pending_merge)
    std = everywhere.std(nodes)
    largest = float(std.max())
    if near is None:
        return nodes[int(np.argmax(std))], largest
    unknown = np.flatnonzero(std >= FAR_EXPLORATION * largest)
    nearest = unknown[int(np.argmin(np.linalg.norm(nodes[unknown] - np.asarray(near, float), axis=1)))]
    return nodes[nearest], largest


# González et al. 2016 (batch BO by local penalization): if the estimate is ~0 (a flat model) use 10.
LIPSCHITZ_FLAT_MODEL = 10.0


def estimate_lipschitz(gp: GaussianProcess, arena, grid: int = 40) -> float:
    """L = max ‖∇μ(x)‖ over the arena (González et al. 2016, the estimate for Eq. localPenalizer).

    The maximum of ‖∇μ‖ on a ``grid`` × ``grid`` lattice, refined by one bounded L-BFGS-B solve from
    the best node (finite-difference gradient: ‖∇μ‖ is two-dimensional and cheap)."""
    (x0, x1), (y0, y1) = arena
    gx, gy = np.meshgrid(np.linspace(x0, x1, grid), np.linspace(y0, y1, grid))
    nodes = np.column_stack([gx.ravel(), gy.ravel()])
    norms = np.linalg.norm(gp.mean_and_gradient(nodes)[1], axis=1)
    best = int(np.argmax(norms))

    def negative(x):
        return -float(np.linalg.norm(gp.mean_and_gradient(x.reshape(1, 2))[1][0]))

    result = minimize(negative, nodes[best], method="L-BFGS-B", bounds=[(x0, x1), (y0, y1)],
                      options={"maxiter": 30})
    value = max(float(norms[best]), -float(result.fun))
    return value if value > 1e-7 else LIPSCHITZ_FLAT_MODEL


class Acquisition:
    """A(x) = (αΩ + (1−α)βΣ)Γ for one decision, vectorized, with gradients (Eq. mainObjectiveFunc)."""

    def __init__(self, position, x_star, sigma_field, alpha: float, params: PlannerParams,
                 peer_waypoints: np.ndarray, peer_mean: np.ndarray, peer_std: np.ndarray,
                 lipschitz: float | None = None):
        self.position = np.asarray(position, dtype=float)
        self.x_star = np.asarray(x_star, dtype=float)
        self.sigma_field = sigma_field
        self.alpha = alpha
        self.params = params
        self.lipschitz = float(params.lipschitz) if lipschitz is None else float(lipschitz)
        self.penalize = params.variant != "no-penalty"
        self.peer_waypoints, self.peer_mean, self.peer_std = peer_waypoints, peer_mean, peer_std

    def with_alpha(self, alpha: float) -> "Acquisition":
        """The same terms weighted by another α (the robust optimizer's explorative decision: 0)."""
        return Acquisition(self.position, self.x_star, self.sigma_field, alpha, self.params, self.peer_waypoints,
                           self.peer_mean, self.peer_std, self.lipschitz)

    def terms(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = self.params
        omega = acq.source_seeking(x, self.x_star)
        sigma = acq.knowledge_gain(x, self.position, self.sigma_field, p.speed, p.sensor_rate)
        if self.penalize:
            gamma = acq.local_penalty(x, self.peer_waypoints, self.peer_mean, self.peer_std, self.lipschitz,
                                      p.max_signal)
        else:
            gamma = np.ones(len(omega))
        return omega, sigma, gamma

    def __call__(self, x: np.ndarray, grad: bool = False):
        p, a = self.params, self.alpha
        if not grad:
            return acq.combine(a, p.beta, *self.terms(x))
        omega, d_omega = acq.source_seeking(x, self.x_star, grad=True)
        sigma, d_sigma = acq.knowledge_gain(x, self.position, self.sigma_field, p.speed, p.sensor_rate, grad=True)
        if self.penalize:
            gamma, d_gamma = acq.local_penalty(x, self.peer_waypoints, self.peer_mean, self.peer_std,
                                               self.lipschitz, p.max_signal, grad=True)
        else:
            gamma, d_gamma = np.ones(len(omega)), np.zeros_like(d_omega)
        inner = a * omega + (1.0 - a) * p.beta * sigma
        d_inner = a * d_omega + (1.0 - a) * p.beta * d_sigma
        return inner * gamma, d_inner * gamma[:, None] + inner[:, None] * d_gamma


ESCAPE_OPTIMIZER = "algorithm1-escape"
ROBUST_OPTIMIZER = "robust"
# The robust optimizer's exploring decisions (docs/algorithm.md, "robust"; chosen on the world suite):
FAR_EXPLORATION = 0.5  # Σ in reach below this fraction of the arena's largest σ: fly toward that point instead
PREDICTED_GAIN = 0.05  # of the samples' range: μ(x̄*) above the best sample by more is a prediction worth flying to
KNOWN_PEAK = 0.25  # of PREDICTED_GAIN's margin: σ(x̄*) below it, x̄* is known as well as a sample
# The robust optimizer's peak leg (docs/algorithm.md, "robust"; chosen on Case 2's 40 seeds, measured on the suite):
PEAK_IN_REACH = 1.5  # legs (V·T): x̄* at most this far is flown at (a leg ends on it, or half a leg short)
SURE_GAIN = 3.0  # posterior σ(x̄*): the predicted gain must exceed this many (and PREDICTED_GAIN's margin)
PEAK_VARIANTS = ("bayes-swarm", "no-penalty")  # the variants whose α weighs exploitation and whose legs may end short


def model_predicts_better(gp: GaussianProcess, x_star, y: np.ndarray, best_observed, params: PlannerParams) -> bool:
    """In a trap: is x̄* worth a leg? The model predicts it PREDICTED_GAIN of the samples' range above
    the best sample; or above it at all, at least a leg's reach from that sample (another peak the
    swarm has seen the flank of, not the top of the one it stands on: a leg there either finds the
    source or a better sample, which ends the trap) — unless the model knows x̄* as well as a sample
    (σ(x̄*) below KNOWN_PEAK of that 5 % margin) and still cannot tell it from the best sample (the
    gain below σ(x̄*)): a leg there would only confirm a tie. Those ties, equal peaks known to a few
    1e-4 of the range, drew the drone case's three robots (seed 2) from one peak to the next across
    the arena and back until T_max."""
    point = np.asarray(x_star, float).reshape(1, 2)
    mean, std = gp.predict(point, return_std=True)
    gain, sigma = float(mean[0]) - float(y.max()), float(std[0])
    margin = PREDICTED_GAIN * float(y.max() - y.min())
    if gain > margin:
        return True
    far = math.dist(tuple(point[0]), tuple(np.asarray(best_observed, float))) >= params.reach
    a_known_tie = sigma < KNOWN_PEAK * margin and gain < sigma
    return gain > 0 and far and not a_known_tie


def peak_in_reach(gp: GaussianProcess, x_star, y: np.ndarray, position, params: PlannerParams) -> bool:
    """Is x̄* a sure improvement close by? It lies at most PEAK_IN_REACH legs from the robot (and at
    least a sample spacing), and the model predicts it above the best sample by PREDICTED_GAIN of the
    samples' range and by SURE_GAIN posterior σ(x̄*). Line 8 does not always fly there: Ω (Eq.
    sourceSeeking) is weighted by α, which is small until late in the mission (0.18 at t = 180 s of
    Case 2's 1000), so Σ along a leg to an unsampled corner can outweigh it. Traced in Case 2 (seed 3,
    t = 180 s): a robot 4.1 m from x̄* (μ 1.39 against a best sample of 1.14, σ 0.010) flew to the
    arena's corner, and the source was found one leg later by another robot (τ 0.454, not 0.41)."""
    if params.variant not in PEAK_VARIANTS or y.size == 0:
        return False
    point = np.asarray(x_star, float).reshape(1, 2)
    distance = math.dist(tuple(point[0]), position)
    if not params.sample_spacing <= distance <= PEAK_IN_REACH * params.reach:
        return False
    mean, std = gp.predict(point, return_std=True)
    gain = float(mean[0]) - float(y.max())
    return gain > PREDICTED_GAIN * float(y.max() - y.min()) and gain > SURE_GAIN * float(std[0])


def _leg_at(x_star, position, objective: "Acquisition", params: PlannerParams) -> "_Explored":
    """A full leg straight at x̄* (the maximizer of Ω in reach, Eq. sourceSeeking; shorter if x̄* is nearer)."""
    toward = project_into_disk(np.asarray(x_star, float), np.asarray(position, float), params.reach, params.arena)[0]
    exploit = objective.with_alpha(1.0)
    return _Explored(toward, float(exploit(toward.reshape(1, 2))[0]), 1, False, exploit)


def stalled(waypoint, position, params: PlannerParams) -> bool:
    """The literal solve's stall: a waypoint closer to the robot than one sample spacing (V / sensor
    rate), a leg that gathers at most one new sample (docs/algorithm.md, "The optimizer")."""
    return math.dist((float(waypoint[0]), float(waypoint[1])), position) < params.sample_spacing


def _line8_solve(objective, position, best_observed, params: PlannerParams) -> Maximum:
    """Algorithm 1 line 8 as written: one gradient-based solve started at x̂₀ (docs/algorithm.md, "The optimizer")."""
    if params.variant == "sync":
        return local_max_on_circle(objective, position, params.reach, params.arena, toward=best_observed)
    return local_max_in_disk(objective, position, params.reach, params.arena, start=best_observed)


def _global_search(objective, position, x_star, best_observed, params: PlannerParams, rng) -> Maximum:
    """The enhancement "global": a candidate scan, then local refinements from the best few."""
    if params.variant == "sync":
        return maximize_on_circle(objective, position, params.reach, params.arena,
                                  candidates=params.optimizer_candidates, starts=params.optimizer_starts, rng=rng)
    # Seeds: the reachable point closest to x̄*, and to the best observation (Algorithm 1's x̂₀).
    return maximize_in_disk(objective, position, params.reach, params.arena, candidates=params.optimizer_candidates,
                            starts=params.optimizer_starts, seeds=np.vstack([x_star, best_observed]), rng=rng)


@dataclass(frozen=True)
class _Explored(Maximum):
    """The explorative decision's maximum, with the objective it maximized (α = 0)."""

    objective: "Acquisition" = None


def _robust_search(objective: "Acquisition", position, x_star, best_observed, params: PlannerParams, rng,
                   memory: SearchMemory, least_known: Callable[[], tuple[np.ndarray, float]],
                   predicts_better: Callable[[], bool] = lambda: False,
                   peak_near: Callable[[], bool] = lambda: False,
                   ) -> tuple[Maximum, str, bool, SearchMemory]:
    """The robust optimizer (planning/robust.py): line 8's solve unless the decision is in a trap or
    the model's peak is a sure improvement in reach (``peak_near()``, ``peak_in_reach``: then a full
    leg straight at x̄*, the search "peak", which is not a trap and leaves the memory as it is).
    In a trap: a full leg toward x̄* if the model predicts it better than every sample
    (``predicts_better()``, asked only in a trap); else, while a far exploration's goal is not
    reached, a full leg toward it; else the explorative decision — Eq. mainObjectiveFunc with α = 0
    (Bayes-Swarm-Explorative), maximized by the global search — unless what is in reach is known
    (its leg a stall, or its Σ below FAR_EXPLORATION of the arena's largest σ), then full legs
    toward ``least_known()`` (the nearest well-unknown place) as the new goal. Returns (maximum,
    search, explored, the memory after it)."""
    if not memory.exploring and peak_near():
        return _leg_at(x_star, position, objective, params), "peak", False, memory
    if not memory.exploring:
        literal = _line8_solve(objective, position, best_observed, params)
        waypoint = (float(literal.point[0]), float(literal.point[1]))
        if leaves_no_trap(waypoint, position, memory, params.sample_spacing):
            return literal, "algorithm1", False, memory
    if predicts_better() and math.dist(tuple(np.asarray(x_star, float)), position) >= params.sample_spacing:
        # the model's maximum is better than every sample and not visited: a full leg straight at it (the
        # maximizer of Ω in reach, Eq. sourceSeeking) — it ends the trap if the model is right
        return _leg_at(x_star, position, objective, params), "explore", True, memory.trapped(memory.goal)
    explorative = objective.with_alpha(0.0)
    here = np.asarray(position, float)
    if memory.goal is not None and math.dist(memory.goal, position) >= params.sample_spacing:
        # a far exploration keeps its goal until it gets there: re-choosing at every decision turned a
        # swarm back and forth between the arena's corners as each leg lowered σ near the one chosen
        point = project_into_disk(np.asarray(memory.goal, float), here, params.reach, params.arena)[0]
        value = float(explorative(point.reshape(1, 2))[0])
        arrives = math.dist(memory.goal, position) <= params.reach  # this leg ends there: the goal is done
        return (_Explored(point, value, 1, False, explorative), "explore", True,
                memory.trapped(None if arrives else memory.goal))
    found = _global_search(explorative, position, x_star, best_observed, params, rng)
    point, goal = found.point, None
    far, far_sigma = least_known()
    near_sigma = float(explorative.terms(point.reshape(1, 2))[1][0])
    if (math.dist((float(point[0]), float(point[1])), position) < params.sample_spacing
            or near_sigma < FAR_EXPLORATION * far_sigma):
        # what is in reach is known (Σ small beside the arena's largest σ, or ≈ 0 and the search returns
        # the robot's own spot): full legs toward the nearest well-unknown place instead, until there
        point = project_into_disk(far, here, params.reach, params.arena)[0]
        goal = (float(far[0]), float(far[1]))
    value = float(explorative(point.reshape(1, 2))[0])
    explored = _Explored(point, value, found.evaluations + 1, found.clipped, explorative)
    return explored, "explore", True, memory.trapped(goal)


@dataclass
class Decision:
    """Everything one decision built, for the planner's caller and the benchmark's checks."""

    plan: Plan
    acquisition: Acquisition
    model: GaussianProcess
    conditioned: object
    maximum: Maximum


def plan_next_waypoint(
    position: Point,
    X: np.ndarray,
    y: np.ndarray,
    peer_plans: Sequence[PeerPlan],
    params: PlannerParams,
    mission_time: float,
    rng: np.random.Generator,
    *,
    robot_index: int = 1,
    n_robots: int = 1,
    decision_index: int = 1,
    warm_start: GPHyper | None = None,
    clock: Callable[[], float] | None = None,
    memory: SearchMemory | None = None,
) -> Plan:
    """takeDecision of Algorithm 1: the next waypoint of robot ``robot_index`` (1-based).

    ``X``, ``y``: every observation the robot knows (its own and its peers'); ``peer_plans``:
    the latest leg each peer announced (never the robot's own: peers are identified by sysid, and
    ``robot_index`` is only the robot's place in the first-decision fan); ``decision_index`` k_r
    (0: takeFirstDecision); ``memory``: the previous Plan's ``memory`` (``planner.optimizer = "robust"``).
    """
    return decide(position, X, y, peer_plans, params, mission_time, rng, robot_index=robot_index,
                  n_robots=n_robots, decision_index=decision_index, warm_start=warm_start, clock=clock,
                  memory=memory).plan


def decide(position, X, y, peer_plans, params: PlannerParams, mission_time: float, rng: np.random.Generator, *,
           robot_index: int = 1, n_robots: int = 1, decision_index: int = 1, warm_start: GPHyper | None = None,
           clock: Callable[[], float] | None = None, memory: SearchMemory | None = None
           ) -> Decision | "_FirstDecision":
    watch = _Stopwatch(clock)
    X = np.asarray(X, dtype=float).reshape(-1, 2)
    y = np.asarray(y, dtype=float).ravel()
    finite = np.all(np.isfinite(X), axis=1) & np.isfinite(y)
    X, y = X[finite], y[finite]
    seen = X.shape[0]
    position = (float(position[0]), float(position[1]))
    robust = params.optimizer == ROBUST_OPTIMIZER
    if robust:
        memory = (SearchMemory() if memory is None or decision_index == 0 else memory).after(y)
    if decision_index == 0 or seen < 2:
        waypoint = first_decision(position, robot_index, n_robots, params)
        return _FirstDecision(Plan(waypoint, True, samples_seen=seen, optimizer=params.optimizer, hyper=warm_start,
                                   memory=memory.remember(position) if robust else None, timings_ms=watch.finish()))

    Xd, yd = downsample(X, y, params.n_max)
    gp = fit_model(Xd, yd, params, warm_start)
    watch.lap("fit")
    x_star = model_argmax(gp, params.arena, Xd[int(np.argmax(yd))], rng=rng)
    watch.lap("x_star")

    # peer_plans are the peers' (by sysid: the caller's peer table never holds our own); robot_index is
    # only the fan position, and a peer whose sysid equals it is still a peer
    peers = list(peer_plans)
    W = np.array([p.waypoint for p in peers], dtype=float).reshape(-1, 2)
    W = W[np.all(np.isfinite(W), axis=1)]
    if W.shape[0]:
        peer_mean, peer_std = gp.predict(W, return_std=True)  # data-only model (Eq. localPenalizer)
    else:
        peer_mean = peer_std = np.zeros(0)
    conditioned, pending_used, pending_known = conditioned_model(
        gp, peers, position, params.reach, params.speed, params.sensor_rate, params.pending_merge)
    watch.lap("pending")

    (ax0, ax1), (ay0, ay1) = params.arena
    box = ((max(ax0, position[0] - params.reach), min(ax1, position[0] + params.reach)),
           (max(ay0, position[1] - params.reach), min(ay1, position[1] + params.reach)))
    grid = sigma_grid_size(box, gp.hyper_.length_scale, params.sigma_grid)
    sigma_field = SigmaSpline(conditioned, box, grid)
    watch.lap("sigma_grid")

    alpha = 0.0 if params.variant == "explorative" else acq.exploitation_weight(mission_time, params.t_max)
    lipschitz = (estimate_lipschitz(gp, params.arena) if params.lipschitz == LIPSCHITZ_ESTIMATE
                 else float(params.lipschitz))
    objective = Acquisition(position, x_star, sigma_field, alpha, params, W, peer_mean, peer_std, lipschitz)
    best_observed = Xd[int(np.argmax(yd))]  # Algorithm 1 line 7: x̂₀
    if params.optimizer == "global":
        best, search = _global_search(objective, position, x_star, best_observed, params, rng), "global"
        escaped = False
    elif robust:
        best, search, escaped, memory = _robust_search(
            objective, position, x_star, best_observed, params, rng, memory,
            lambda: least_known_point(gp, peers, params, near=position),
            predicts_better=lambda: model_predicts_better(gp, x_star, yd, best_observed, params),
            peak_near=lambda: peak_in_reach(gp, x_star, yd, position, params))
        memory = memory.remember(position)
    else:
        best, search = _line8_solve(objective, position, best_observed, params), "algorithm1"
        escaped = params.optimizer == ESCAPE_OPTIMIZER and stalled(best.point, position, params)
        if escaped:  # the stall's signature: this one decision takes the global search instead
            best, search = _global_search(objective, position, x_star, best_observed, params, rng), "global"
    objective = best.objective if isinstance(best, _Explored) else objective
    watch.lap("optimize")

    omega, sigma, gamma = (float(v[0]) for v in objective.terms(best.point.reshape(1, 2)))
    plan = Plan(
        waypoint=(float(best.point[0]), float(best.point[1])),
        first_decision=False,
        x_star=(float(x_star[0]), float(x_star[1])),
        alpha=objective.alpha, omega=omega, sigma=sigma, gamma=gamma, acquisition=best.value,
        samples_seen=seen, samples_used=Xd.shape[0], pending_used=pending_used, pending_known=pending_known,
        clipped=best.clipped, lipschitz=lipschitz, optimizer=search, escaped=escaped, hyper=gp.hyper_,
        memory=memory if robust else None, timings_ms=watch.finish(),
    )
    return Decision(plan, objective, gp, conditioned, best)


@dataclass
class _FirstDecision:
    plan: Plan
