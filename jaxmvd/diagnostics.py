"""Gradient-truth diagnostics: how close an estimate of a gradient is to the true gradient, and
how much signal a set of estimates carries. Pure JAX functions of pytrees (a gradient may be
(dJ/dK, dJ/db, dJ/dsigma), a flax params dict, or one number); they jit and vmap.

- `cosine_similarity(g, g_true)` = <g, g*> / (||g|| ||g*||), both pytrees flattened into one
  vector; NaN where either norm is 0.
- `relative_error(g, g_true)` = ||g - g*|| / ||g*||; NaN where ||g*|| = 0.
- `snr(draws)`: per coordinate, |mean| / std over the leading axis of `draws` (the draws of an
  estimator; std with ddof=1): a pytree shaped like one draw.
- `snr_norm(draws)`: the norm ratio ||mean|| / sqrt(sum_i var_i) = ||E g|| / sqrt(tr Cov g),
  one number for the whole gradient (equal to `snr` for a single coordinate). For a zero-mean
  estimator it reads about 1 / sqrt(N) over N draws: the noise floor, not a signal.
- `noise_floor`, `bias`, `snr_unbiased`, `mean_cosine_at`: N draws of an estimator against the
  truth, with the noise's share taken out or stated beside (their definitions at the end).

With the LQR's exact gradient (`envs.make("lqr-4x2").exact_gradient(K, b, sigma, gamma)`) these
measure bias and noise of an estimator against the truth instead of only its spread.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def flatten(tree) -> jax.Array:
    """Every leaf of `tree`, raveled and concatenated in the pytree's leaf order."""
    leaves = jax.tree.leaves(tree)
    if not leaves:
        raise ValueError("the gradient pytree has no leaves")
    return jnp.concatenate([jnp.ravel(jnp.asarray(x)) for x in leaves])


def _pair(estimate, truth):
    if jax.tree.structure(estimate) != jax.tree.structure(truth):
        raise ValueError(f"estimate and true gradient differ in structure: "
                         f"{jax.tree.structure(estimate)} vs {jax.tree.structure(truth)}")
    shapes = [(jnp.shape(a), jnp.shape(b)) for a, b in zip(jax.tree.leaves(estimate),
                                                            jax.tree.leaves(truth))]
    bad = [s for s in shapes if s[0] != s[1]]
    if bad:
        raise ValueError(f"estimate and true gradient differ in shape: {bad[0][0]} vs "
                         f"{bad[0][1]}")
    return flatten(estimate), flatten(truth)


def cosine_similarity(estimate, truth) -> jax.Array:
    """<g, g*> / (||g|| ||g*||) over all coordinates of the two pytrees; NaN if a norm is 0."""
    g, t = _pair(estimate, truth)
    denom = jnp.linalg.norm(g) * jnp.linalg.norm(t)
    return jnp.where(denom > 0, jnp.dot(g, t) / jnp.where(denom > 0, denom, 1.0), jnp.nan)


def relative_error(estimate, truth) -> jax.Array:
    """||g - g*|| / ||g*|| over all coordinates; NaN if ||g*|| = 0."""
    g, t = _pair(estimate, truth)
    norm = jnp.linalg.norm(t)
    return jnp.where(norm > 0, jnp.linalg.norm(g - t) / jnp.where(norm > 0, norm, 1.0), jnp.nan)


def _check_draws(draws):
    leaves = jax.tree.leaves(draws)
    if not leaves:
        raise ValueError("draws has no leaves")
    counts = {jnp.shape(x)[0] if jnp.ndim(x) else None for x in leaves}
    if None in counts or len(counts) != 1 or min(counts) < 2:
        raise ValueError(f"draws must stack at least 2 draws along every leaf's first axis, "
                         f"got leading sizes {sorted(counts, key=str)}")


def snr(draws):
    """|mean| / std (ddof=1) over the draws (the leading axis), per coordinate: a pytree shaped
    like one draw. inf where every draw is the same non-zero value, NaN where all are 0."""
    _check_draws(draws)

    def one(x):
        mean, std = jnp.mean(x, axis=0), jnp.std(x, axis=0, ddof=1)
        return jnp.abs(mean) / std
    return jax.tree.map(one, draws)


def snr_norm(draws) -> jax.Array:
    """||mean|| / sqrt(sum of per-coordinate variances (ddof=1)) over the draws: the norm of the
    mean estimate against the root of the trace of the estimates' covariance."""
    _check_draws(draws)
    flat = jax.vmap(flatten)(draws)            # (draws, coordinates)
    mean = jnp.mean(flat, axis=0)
    total_var = jnp.sum(jnp.var(flat, axis=0, ddof=1))
    return jnp.linalg.norm(mean) / jnp.sqrt(total_var)


__all__ = ["flatten", "cosine_similarity", "relative_error", "snr", "snr_norm"]


# --- an estimator's draws against the truth (issue 25) ----------------------------------------
# `draws` stacks N draws of an estimate along every leaf's first axis; `truth` is shaped like one
# draw. With m the mean of the draws and tr Cov the trace of their covariance (ddof=1):
# - `noise_floor` = sqrt(tr Cov / N) / ||g*||: the relative error ||m - g*|| / ||g*|| that an
#   unbiased estimator with that covariance would show (its expected square is tr Cov / N);
# - `bias` = ||m - g*|| / ||g*||: read against `noise_floor` (within ~3 floors: no bias shown);
# - `snr_unbiased` = sqrt(max(0, ||m||^2 - tr Cov / N) / tr Cov): one draw's ||E g|| / sqrt(tr Cov)
#   with the noise's share of ||m||^2 taken out, so that a zero-mean estimator reads about 0
#   (`snr_norm` reads about 1 / sqrt(N) there);
# - `mean_cosine_at(draws, truth, ns)`: the cosine with g* of the mean of n draws, averaged over
#   the N // n disjoint blocks of n draws (NaN where n > N).


def _draws_and_truth(draws, truth):
    """(N, P) flattened draws and (P,) truth, checked to match."""
    _check_draws(draws)
    _pair(jax.tree.map(lambda x: x[0], draws), truth)   # one draw against the truth
    return jax.vmap(flatten)(draws), flatten(truth)


def _moments(flat):
    n = flat.shape[0]
    return jnp.mean(flat, axis=0), jnp.sum(jnp.var(flat, axis=0, ddof=1)), n


def _over_norm(x, truth):
    norm = jnp.linalg.norm(truth)
    return jnp.where(norm > 0, x / jnp.where(norm > 0, norm, 1.0), jnp.nan)


def noise_floor(draws, truth) -> jax.Array:
    """sqrt(tr Cov / N) / ||g*||; NaN if ||g*|| = 0."""
    flat, t = _draws_and_truth(draws, truth)
    _, total_var, n = _moments(flat)
    return _over_norm(jnp.sqrt(total_var / n), t)


def bias(draws, truth) -> jax.Array:
    """||mean - g*|| / ||g*|| over the draws; NaN if ||g*|| = 0."""
    flat, t = _draws_and_truth(draws, truth)
    mean, _, _ = _moments(flat)
    return _over_norm(jnp.linalg.norm(mean - t), t)


def snr_unbiased(draws) -> jax.Array:
    """sqrt(max(0, ||mean||^2 - tr Cov / N) / tr Cov): a per-draw SNR, about 0 for a zero-mean
    estimator. NaN where every draw is the same (tr Cov = 0)."""
    _check_draws(draws)
    mean, total_var, n = _moments(jax.vmap(flatten)(draws))
    signal = jnp.maximum(0.0, jnp.sum(mean**2) - total_var / n)
    return jnp.where(total_var > 0, jnp.sqrt(signal / jnp.where(total_var > 0, total_var, 1.0)),
                     jnp.nan)


def mean_cosine_at(draws, truth, ns=(1, 10, 100, 1000)) -> jax.Array:
    """(len(ns),): for each n, the cosine with g* of the mean of n draws, averaged over the
    N // n disjoint blocks of n draws in order; NaN where n > N or a block's mean is 0."""
    ns = tuple(ns)
    if not ns or any(isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in ns):
        raise ValueError(f"ns={ns!r} must be positive integers")
    flat, t = _draws_and_truth(draws, truth)
    out = []
    for n in ns:
        blocks = flat.shape[0] // n
        if blocks == 0:
            out.append(jnp.asarray(jnp.nan, flat.dtype))
            continue
        means = jnp.mean(flat[:blocks * n].reshape(blocks, n, -1), axis=1)
        out.append(jnp.mean(jax.vmap(lambda g: cosine_similarity(g, t))(means)))
    return jnp.stack(out)


__all__ += ["noise_floor", "bias", "snr_unbiased", "mean_cosine_at"]
