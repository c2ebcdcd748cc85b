"""Gradient-truth diagnostics: how close an estimate of a gradient is to the true gradient, and
how much signal a set of estimates carries. Pure JAX functions of pytrees (a gradient may be
(dJ/dK, dJ/db, dJ/dsigma), a flax params dict, or one number); they jit and vmap.

- `cosine_similarity(g, g_true)` = <g, g*> / (||g|| ||g*||), both pytrees flattened into one
  vector; NaN where either norm is 0.
- `relative_error(g, g_true)` = ||g - g*|| / ||g*||; NaN where ||g*|| = 0.
- `snr(draws)`: per coordinate, |mean| / std over the leading axis of `draws` (the draws of an
  estimator; std with ddof=1): a pytree shaped like one draw.
- `snr_norm(draws)`: the norm ratio ||mean|| / sqrt(sum_i var_i) = ||E g|| / sqrt(tr Cov g),
  one number for the whole gradient (equal to `snr` for a single coordinate).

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
