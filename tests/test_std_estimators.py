"""The Gaussian policy-std gradient estimators (`gaussian_std_grad`) against closed forms.

X = mu + sigma Z, Z ~ N(0, 1). Truths for the MEAN of the estimators (d/dsigma of known
expectations):
  E[X] = mu                               -> d/dsigma = 0
  E[X^2] = mu^2 + sigma^2                 -> 2 sigma
  E[X^3] = mu^3 + 3 mu sigma^2            -> 6 mu sigma
  E[cos X] = cos(mu) e^{-sigma^2/2}       -> -sigma cos(mu) e^{-sigma^2/2}
Moments used for the VARIANCES (derived in each test): E Z^2 = 1, E Z^4 = 3, E Z^6 = 15,
E Z^8 = 105 (Gaussian: (2k-1)!!); M double-sided Maxwell (density x^2 phi(x)): E M = E M^3 = 0,
E M^2 = 3, E M^4 = 15 (E M^{2k} = E Z^{2k+2}); U ~ U(0, 1): E (1-U)^2 = 1/3,
E (1-U^2)^2 = 1 - 2/3 + 1/5 = 8/15.

Means are checked with the known variance (a z-bound that cannot pass by luck: Z = 4.5 standard
errors), variances with the standard error of a sample variance, sqrt((m4 - s^4) / n), and
`test_the_checks_reject_wrong_estimators` shows that these checks fail on near-miss estimators.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats as scipy_stats

from jaxmvd import ESTIMATORS, gaussian_mean_grad, gaussian_std_grad
from jaxmvd import estimators as est
from tests.test_estimators import Z, assert_unbiased as check_mean  # one z-bound for both files

N = 200_000

MEAN_TRUTHS = {
    "linear": (lambda a: a, lambda mu, s: 0.0),
    "square": (lambda a: a**2, lambda mu, s: 2.0 * s),
    "cube": (lambda a: a**3, lambda mu, s: 6.0 * mu * s),
    "cos": (jnp.cos, lambda mu, s: -s * math.cos(mu) * math.exp(-s**2 / 2)),
}
POINTS = [(0.0, 1.0), (0.7, 0.3), (-1.3, 2.0)]


_JITTED: dict = {}


def sample(estimate, mu, sigma, seed, n=N, cache_key=None, baseline=0.0):
    """n draws of estimate(mu, sigma, key), float64 on the host (compiled once per cache_key)."""
    cache_key = cache_key or estimate
    if cache_key not in _JITTED:
        _JITTED[cache_key] = jax.jit(jax.vmap(lambda k, m, s, b: estimate(m, s, k, b),
                                              in_axes=(0, None, None, None)))
    keys = jax.random.split(jax.random.key(seed), n)
    out = _JITTED[cache_key](keys, jnp.float32(mu), jnp.float32(sigma), jnp.float32(baseline))
    out = np.asarray(out, np.float64)
    assert out.shape == (n,) and np.all(np.isfinite(out))
    return out


def std_draws(kind, f, mu, sigma, seed=0, n=N, baseline=0.0):
    return sample(lambda m, s, k, b: gaussian_std_grad(kind, f, m, s, k, baseline=b),
                  mu, sigma, seed, n, cache_key=(kind, f), baseline=baseline)


def check_variance(x, variance, what):
    """|s^2 - variance| <= Z se(s^2), se(s^2) = sqrt((m4 - s^4) / n) from the sample."""
    s2 = x.var(ddof=1)
    m4 = np.mean((x - x.mean()) ** 4)
    tol = Z * math.sqrt(max(m4 - s2**2, 0.0) / len(x)) + 1e-6 * variance
    assert abs(s2 - variance) <= tol, f"{what}: variance {s2:.6g} vs {variance:.6g} (tol {tol:.3g})"


# ------------------------------------------------------------------------------------------------
# Unbiased: sample means against d/dsigma of closed-form expectations
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ESTIMATORS)
@pytest.mark.parametrize("fname", list(MEAN_TRUTHS))
@pytest.mark.parametrize("mu,sigma", POINTS)
def test_std_grad_unbiased_against_closed_form(kind, fname, mu, sigma):
    f, grad = MEAN_TRUTHS[fname]
    x = std_draws(kind, f, mu, sigma, seed=10 * ESTIMATORS.index(kind) + list(MEAN_TRUTHS).index(fname))
    check_mean(x, grad(mu, sigma), f"{kind} d/dsigma of {fname} at mu={mu}, sigma={sigma}")


# ------------------------------------------------------------------------------------------------
# Variances against closed forms
# ------------------------------------------------------------------------------------------------
def linear_variance(kind, mu, sigma, b):
    """f(a) = a.
    SF: (mu - b + sigma Z)(Z^2 - 1)/sigma; odd moments vanish, E (Z^2-1)^2 = 3 - 2 + 1 = 2 and
        E Z^2 (Z^2-1)^2 = 15 - 6 + 1 = 10, so Var = 2 (mu - b)^2 / sigma^2 + 10 (mean 0).
    MVD: (sigma M - sigma N)/sigma = M - N. Coupled N = U M: M (1 - U), Var = E M^2 E (1-U)^2
        = 3 / 3 = 1; uncoupled: Var M + Var N = 3 + 1 = 4.
    pathwise: 1 * (a - mu)/sigma = Z, Var = 1."""
    return {"sf": 2 * (mu - b) ** 2 / sigma**2 + 10.0, "sf-nobaseline": 2 * mu**2 / sigma**2 + 10.0,
            "mvd": 1.0, "mvd-uncoupled": 4.0, "pathwise": 1.0}[kind]


def square_variance(kind, mu, sigma, b):
    """f(a) = a^2 = c0 + c1 Z + c2 Z^2 + b with c0 = mu^2 - b, c1 = 2 mu sigma, c2 = sigma^2;
    every estimate has mean 2 sigma.
    SF: (c0 + c1 Z + c2 Z^2)(Z^2 - 1)/sigma. Squared, the odd terms vanish and
        E Z^{2k} (Z^2-1)^2 = 2, 10, 78 for k = 0, 1, 2 (78 = 105 - 30 + 3), so
        E[.^2] = (2 c0^2 + 10 (c1^2 + 2 c0 c2) + 78 c2^2) / sigma^2, Var = that - 4 sigma^2.
    MVD: ((mu + sigma M)^2 - (mu + sigma N)^2)/sigma = 2 mu (M - N) + sigma (M^2 - N^2).
        Coupled (N = U M): 2 mu M (1-U) + sigma M^2 (1-U^2); E[.^2] = 4 mu^2 * 3 * 1/3
        + sigma^2 * 15 * 8/15 (the cross term has E M^3 = 0) = 4 mu^2 + 8 sigma^2, so
        Var = 4 mu^2 + 4 sigma^2. Uncoupled: Var(2 mu M + sigma M^2) + Var(2 mu N + sigma N^2)
        = (12 mu^2 + 6 sigma^2) + (4 mu^2 + 2 sigma^2) (Var M^2 = 15 - 9, Var N^2 = 3 - 1).
    pathwise: 2 a Z = 2 mu Z + 2 sigma Z^2, Var = 4 mu^2 + 4 sigma^2 Var Z^2 = 4 mu^2 + 8 sigma^2."""
    def sf(b):
        c0, c1, c2 = mu**2 - b, 2 * mu * sigma, sigma**2
        return (2 * c0**2 + 10 * (c1**2 + 2 * c0 * c2) + 78 * c2**2) / sigma**2 - 4 * sigma**2
    return {"sf": sf(b), "sf-nobaseline": sf(0.0), "mvd": 4 * mu**2 + 4 * sigma**2,
            "mvd-uncoupled": 16 * mu**2 + 8 * sigma**2, "pathwise": 4 * mu**2 + 8 * sigma**2}[kind]


VARIANCES = {"linear": (MEAN_TRUTHS["linear"][0], linear_variance),
             "square": (MEAN_TRUTHS["square"][0], square_variance)}


@pytest.mark.parametrize("kind", ESTIMATORS)
@pytest.mark.parametrize("fname", list(VARIANCES))
@pytest.mark.parametrize("mu,sigma,b", [(0.7, 0.3, 0.0), (-1.3, 2.0, 0.5)])
def test_std_grad_variance_against_closed_form(kind, fname, mu, sigma, b):
    f, variance = VARIANCES[fname]
    v = variance(kind, mu, sigma, b)
    x = std_draws(kind, f, mu, sigma, seed=100 + ESTIMATORS.index(kind), baseline=b)
    what = f"{kind} on {fname} at mu={mu}, sigma={sigma}, b={b}"
    check_mean(x, MEAN_TRUTHS[fname][1](mu, sigma), what, variance=v)
    check_variance(x, v, what)


def test_coupling_lowers_the_std_mvd_variance_on_a_peak():
    """Near a maximum (Q peaked at mu), f(mu + sigma M) and f(mu + sigma U M) move together;
    the coupled variance is far below the uncoupled (for f = -(a - mu)^2 it is 4 sigma^2 versus
    8 sigma^2 from the square's formulas with mu = 0)."""
    f = lambda a: -((a - 0.4) ** 2)  # noqa: E731
    coupled = std_draws("mvd", f, 0.4, 0.5, seed=1)
    uncoupled = std_draws("mvd-uncoupled", f, 0.4, 0.5, seed=2)
    check_variance(coupled, 4 * 0.25, "coupled on a peak")
    check_variance(uncoupled, 8 * 0.25, "uncoupled on a peak")


# ------------------------------------------------------------------------------------------------
# The checks are not vacuous: near-miss estimators fail them
# ------------------------------------------------------------------------------------------------
def _sf_without_minus_sigma2(m, s, k, b):      # (a - mu)^2 / sigma^3: drops the -sigma^2 term
    a = est.gaussian_action(m, s, est.normal_noise(k))
    return a**2 * (a - m) ** 2 / s**3


def _mvd_with_the_means_constant(m, s, k, b):  # c = 1/(sqrt(2 pi) sigma) instead of 1/sigma
    q = jax.vmap(lambda a: a**2)(est.std_mvd_actions(m, s, est.maxwell_noise(k)))
    return est.mvd_constant(s) * (q[0] - q[1])


def _mvd_with_sqrt_u(m, s, k, b):              # N = sqrt(U) M is not N(0, 1): E N^2 = 3/2
    mm, n = est.maxwell_noise(k)
    q = jax.vmap(lambda a: a**2)(m + s * jnp.stack([mm, jnp.sqrt(n / mm) * mm]))
    return (q[0] - q[1]) / s


@pytest.mark.parametrize("wrong", [_sf_without_minus_sigma2, _mvd_with_the_means_constant,
                                   _mvd_with_sqrt_u])
def test_the_checks_reject_wrong_estimators(wrong):
    mu, sigma = 0.7, 0.3
    x = sample(wrong, mu, sigma, seed=5)
    with pytest.raises(AssertionError):
        check_mean(x, 2 * sigma, wrong.__name__)


def test_the_variance_check_rejects_uncoupled_draws_as_coupled():
    """Unbiased but with the wrong variance: the uncoupled draws fail the coupled formula."""
    x = std_draws("mvd-uncoupled", MEAN_TRUTHS["square"][0], 0.7, 0.3, seed=6)
    check_mean(x, 0.6, "uncoupled")
    with pytest.raises(AssertionError):
        check_variance(x, square_variance("mvd", 0.7, 0.3, 0.0), "uncoupled as coupled")


# ------------------------------------------------------------------------------------------------
# The pieces
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("coupled", [True, False])
def test_maxwell_noise(coupled):
    """M: |M| ~ chi(3) (KS test), E M^2 = 3, E M^4 = 15, symmetric; N ~ N(0, 1) (KS test); coupled
    N = U M with U = N / M in [0, 1] uniform, uncoupled N uncorrelated with M and M^2."""
    keys = jax.random.split(jax.random.key(7), N)
    mn = np.asarray(jax.jit(jax.vmap(lambda k: est.maxwell_noise(k, coupled)))(keys), np.float64)
    m, n = mn[:, 0], mn[:, 1]
    assert scipy_stats.kstest(np.abs(m), scipy_stats.chi(3).cdf).pvalue > 1e-3
    assert scipy_stats.kstest(n, "norm").pvalue > 1e-3
    check_mean(m, 0.0, "E M", variance=3.0)
    check_mean(m**2, 3.0, "E M^2", variance=15.0 - 9.0)
    check_mean(m**4, 15.0, "E M^4", variance=945.0 - 225.0)  # E M^8 = E Z^10 = 945
    if coupled:
        u = n / m
        assert np.all((u >= 0) & (u <= 1))
        assert scipy_stats.kstest(u, "uniform").pvalue > 1e-3
    else:
        for x in (m, m**2):
            assert abs(np.corrcoef(x, n)[0, 1]) < Z / math.sqrt(N)


def test_std_pieces_and_the_shared_action():
    """The formulas, and that sf/pathwise use the action gaussian_mean_grad draws for the key."""
    np.testing.assert_allclose(float(est.score_function_std(2.0, 1.5, 0.5, 0.5, baseline=0.5)),
                               1.5 * (1.0 - 0.25) / 0.125, rtol=1e-6)
    np.testing.assert_allclose(float(est.measure_valued_std(3.0, 1.0, 0.5)), 4.0, rtol=1e-6)
    np.testing.assert_allclose(float(est.pathwise_std(2.0, 1.5, 0.5, 0.5)), 4.0, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(est.std_mvd_actions(0.5, 2.0, jnp.array([1.0, -0.5]))),
                               [2.5, -0.5], rtol=1e-6)
    mu, sigma = 0.3, 0.8
    for i in range(5):
        key = jax.random.key(20 + i)
        # f = a: sf-nobaseline mean estimate a (a - mu)/sigma^2, pathwise mean estimate 1 ...
        eps = float(gaussian_mean_grad("sf-nobaseline", lambda a: 0.0 * a + 1.0, mu, sigma, key)) * sigma
        a = mu + sigma * eps
        np.testing.assert_allclose(float(gaussian_std_grad("sf", jnp.cos, mu, sigma, key, baseline=0.25)),
                                   (math.cos(a) - 0.25) * (eps**2 - 1) / sigma, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(float(gaussian_std_grad("pathwise", jnp.sin, mu, sigma, key)),
                                   math.cos(a) * eps, rtol=1e-4, atol=1e-5)
        # MVD: the key's (M, N), seen through f = relu(a - mu) - relu(mu - a) = a - mu
        mm, nn = (float(x) for x in est.maxwell_noise(key))
        np.testing.assert_allclose(float(gaussian_std_grad("mvd", lambda a: a - mu, mu, sigma, key)),
                                   mm - nn, rtol=1e-4, atol=1e-5)


def test_std_grad_of_constant_is_zero_for_mvd_and_pathwise():
    for kind in ("mvd", "mvd-uncoupled", "pathwise"):
        x = std_draws(kind, lambda a: 0.0 * a + 3.25, 0.8, 0.4, n=2_000)
        np.testing.assert_array_equal(x, 0.0)


@pytest.mark.parametrize("bad", ["SF", "reinforce"])
def test_std_grad_unknown_kind_raises(bad):
    with pytest.raises(ValueError, match="unknown estimator"):
        gaussian_std_grad(bad, jnp.cos, 0.0, 1.0, jax.random.key(0))
