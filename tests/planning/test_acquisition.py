"""Properties of the acquisition terms (Eqs. alpha-adapt, sourceSeeking, knowledgeGain, localPenalizer)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_mission.planning import acquisition as acq
from swarm_mission.planning.gp import GaussianProcess, GPHyper, PendingConditioned
from swarm_mission.planning.pending import ExactSigma, merged_pending_samples, pending_samples
from swarm_mission.types import PeerPlan

coord = st.floats(-20, 20, allow_nan=False)
point = st.tuples(coord, coord)


def test_alpha_schedule_matches_the_paper():
    assert acq.exploitation_weight(100 / 3, 100) == pytest.approx(0.5)
    assert acq.exploitation_weight(70, 100) == pytest.approx(0.975, abs=0.01)  # "≈0.97 at 70%"
    assert acq.exploitation_weight(0, 100) < 0.04
    ts = np.linspace(0, 100, 50)
    assert np.all(np.diff([acq.exploitation_weight(t, 100) for t in ts]) > 0)
    # any mission time, even a nonsense one, gives a weight in [0, 1] (no overflow)
    assert acq.exploitation_weight(-1e9, 100) == 0.0 and acq.exploitation_weight(1e9, 100) == 1.0


def test_source_seeking_is_one_at_the_model_maximum_and_its_gradient_is_right():
    x_star = np.array([1.0, 2.0])
    assert acq.source_seeking(x_star[None], x_star)[0] == 1.0
    x = np.array([[0.3, -0.4]])
    _, g = acq.source_seeking(x, x_star, grad=True)
    eps = 1e-6
    num = [(acq.source_seeking(x + eps * e, x_star)[0] - acq.source_seeking(x - eps * e, x_star)[0]) / (2 * eps)
           for e in np.eye(2)]
    np.testing.assert_allclose(g[0], num, rtol=1e-6)


@settings(max_examples=60, deadline=None)
@given(x=point, peers=st.lists(st.tuples(point, st.floats(-1, 2), st.floats(1e-6, 2)), max_size=6),
       lipschitz=st.floats(0.1, 300), m=st.floats(0, 2))
def test_local_penalty_is_a_probability(x, peers, lipschitz, m):
    W = np.array([p[0] for p in peers]).reshape(-1, 2)
    mu = np.array([p[1] for p in peers])
    sd = np.array([p[2] for p in peers])
    gamma = acq.local_penalty(np.array([x]), W, mu, sd, lipschitz, m)
    assert 0.0 <= gamma[0] <= 1.0


@settings(max_examples=40, deadline=None)
@given(peers=st.lists(st.tuples(point, st.floats(-1, 1), st.floats(1e-3, 1)), min_size=1, max_size=5),
       lipschitz=st.floats(1, 200))
def test_local_penalty_tends_to_one_far_from_every_peer(peers, lipschitz):
    W = np.array([p[0] for p in peers])
    mu = np.array([p[1] for p in peers])
    sd = np.array([p[2] for p in peers])
    # far enough that L·d − M + μ exceeds 10σ for every peer
    far = np.array([[1e4, 1e4]])
    assert acq.local_penalty(far, W, mu, sd, lipschitz, 1.0)[0] == pytest.approx(1.0, abs=1e-12)


def test_local_penalty_gradient_matches_finite_differences():
    W = np.array([[0.0, 0.0], [1.0, 0.5]])
    mu, sd = np.array([0.6, 0.2]), np.array([0.1, 0.3])
    x = np.array([[0.02, 0.03]])
    _, g = acq.local_penalty(x, W, mu, sd, 20.0, 1.0, grad=True)
    eps = 1e-7
    num = [(acq.local_penalty(x + eps * e, W, mu, sd, 20.0, 1.0)[0]
            - acq.local_penalty(x - eps * e, W, mu, sd, 20.0, 1.0)[0]) / (2 * eps) for e in np.eye(2)]
    np.testing.assert_allclose(g[0], num, rtol=1e-5, atol=1e-9)


def test_quadrature_has_one_node_per_sample():
    # Case 2: V = 0.2 m/s, 1 Hz, a 4 m leg takes 20 s: 20 samples.
    assert acq.quadrature_count(np.array([4.0, 0.2, 0.21, 0.0]), 0.2, 1.0).tolist() == [20, 1, 2, 1]


def _model(seed=0, n=30):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 4, (n, 2))
    y = np.sin(X[:, 0]) + np.cos(X[:, 1])
    return GaussianProcess(optimize=False, hyper=GPHyper(1.0, 0.8, 1e-4, 0.0)).fit(X, y), rng


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), k1=st.integers(0, 15), k2=st.integers(1, 15))
def test_knowledge_gain_is_nonnegative_and_never_grows_with_more_pending_points(seed, k1, k2):
    gp, rng = _model(seed % 7)
    rng = np.random.default_rng(seed)
    P1 = rng.uniform(0, 4, (k1, 2))
    P2 = np.vstack([P1, rng.uniform(0, 4, (k2, 2))])
    position = rng.uniform(0, 4, 2)
    x = position + rng.uniform(-1, 1, (20, 2))
    s1 = acq.knowledge_gain(x, position, ExactSigma(PendingConditioned(gp, P1)), 0.1, 1.0)
    s2 = acq.knowledge_gain(x, position, ExactSigma(PendingConditioned(gp, P2)), 0.1, 1.0)
    assert np.all(s1 >= 0) and np.all(s2 >= 0)
    assert np.all(s2 <= s1 + 1e-9)


def test_knowledge_gain_gradient_with_a_smooth_sigma():
    centre = np.array([1.0, 1.0])

    def sigma(p, grad=False):
        d = p - centre
        v = np.exp(-(d * d).sum(1))
        return (v, -2 * d * v[:, None]) if grad else v

    position = np.array([0.0, 0.0])
    x = np.array([[0.35, 0.22]])  # 0.414 m at 0.1 m/s, 1 Hz: 5 nodes, away from a count change
    v, g = acq.knowledge_gain(x, position, sigma, 0.1, 1.0, grad=True)
    eps = 1e-7
    num = [(acq.knowledge_gain(x + eps * e, position, sigma, 0.1, 1.0)[0]
            - acq.knowledge_gain(x - eps * e, position, sigma, 0.1, 1.0)[0]) / (2 * eps) for e in np.eye(2)]
    np.testing.assert_allclose(g[0], num, rtol=1e-5)
    # Σ is the mean of σ over the samples: nodes at u = 1/5 .. 5/5 of the leg.
    u = np.arange(1, 6)[:, None] / 5
    assert v[0] == pytest.approx(sigma(u * x[0]).mean())


def test_pending_samples_follow_each_peer_leg():
    plans = [PeerPlan(2, (0.0, 0.0), (4.0, 0.0)), PeerPlan(3, (1.0, 1.0), (1.0, 1.1))]
    P = pending_samples(plans, 0.2, 1.0)
    assert P.shape == (21, 2)
    np.testing.assert_allclose(P[:20, 0], np.arange(1, 21) * 0.2)
    np.testing.assert_allclose(P[20], [1.0, 1.1])


def test_merged_pending_samples_keep_sigma_close_to_exact():
    gp, rng = _model(3, n=40)
    plans = [PeerPlan(i, tuple(rng.uniform(0, 4, 2)), tuple(rng.uniform(0, 4, 2))) for i in range(2, 12)]
    P = pending_samples(plans, 0.05, 1.0)
    merged, counts = merged_pending_samples(plans, 0.05, 1.0, gp.hyper_.length_scale / 8)
    assert counts.sum() == len(P) and len(merged) <= 0.55 * len(P)
    Q = rng.uniform(0, 4, (300, 2))
    exact = PendingConditioned(gp, P).std(Q)
    approx = PendingConditioned(gp, merged, counts).std(Q)
    assert np.median(np.abs(approx - exact) / exact) < 0.02
    # merging with spacing 0 is exact
    same, ones = merged_pending_samples(plans, 0.05, 1.0, 0.0)
    np.testing.assert_allclose(PendingConditioned(gp, same, ones).std(Q), exact, rtol=1e-9)
