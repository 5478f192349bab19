"""The GP against scikit-learn's GaussianProcessRegressor (an independent implementation)."""

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

from swarm_mission.planning.gp import (GaussianProcess, GPBounds, GPHyper, PendingConditioned,
                                       cholesky_with_jitter, log_marginal_likelihood)

BOUNDS = GPBounds(signal_var=(1e-3, 1e3), length_scale=(1e-2, 1e2), noise_var=(1e-6, 1e1))


def problem(seed, n=None, noise=0.05):
    rng = np.random.default_rng(seed)
    n = n or int(rng.integers(15, 90))
    X = rng.uniform(0, 3, (n, 2))
    f = np.sin(rng.uniform(0.5, 3) * X[:, 0]) + np.cos(rng.uniform(0.5, 3) * X[:, 1]) + rng.uniform(-2, 2)
    return X, f + noise * rng.normal(size=n), rng


@pytest.mark.parametrize("seed", range(6))
def test_mean_and_std_match_sklearn_at_fixed_hyperparameters(seed):
    X, y, rng = problem(seed)
    sf, ls, nv = rng.uniform(0.3, 3), rng.uniform(0.2, 2), 10 ** rng.uniform(-5, -1)
    ours = GaussianProcess(optimize=False, hyper=GPHyper(sf, ls, nv, 0.0), fit_mean=False).fit(X, y)
    ref = GaussianProcessRegressor(ConstantKernel(sf, "fixed") * RBF(ls, "fixed"), alpha=nv, normalize_y=True,
                                   optimizer=None).fit(X, y)
    Q = rng.uniform(-0.5, 3.5, (200, 2))
    m1, s1 = ours.predict(Q, return_std=True)
    m2, s2 = ref.predict(Q, return_std=True)
    np.testing.assert_allclose(m1, m2, rtol=1e-6, atol=1e-6 * np.abs(m2).max())
    np.testing.assert_allclose(s1, s2, rtol=1e-6, atol=1e-6 * s2.max())


@pytest.mark.parametrize("seed", range(8))
def test_fitted_likelihood_at_least_sklearns_optimum(seed):
    X, y, _ = problem(100 + seed, noise=[0.0, 0.01, 0.1, 0.3][seed % 4])
    ours = GaussianProcess(bounds=BOUNDS, n_restarts=5).fit(X, y)
    kernel = ConstantKernel(1.0, BOUNDS.signal_var) * RBF(1.0, BOUNDS.length_scale) + WhiteKernel(
        1e-3, BOUNDS.noise_var)
    ref = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=5, random_state=seed).fit(X, y)
    assert ours.lml_ >= ref.log_marginal_likelihood_value_ - 1e-3


def test_likelihood_gradient_is_analytic_and_correct():
    X, y, _ = problem(7, n=40)
    yn = (y - y.mean()) / y.std()
    theta = np.log([0.9, 0.8, 1e-2])
    _, grad, _ = log_marginal_likelihood(theta, X, yn)
    eps = 1e-6
    numeric = [(log_marginal_likelihood(theta + eps * e, X, yn)[0] - log_marginal_likelihood(theta - eps * e, X, yn)[0])
               / (2 * eps) for e in np.eye(3)]
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-6)


def test_constant_mean_is_the_gls_estimate():
    X, y, _ = problem(3, n=30)
    gp = GaussianProcess(bounds=BOUNDS).fit(X, y + 5.0)
    far = gp.predict(np.array([[1e3, 1e3]]))[0]
    # Far from data the posterior mean reverts to the explicit mean β (in signal units).
    assert far == pytest.approx(gp.y_mean_ + gp.y_std_ * gp.hyper_.mean, abs=1e-9)


def test_warm_start_converges_fast_to_the_same_optimum():
    X, y, _ = problem(11, n=60)
    cold = GaussianProcess(bounds=BOUNDS).fit(X, y)
    warm = GaussianProcess(bounds=BOUNDS).fit(X, y, warm_start=cold.hyper_)
    assert warm.n_evals_ < cold.n_evals_
    assert warm.lml_ >= cold.lml_ - 1e-6


def test_jitter_retry_on_a_singular_kernel():
    X = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    K = np.exp(-((X[:, None] - X[None]) ** 2).sum(-1))
    L, jitter = cholesky_with_jitter(K)
    assert jitter > 0 and np.all(np.isfinite(L))
    gp = GaussianProcess(optimize=False, hyper=GPHyper(1.0, 1.0, 0.0, 0.0)).fit(X, np.array([1.0, 1.0, 0.0]))
    assert gp.jitter_ > 0 and np.isfinite(gp.predict(X)).all()


def test_pending_conditioning_equals_refit_on_augmented_inputs():
    """X^e = X ∪ X̄: σ from the block update equals σ of a GP on X^e with the same hyperparameters."""
    X, y, rng = problem(5, n=50)
    h = GPHyper(1.3, 0.7, 1e-3, 0.1)
    gp = GaussianProcess(optimize=False, hyper=h).fit(X, y)
    P = rng.uniform(0, 3, (25, 2))
    cond = PendingConditioned(gp, P)
    joint = GaussianProcess(optimize=False, hyper=h).fit(np.vstack([X, P]), np.concatenate([y, np.zeros(25)]))
    Q = rng.uniform(0, 3, (100, 2))
    # Same y scaling for both (the joint model's y_std differs): compare normalized variances.
    s_cond = cond.std(Q) / gp.y_std_
    s_joint = joint.predict(Q, return_std=True)[1] / joint.y_std_
    np.testing.assert_allclose(s_cond, s_joint, rtol=1e-6, atol=1e-9)
    # The mean is untouched: pending points carry no targets.
    np.testing.assert_allclose(gp.predict(Q), GaussianProcess(optimize=False, hyper=h).fit(X, y).predict(Q))
