"""The Gaussian policy-mean gradient estimators against closed-form truths.

Independent truths used here (X ~ N(mu, sigma^2)):
  E[X] = mu                       -> d/dmu = 1
  E[X^2] = mu^2 + sigma^2         -> d/dmu = 2 mu
  E[cos X] = cos(mu) e^{-sigma^2/2} -> d/dmu = -sin(mu) e^{-sigma^2/2}
  W ~ Weibull(2, sqrt(2)) = Rayleigh(1): E[W] = sqrt(pi/2), E[W^2] = 2, Var W = 2 - pi/2.
Every estimator is a one-sample unbiased estimate, so the mean of N independent samples must be
within a few standard errors (sample std / sqrt N) of the truth.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmvd import ESTIMATORS, gaussian_mean_grad
from jaxmvd import estimators as est

N = 200_000
Z = 4.5  # standard errors allowed: with ~100 checks at fixed keys, a false failure is ~1e-3 overall

FUNCS = {
    "linear": (lambda a: a, lambda mu, s: 1.0),
    "square": (lambda a: a**2, lambda mu, s: 2.0 * mu),
    "cos": (jnp.cos, lambda mu, s: -math.sin(mu) * math.exp(-s**2 / 2)),
}
POINTS = [(0.0, 1.0), (0.7, 0.3), (-1.3, 2.0), (2.5, 0.1)]


def draws(kind, f, mu, sigma, seed=0, n=N, baseline=0.0):
    """n independent one-sample estimates, float64 on the host."""
    keys = jax.random.split(jax.random.key(seed), n)

    @jax.jit
    def run(keys, mu, sigma, baseline):
        return jax.vmap(lambda k: gaussian_mean_grad(kind, f, mu, sigma, k, baseline=baseline))(keys)

    out = np.asarray(run(keys, jnp.float32(mu), jnp.float32(sigma), jnp.float32(baseline)), np.float64)
    assert out.shape == (n,)
    assert np.all(np.isfinite(out))
    return out


def assert_unbiased(x, truth, what, variance=None):
    """|mean - truth| <= Z se; se from the known variance where one is given, else the sample's."""
    mean = x.mean()
    se = math.sqrt((x.var(ddof=1) if variance is None else variance) / len(x))
    # A float32 floor: the estimate of an exactly-known constant (se = 0) still rounds.
    tol = Z * se + 1e-5 * (1.0 + abs(truth))
    assert abs(mean - truth) <= tol, f"{what}: mean {mean:.6g} vs exact {truth:.6g} (se {se:.3g})"


@pytest.mark.parametrize("kind", ESTIMATORS)
@pytest.mark.parametrize("fname", list(FUNCS))
@pytest.mark.parametrize("mu,sigma", POINTS)
def test_unbiased_against_closed_form(kind, fname, mu, sigma):
    f, grad = FUNCS[fname]
    x = draws(kind, f, mu, sigma, seed=10 * ESTIMATORS.index(kind) + list(FUNCS).index(fname))
    assert_unbiased(x, grad(mu, sigma), f"{kind} on {fname} at mu={mu}, sigma={sigma}")


@pytest.mark.parametrize("baseline", [-3.0, 5.0, 100.0])
@pytest.mark.parametrize("mu,sigma", [(0.7, 0.3), (-1.3, 2.0)])
def test_sf_with_baseline_unbiased(baseline, mu, sigma):
    f, grad = FUNCS["cos"]
    x = draws("sf", f, mu, sigma, seed=7, baseline=baseline)
    assert_unbiased(x, grad(mu, sigma), f"sf with baseline {baseline}")


def _sampled_action(mu, sigma, key):
    """The action a the SF estimator draws for `key`: with f = 1, sf-nobaseline is (a - mu)/sigma^2."""
    return mu + sigma**2 * float(gaussian_mean_grad("sf-nobaseline", lambda a: 0.0 * a + 1.0,
                                                    mu, sigma, key))


def test_sf_baseline_algebra():
    """sf(b) = (f(a) - b)(a - mu)/sigma^2 and sf-nobaseline ignores b, for the same key's a."""
    f = jnp.cos
    mu, sigma, b = 0.4, 0.6, 2.5
    for i in range(5):
        key = jax.random.key(i)
        a = _sampled_action(mu, sigma, key)
        with_b = float(gaussian_mean_grad("sf", f, mu, sigma, key, baseline=b))
        no_b = float(gaussian_mean_grad("sf-nobaseline", f, mu, sigma, key, baseline=b))
        no_b0 = float(gaussian_mean_grad("sf-nobaseline", f, mu, sigma, key))
        assert no_b == no_b0
        np.testing.assert_allclose(no_b, math.cos(a) * (a - mu) / sigma**2, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(with_b, (math.cos(a) - b) * (a - mu) / sigma**2,
                                   rtol=1e-4, atol=1e-5)


def test_sf_baseline_reduces_variance_when_it_matches_the_offset():
    """f = cos + 100: baseline 100 removes the offset's variance (100^2 Var(eps)/sigma^2)."""
    f = lambda a: jnp.cos(a) + 100.0  # noqa: E731
    with_b = draws("sf", f, 0.3, 0.5, seed=3, n=20_000, baseline=100.0)
    without = draws("sf-nobaseline", f, 0.3, 0.5, seed=3, n=20_000)
    assert with_b.var() < 1e-3 * without.var()


# ------------------------------------------------------------------------------------------------
# Variance structure
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["mvd", "mvd-uncoupled"])
def test_mvd_of_constant_is_exactly_zero(kind):
    x = draws(kind, lambda a: 0.0 * a + 3.25, 0.8, 0.4, n=10_000)
    assert np.all(x == 0.0)


@pytest.mark.parametrize("kind", ["pathwise"])
def test_pathwise_of_constant_is_exactly_zero(kind):
    x = draws(kind, lambda a: 0.0 * a + 3.25, 0.8, 0.4, n=10_000)
    assert np.all(x == 0.0)


def test_pathwise_of_linear_has_zero_variance():
    x = draws("pathwise", lambda a: 3.0 * a - 1.0, 0.2, 0.7, n=10_000)
    np.testing.assert_array_equal(x, 3.0)


def test_coupled_mvd_of_even_function_is_exactly_zero():
    """For f symmetric about mu, f(mu + sigma W) = f(mu - sigma W): the coupled estimate is 0
    (the exact gradient), while the uncoupled one is noisy but unbiased."""
    f = lambda a: jnp.cos(a - 0.5)  # noqa: E731  even about mu = 0.5
    coupled = draws("mvd", f, 0.5, 0.8, n=20_000)
    uncoupled = draws("mvd-uncoupled", f, 0.5, 0.8, n=20_000)
    np.testing.assert_allclose(coupled, 0.0, atol=1e-6)
    assert uncoupled.var() > 1e-3
    assert_unbiased(uncoupled, 0.0, "uncoupled on an even function")


@pytest.mark.parametrize("mu,sigma", [(0.3, 0.5), (0.0, 1.5)])
def test_coupled_mvd_variance_near_a_maximum_is_lower(mu, sigma):
    """Near a smooth maximum (the actor's typical situation: Q(s, .) peaked near mu) the branches
    move together, Cov(f(a+), f(a-)) > 0, and coupling lowers Var(f(a+) - f(a-))."""
    f = lambda a: -((a - mu - 0.1) ** 2)  # noqa: E731  peak just right of mu
    coupled = draws("mvd", f, mu, sigma, seed=1)
    uncoupled = draws("mvd-uncoupled", f, mu, sigma, seed=2)
    assert coupled.var() < 0.5 * uncoupled.var()


def test_coupled_mvd_variance_for_linear_f_is_twice_uncoupled():
    """For monotone f the branches are anti-correlated in W, so coupling RAISES the variance.

    f(a) = a: coupled c * 2 sigma W, Var = 4 c^2 sigma^2 Var W = 2 (2 - pi/2) / pi;
    uncoupled c sigma (W + W'), Var = 2 c^2 sigma^2 Var W = (2 - pi/2) / pi (sigma-free).
    """
    var_w = 2.0 - math.pi / 2.0
    for sigma in (0.3, 2.0):
        coupled = draws("mvd", lambda a: a, 0.4, sigma, seed=4)
        uncoupled = draws("mvd-uncoupled", lambda a: a, 0.4, sigma, seed=5)
        np.testing.assert_allclose(coupled.var(), 2 * var_w / math.pi, rtol=0.02)
        np.testing.assert_allclose(uncoupled.var(), var_w / math.pi, rtol=0.02)


def test_mvd_variance_far_below_sf_for_offset_square():
    """f = a^2 + 100: SF carries the offset (variance ~ 100^2/sigma^2); MVD differences cancel it."""
    f = lambda a: a**2 + 100.0  # noqa: E731
    mu, sigma = 0.5, 0.3
    sf = draws("sf-nobaseline", f, mu, sigma, n=50_000)
    sf0 = draws("sf", f, mu, sigma, n=50_000)  # default baseline 0
    mvd = draws("mvd", f, mu, sigma, n=50_000)
    assert mvd.var() < 1e-3 * sf.var()
    assert mvd.var() < 1e-3 * sf0.var()
    # exact: coupled c * 4 mu sigma W, Var = 16 c^2 mu^2 sigma^2 Var W = 8 mu^2 (2 - pi/2)/pi
    np.testing.assert_allclose(mvd.var(), 8 * mu**2 * (2 - math.pi / 2) / math.pi, rtol=0.03)


# ------------------------------------------------------------------------------------------------
# The pieces
# ------------------------------------------------------------------------------------------------
def _branches(kind, mu, sigma, key):
    """(W, W') of the MVD draw for `key`, through gaussian_mean_grad alone:
    f = relu(a - mu) sees only a+ = mu + sigma W, so the estimate is c sigma W (c sigma = 1/sqrt(2pi));
    f = -relu(mu - a) sees only a- = mu - sigma W', the estimate is c sigma W'."""
    plus = gaussian_mean_grad(kind, lambda a: jnp.maximum(a - mu, 0.0), mu, sigma, key)
    minus = gaussian_mean_grad(kind, lambda a: -jnp.maximum(mu - a, 0.0), mu, sigma, key)
    return jnp.sqrt(2 * jnp.pi) * plus, jnp.sqrt(2 * jnp.pi) * minus


def _assert_rayleigh(w):
    """W ~ Weibull(2, sqrt 2) = Rayleigh(1): W > 0, E W = sqrt(pi/2), E W^2 = 2, P(W <= 1) = 1 - e^-1/2."""
    n = len(w)
    assert np.all(w >= 0.0)
    se1 = w.std(ddof=1) / math.sqrt(n)
    assert abs(w.mean() - math.sqrt(math.pi / 2)) < Z * se1 + 1e-5, w.mean()
    se2 = (w**2).std(ddof=1) / math.sqrt(n)
    assert abs((w**2).mean() - 2.0) < Z * se2 + 1e-5, (w**2).mean()
    p = 1 - math.exp(-0.5)
    assert abs(np.mean(w <= 1.0) - p) < Z * math.sqrt(p * (1 - p) / n)


@pytest.mark.parametrize("kind", ["mvd", "mvd-uncoupled"])
def test_weibull_branch_draws(kind):
    mu, sigma = 0.3, 0.7
    keys = jax.random.split(jax.random.key(11), N)
    w_plus, w_minus = (np.asarray(x, np.float64) for x in jax.jit(jax.vmap(
        lambda k: _branches(kind, mu, sigma, k)))(keys))
    _assert_rayleigh(w_plus)
    _assert_rayleigh(w_minus)
    if kind == "mvd":  # common random numbers: W' = W
        np.testing.assert_allclose(w_plus, w_minus, rtol=1e-4, atol=1e-5)
    else:
        corr = np.corrcoef(w_plus, w_minus)[0, 1]
        assert abs(corr) < Z / math.sqrt(N), corr


def test_mvd_is_c_times_branch_difference():
    """gaussian_mean_grad('mvd*') = c (f(mu + sigma W) - f(mu - sigma W')) for the key's W, W'."""
    mu, sigma = 0.2, 0.9
    for i in range(5):
        key = jax.random.key(100 + i)
        for kind in ("mvd", "mvd-uncoupled"):
            w, w2 = (float(x) for x in _branches(kind, mu, sigma, key))
            a_p, a_m = mu + sigma * w, mu - sigma * w2
            expect = (math.sin(a_p) - math.sin(a_m)) / (math.sqrt(2 * math.pi) * sigma)
            got = float(gaussian_mean_grad(kind, jnp.sin, mu, sigma, key))
            np.testing.assert_allclose(got, expect, rtol=1e-4, atol=1e-5)


def test_pieces_noise_and_actions():
    """The pieces the trainer shares: normal_noise / gaussian_action, weibull_noise / mvd_actions."""
    mu, sigma = -0.4, 1.7
    keys = jax.random.split(jax.random.key(5), N)
    eps = np.asarray(jax.jit(jax.vmap(est.normal_noise))(keys), np.float64)
    assert eps.shape == (N,)
    assert abs(eps.mean()) < Z / math.sqrt(N)
    np.testing.assert_allclose(eps.std(), 1.0, rtol=0.01)
    np.testing.assert_allclose(float(est.gaussian_action(mu, sigma, 0.5)), mu + sigma * 0.5, rtol=1e-6)
    for coupled in (True, False):
        w = np.asarray(jax.jit(jax.vmap(lambda k: est.weibull_noise(k, coupled)))(keys), np.float64)
        assert w.shape == (N, 2)
        _assert_rayleigh(w[:, 0])
        _assert_rayleigh(w[:, 1])
        assert np.array_equal(w[:, 0], w[:, 1]) == coupled
    a_pm = np.asarray(est.mvd_actions(mu, sigma, jnp.array([1.25, 0.5])), np.float64)
    np.testing.assert_allclose(a_pm, [mu + sigma * 1.25, mu - sigma * 0.5], rtol=1e-6)


def test_mvd_constant_and_measure_valued():
    for sigma in (0.1, 0.5, 2.0):
        np.testing.assert_allclose(float(est.mvd_constant(sigma)),
                                   1.0 / (math.sqrt(2 * math.pi) * sigma), rtol=1e-12)
        np.testing.assert_allclose(float(est.measure_valued(3.0, 1.0, sigma)),
                                   2.0 / (math.sqrt(2 * math.pi) * sigma), rtol=1e-6)
    np.testing.assert_allclose(float(est.mvd_constant(0.1)) * 1.0, 3.98942280, rtol=1e-7)


def test_score_function_formula():
    np.testing.assert_allclose(float(est.score_function(2.0, 1.5, 0.5, 0.5, baseline=0.5)),
                               (2.0 - 0.5) * 1.0 / 0.25, rtol=1e-6)
    np.testing.assert_allclose(float(est.score_function(2.0, 1.5, 0.5, 0.5)), 8.0, rtol=1e-6)


def test_pathwise_is_derivative_at_the_sampled_action():
    mu, sigma = 0.2, 0.9
    for i in range(5):
        key = jax.random.key(3 + i)
        a = float(gaussian_mean_grad("pathwise", lambda x: x**2 / 2, mu, sigma, key))  # = a
        np.testing.assert_allclose(float(gaussian_mean_grad("pathwise", jnp.sin, mu, sigma, key)),
                                   math.cos(a), rtol=1e-5, atol=1e-6)


def test_legacy_prng_key_accepted():
    key = jax.random.PRNGKey(0)
    for kind in ESTIMATORS:
        assert np.isfinite(float(gaussian_mean_grad(kind, jnp.cos, 0.1, 0.5, key)))


@pytest.mark.parametrize("bad", ["SF", "mvd-coupled", "", "reinforce"])
def test_unknown_kind_raises(bad):
    with pytest.raises(ValueError, match="unknown estimator"):
        gaussian_mean_grad(bad, jnp.cos, 0.0, 1.0, jax.random.key(0))


def test_estimators_tuple():
    assert set(ESTIMATORS) == {"sf", "sf-nobaseline", "mvd", "mvd-uncoupled", "pathwise"}
