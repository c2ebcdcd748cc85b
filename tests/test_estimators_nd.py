"""The estimators for a diagonal Gaussian in D = 3 against closed forms, and D = 1 as before.

f(a) = 1/2 a^T A a + b^T a + c with a NON-SEPARABLE symmetric A (off-diagonal entries), so a
coordinate's estimate depends on the other coordinates' noise. a = mu + x, x = s * e,
e ~ N(0, I) (s = sigma). Exact gradients: d/dmu E f = g := A mu + b, d/dsigma_i E f = A_ii s_i.

Variances, per coordinate i (P_i = sum_j A_ij^2 s_j^2, S_i = P_i - A_ii^2 s_i^2, W Rayleigh:
E W = sqrt(pi/2), E W^2 = 2, E W^4 = 8; M double-sided Maxwell: E M^2 = 3, E M^4 = 15, odd
moments 0; U ~ U(0, 1): E (1-U)^2 = 1/3, E (1-U^2)^2 = 8/15):
- pathwise mean: g_i + (A x)_i, Var = P_i. Std: (g_i + (A x)_i) e_i,
  Var = g_i^2 + 2 A_ii^2 s_i^2 + S_i.
- mvd mean: the +- branches differ in coordinate i only, f(a^{i+}) - f(a^{i-}) =
  2 s_i W (g_i + R_i), R_i = sum_{j != i} A_ij x_j, times c_i = 1/(sqrt(2 pi) s_i):
  Var = (4/pi)(g_i^2 + S_i) - g_i^2. Uncoupled (W, W' independent): the estimate is
  [(W + W')(g_i + R_i) + A_ii s_i (W^2 - W'^2)/2] / sqrt(2 pi),
  Var = [(4 + pi)(g_i^2 + S_i) + 2 A_ii^2 s_i^2] / (2 pi) - g_i^2.
- mvd std: (M - N)(g_i + R_i) + A_ii s_i (M^2 - N^2)/2. Coupled N = U M:
  Var = g_i^2 + S_i + A_ii^2 s_i^2; uncoupled: Var = 4 (g_i^2 + S_i) + 2 A_ii^2 s_i^2.
- sf: h = f(a) - baseline as a function of e, h_i = dh/de_i = s_i (g + A x)_i, h_ii = s_i^2 A_ii.
  Gaussian integration by parts, E[e_i G] = E[d_i G] and E[(e_i^2 - 1) G] = E[d_ii G], gives
  E[h^2 e_i^2] = E h^2 + 2 E h_i^2 + 2 h_ii E h and
  E[h^2 (e_i^2 - 1)^2] = 6 h_ii^2 + 8 E h_i^2 + 8 h_ii E h + 2 E h^2, with
  E h = f(mu) - baseline + tr(S A S)/2, Var h = |s g|^2 + tr((S A S)^2)/2, E h_i^2 = s_i^2
  (g_i^2 + P_i). The mean's estimate is h e_i / s_i, the std's h (e_i^2 - 1) / s_i.
Checks: the z-bound style of test_estimators.py / test_std_estimators.py.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmvd import ESTIMATORS, gaussian_mean_grad, gaussian_std_grad
from jaxmvd import estimators as est
from tests.test_estimators import assert_unbiased
from tests.test_std_estimators import check_variance

N = 200_000
A = np.array([[2.0, 0.8, -0.5], [0.8, -1.0, 0.3], [-0.5, 0.3, 1.5]])
B = np.array([0.5, -1.0, 0.2])
C = 2.0
MU = np.array([0.3, -0.7, 1.1])
SIGMA = np.array([0.5, 1.2, 0.3])
BASELINE = 1.5


def f(a):
    return 0.5 * a @ jnp.asarray(A, jnp.float32) @ a + jnp.asarray(B, jnp.float32) @ a + C


def closed_forms(kind, which):
    """(truth, variance) per coordinate, float64, for `which` in ("mean", "std")."""
    s, g = SIGMA, A @ MU + B
    diag = np.diag(A)
    p = (A**2) @ s**2
    rest = p - diag**2 * s**2
    if which == "mean":
        truth = g
        var = {"pathwise": p,
               "mvd": 4 / math.pi * (g**2 + rest) - g**2,
               "mvd-uncoupled": ((4 + math.pi) * (g**2 + rest) + 2 * diag**2 * s**2)
               / (2 * math.pi) - g**2}
    else:
        truth = diag * s
        var = {"pathwise": g**2 + 2 * diag**2 * s**2 + rest,
               "mvd": g**2 + rest + diag**2 * s**2,
               "mvd-uncoupled": 4 * (g**2 + rest) + 2 * diag**2 * s**2}
    if kind in ("sf", "sf-nobaseline"):
        f_mu = 0.5 * MU @ A @ MU + B @ MU + C
        bsa = np.diag(s) @ A @ np.diag(s)
        e_h = f_mu - (BASELINE if kind == "sf" else 0.0) + 0.5 * np.trace(bsa)
        e_h2 = np.sum((s * g) ** 2) + 0.5 * np.trace(bsa @ bsa) + e_h**2
        e_hi2 = s**2 * (g**2 + p)
        h_ii = s**2 * diag
        if which == "mean":
            second = (e_h2 + 2 * e_hi2 + 2 * h_ii * e_h) / s**2
        else:
            second = (6 * h_ii**2 + 8 * e_hi2 + 8 * h_ii * e_h + 2 * e_h2) / s**2
        return truth, second - truth**2
    return truth, var[kind]


_RUNS: dict = {}


def draws(kind, which, seed):
    """N independent estimates, (N, 3) float64."""
    grad = gaussian_mean_grad if which == "mean" else gaussian_std_grad
    if (kind, which) not in _RUNS:
        _RUNS[kind, which] = jax.jit(jax.vmap(
            lambda k, m, s: grad(kind, f, m, s, k, baseline=BASELINE), in_axes=(0, None, None)))
    keys = jax.random.split(jax.random.key(seed), N)
    out = np.asarray(_RUNS[kind, which](keys, jnp.float32(MU), jnp.float32(SIGMA)), np.float64)
    assert out.shape == (N, 3) and np.all(np.isfinite(out))
    return out


@pytest.mark.parametrize("which", ["mean", "std"])
@pytest.mark.parametrize("kind", ESTIMATORS)
def test_every_kind_and_coordinate_against_closed_forms_in_3d(kind, which):
    truth, variance = closed_forms(kind, which)
    x = draws(kind, which, seed=100 + 2 * ESTIMATORS.index(kind) + (which == "std"))
    for i in range(3):
        what = f"{kind} {which} coordinate {i}"
        assert_unbiased(x[:, i], truth[i], what, variance=variance[i])
        check_variance(x[:, i], variance[i], what)


def test_the_3d_checks_reject_an_estimator_that_ignores_the_other_coordinates():
    """MVD whose branches reset the other coordinates to mu (not the sampled a) is unbiased for a
    quadratic but has a smaller variance (no R_i): the variance check must catch it."""
    def wrong(key):
        w = est.weibull_noise(key, True, (3,))
        mu, s = jnp.float32(MU), jnp.float32(SIGMA)
        q = jax.vmap(f)(est.mvd_actions(mu, s, w, a=mu))
        return est.measure_valued(q[:3], q[3:], s)
    x = np.asarray(jax.jit(jax.vmap(wrong))(jax.random.split(jax.random.key(7), N)), np.float64)
    truth, variance = closed_forms("mvd", "mean")
    with pytest.raises(AssertionError):
        for i in range(3):
            check_variance(x[:, i], variance[i], "wrong")


def test_mvd_branches_replace_one_coordinate_each():
    """2D branch actions for the mean (and 2D for the std): branch (i, +) is a with a_i =
    mu_i + sigma_i W_i, branch (i, -) a with a_i = mu_i - sigma_i W'_i; the rest is a's."""
    mu, sigma = jnp.float32(MU), jnp.float32(SIGMA)
    a = jnp.float32([0.9, -0.1, 1.3])
    w = jnp.float32([[1.0, 2.0, 3.0], [0.5, 0.25, 0.125]])
    got = np.asarray(est.mvd_actions(mu, sigma, w, a))
    assert got.shape == (6, 3)
    for i in range(3):
        plus, minus = np.asarray(a).copy(), np.asarray(a).copy()
        plus[i] = MU[i] + SIGMA[i] * w[0, i]
        minus[i] = MU[i] - SIGMA[i] * w[1, i]
        np.testing.assert_allclose(got[i], plus, rtol=1e-6)
        np.testing.assert_allclose(got[3 + i], minus, rtol=1e-6)
    mn = jnp.float32([[1.0, 2.0, 3.0], [0.5, 0.25, 0.125]])
    got = np.asarray(est.std_mvd_actions(mu, sigma, mn, a))
    assert got.shape == (6, 3)
    np.testing.assert_allclose(got[4], [0.9, MU[1] + SIGMA[1] * 0.25, 1.3], rtol=1e-6)


def test_mvd_costs_2d_evaluations():
    calls = []

    def counting(a):
        calls.append(a.shape)
        return jnp.sum(a**2)
    gaussian_mean_grad("mvd", counting, jnp.zeros(4), jnp.ones(4), jax.random.key(0))
    assert calls == [(4,)]  # traced once under vmap ...
    branches = est.get("mvd").mean.branches(jnp.zeros(4), jnp.ones(4), jnp.zeros(4),
                                           est.weibull_noise(jax.random.key(0), True, (4,)))
    assert branches.shape == (8, 4)  # ... over 2D = 8 branch actions


@pytest.mark.parametrize("kind", ESTIMATORS)
@pytest.mark.parametrize("which", ["mean", "std"])
def test_one_coordinate_vector_equals_the_scalar(kind, which):
    """mu, sigma of shape (1,) give the scalar (D = 1) estimate, key by key."""
    grad = gaussian_mean_grad if which == "mean" else gaussian_std_grad
    g = lambda a: jnp.sin(a) + 0.3 * a**2  # noqa: E731
    keys = jax.random.split(jax.random.key(3), 64)
    scalar = jax.vmap(lambda k: grad(kind, g, 0.4, 0.7, k, baseline=0.2))(keys)
    vector = jax.vmap(lambda k: grad(kind, lambda a: g(a[0]), jnp.float32([0.4]),
                                     jnp.float32([0.7]), k, baseline=0.2))(keys)
    assert scalar.shape == (64,) and vector.shape == (64, 1)
    np.testing.assert_allclose(np.asarray(vector[:, 0]), np.asarray(scalar), rtol=1e-6, atol=1e-7)


def test_scalar_estimates_are_the_papers_formulas_on_the_same_draws():
    """D = 1 draws exactly what the one-dimensional code drew (bit for bit): sf / pathwise
    a = mu + sigma normal(key); mvd W from weibull_min(key, shape (1,)) (uncoupled (2,));
    the std's mvd (M, N) from split(key)."""
    mu, sigma, b = 0.4, 0.7, 0.2
    for i in range(4):
        key = jax.random.key(50 + i)
        a = mu + sigma * jax.random.normal(key, ())
        assert gaussian_mean_grad("sf", jnp.cos, mu, sigma, key, b) == \
            (jnp.cos(a) - b) * (a - mu) / sigma**2
        assert gaussian_mean_grad("pathwise", jnp.cos, mu, sigma, key) == -jnp.sin(a)
        w = jax.random.weibull_min(key, scale=math.sqrt(2.0), concentration=2.0, shape=(1,))[0]
        expect = (jnp.cos(mu + sigma * w) - jnp.cos(mu - sigma * w)) / (math.sqrt(2 * math.pi)
                                                                         * sigma)
        np.testing.assert_allclose(float(gaussian_mean_grad("mvd", jnp.cos, mu, sigma, key)),
                                   float(expect), rtol=1e-6)
        k_m, k_n = jax.random.split(key)
        m = jax.random.double_sided_maxwell(k_m, 0.0, 1.0, ())
        n = m * jax.random.uniform(k_n, ())
        expect = (jnp.cos(mu + sigma * m) - jnp.cos(mu + sigma * n)) / sigma
        np.testing.assert_allclose(float(gaussian_std_grad("mvd", jnp.cos, mu, sigma, key)),
                                   float(expect), rtol=1e-5, atol=1e-6)


def test_every_registered_estimator_is_complete():
    for name, e in est.REGISTRY.items():
        assert e.name == name
        assert callable(e.mean.signal) and callable(e.std.signal)
        assert (e.mean.branches is None) == (e.mean.noise is None)
