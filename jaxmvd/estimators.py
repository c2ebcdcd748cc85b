"""Unbiased one-sample estimators of the Gaussian policy's gradients d/dmu and d/dsigma of
E_{a~N(mu, sigma^2)}[Q(a)].

These are the only place where AC-SF and AC-MVD differ (the paper's Sections 2.2, 4 and 5.2):

- score function (Algorithm 1, Eq. 2):  (Q(a) - b) (a - mu) / sigma^2,  a = mu + sigma eps.
  With the baseline b = V(s) this is the TD-error form of Algorithm 1; b = 0 is "sf-nobaseline".
- measure-valued derivative (Algorithm 2, Section 5.2): c (Q(a+) - Q(a-)), c = 1 / (sqrt(2 pi) sigma),
  a+ = mu + sigma W, a- = mu - sigma W', W, W' ~ Weibull(shape 2, scale sqrt(2)). The "common random
  number" coupling takes W' = W ("mvd"); "mvd-uncoupled" draws them independently.
- pathwise (reparameterisation): dQ/da at a = mu + sigma eps, through a differentiable environment.

For the standard deviation (REFERENCE.md, "Measure-valued derivative of a Gaussian"; the density's
d/dsigma N(a; mu, sigma^2) = N(a) ((a - mu)^2 / sigma^3 - 1 / sigma)):

- score function: (Q(a) - b) ((a - mu)^2 - sigma^2) / sigma^3, the same a = mu + sigma eps.
- measure-valued: (1/sigma) (Q(mu + sigma M) - Q(mu + sigma N)), M double-sided Maxwell (density
  x^2 phi(x)), N standard normal. "mvd" couples them as N = U M with U ~ U(0, 1), which is exactly
  N(0, 1); "mvd-uncoupled" draws N independently. The constant 1/sigma is part of this triple
  (it is not the mean's c, and `Config.mvd_constant` does not remove it).
- pathwise: dQ/da (a - mu) / sigma = dQ/da eps, at the same a as the mean's.

`gaussian_mean_grad` and `gaussian_std_grad` compose the pieces below; the trainer uses the same
pieces, so the estimator that is tested in isolation is the one that trains.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp

ESTIMATORS = ("sf", "sf-nobaseline", "mvd", "mvd-uncoupled", "pathwise")
MVD_KINDS = ("mvd", "mvd-uncoupled")
SF_KINDS = ("sf", "sf-nobaseline")


def check_kind(kind: str) -> None:
    if kind not in ESTIMATORS:
        raise ValueError(f"unknown estimator {kind!r}; allowed: {', '.join(ESTIMATORS)}")


def mvd_constant(sigma):
    """c = 1 / (sqrt(2 pi) sigma), the MVD triple's constant for the Gaussian mean."""
    return 1.0 / (math.sqrt(2.0 * math.pi) * sigma)


def normal_noise(key):
    """eps ~ N(0, 1): a = mu + sigma eps is a draw from the policy."""
    return jax.random.normal(key, ())


def weibull_noise(key, coupled: bool = True):
    """(W, W'), W ~ Weibull(shape 2, scale sqrt(2)); W' = W (common random number) when coupled."""
    w = jax.random.weibull_min(key, scale=math.sqrt(2.0), concentration=2.0,
                               shape=(1,) if coupled else (2,))
    return jnp.broadcast_to(w, (2,))


def gaussian_action(mu, sigma, eps):
    """a = mu + sigma eps."""
    return mu + sigma * eps


def mvd_actions(mu, sigma, w):
    """(a+, a-) = (mu + sigma W, mu - sigma W') for w = (W, W') from `weibull_noise`."""
    return jnp.stack([mu + sigma * w[0], mu - sigma * w[1]])


def score_function(q, a, mu, sigma, baseline=0.0):
    """(Q(a) - b) (a - mu) / sigma^2: the SF estimate of Algorithm 1's actor update."""
    return (q - baseline) * (a - mu) / sigma**2


def measure_valued(q_plus, q_minus, sigma):
    """c (Q+ - Q-): the MVD estimate of Algorithm 2's actor update."""
    return mvd_constant(sigma) * (q_plus - q_minus)


def maxwell_noise(key, coupled: bool = True):
    """(M, N): M double-sided Maxwell (density x^2 phi(x)), N ~ N(0, 1); N = U M with
    U ~ U(0, 1) when coupled (a product that is exactly standard normal), else independent."""
    k_m, k_n = jax.random.split(key)
    m = jax.random.double_sided_maxwell(k_m, 0.0, 1.0, ())
    n = m * jax.random.uniform(k_n, ()) if coupled else jax.random.normal(k_n, ())
    return jnp.stack([m, n])


def std_mvd_actions(mu, sigma, mn):
    """(a_M, a_N) = (mu + sigma M, mu + sigma N) for mn = (M, N) from `maxwell_noise`."""
    return mu + sigma * mn


def score_function_std(q, a, mu, sigma, baseline=0.0):
    """(Q(a) - b) ((a - mu)^2 - sigma^2) / sigma^3: the SF estimate of d/dsigma."""
    return (q - baseline) * ((a - mu) ** 2 - sigma**2) / sigma**3


def measure_valued_std(q_maxwell, q_normal, sigma):
    """(Q(mu + sigma M) - Q(mu + sigma N)) / sigma: the MVD estimate of d/dsigma."""
    return (q_maxwell - q_normal) / sigma


def pathwise_std(dq_da, a, mu, sigma):
    """dQ/da (a - mu) / sigma: the pathwise estimate of d/dsigma (a = mu + sigma eps)."""
    return dq_da * (a - mu) / sigma


def gaussian_mean_grad(kind: str, f, mu, sigma, key, baseline=0.0):
    """One unbiased sample of d/dmu E_{a ~ N(mu, sigma^2)}[f(a)] for scalar mu and jittable scalar f.

    `baseline` is subtracted from f by "sf" only (any constant keeps it unbiased); "sf-nobaseline"
    ignores it, and the other kinds do not need one.
    """
    check_kind(kind)
    if kind in MVD_KINDS:
        a_pm = mvd_actions(mu, sigma, weibull_noise(key, coupled=(kind == "mvd")))
        q_pm = jax.vmap(f)(a_pm)
        return measure_valued(q_pm[0], q_pm[1], sigma)
    a = gaussian_action(mu, sigma, normal_noise(key))
    if kind in SF_KINDS:
        return score_function(f(a), a, mu, sigma, baseline if kind == "sf" else 0.0)
    return jax.grad(f)(a)


def gaussian_std_grad(kind: str, f, mu, sigma, key, baseline=0.0):
    """One unbiased sample of d/dsigma E_{a ~ N(mu, sigma^2)}[f(a)] for scalar mu, sigma and
    jittable scalar f; the same five kinds, and the same baseline rule, as `gaussian_mean_grad`.

    "sf*" and "pathwise" draw a = mu + sigma eps from `key` exactly as `gaussian_mean_grad`
    does (so both gradients of one key share the sampled action); "mvd*" draw (M, N) from it.
    """
    check_kind(kind)
    if kind in MVD_KINDS:
        a_mn = std_mvd_actions(mu, sigma, maxwell_noise(key, coupled=(kind == "mvd")))
        q_mn = jax.vmap(f)(a_mn)
        return measure_valued_std(q_mn[0], q_mn[1], sigma)
    a = gaussian_action(mu, sigma, normal_noise(key))
    if kind in SF_KINDS:
        return score_function_std(f(a), a, mu, sigma, baseline if kind == "sf" else 0.0)
    return pathwise_std(jax.grad(f)(a), a, mu, sigma)
