""""rbf": outputs linear in the full RBF grid phi(s) (Appendix A), weights (n^d, out_dim) starting
at zero: the paper's actor and critic in general form (the trainer's fast path computes the same
thing without forming phi). phi is built as kappa g_1 (x) ... (x) g_d from the d n per-dimension
factors (`RBF.factors`), n^d products instead of `RBF.dense`'s n^d exponentials (the same
values to float32 rounding; tests/test_general.py compares them)."""
from __future__ import annotations

import jax.numpy as jnp

from jaxmvd.features import RBF
from jaxmvd.parametrisations.base import Parametrisation

# The Config fields it reads (`jaxmvd.parametrisations.check_fields`).
FIELDS = ("rbf_per_dim", "rbf_width")


def num_params(cfg, obs_dim: int, out_dim: int) -> int:
    return cfg.rbf_per_dim ** obs_dim * out_dim


def make(cfg, obs_dim, out_dim, low=None, high=None) -> Parametrisation:
    return make_rbf(cfg, out_dim, low, high)


def make_rbf(cfg, out_dim, low, high) -> Parametrisation:
    rbf = RBF(low, high, cfg.rbf_per_dim, cfg.rbf_width)

    def init(key):
        return jnp.zeros((rbf.num_features, out_dim), jnp.float32)

    def features(obs):
        g = rbf.factors(obs)                    # (d, n): rbf has no padding (lane 1)
        phi = g[0]
        for k in range(1, rbf.dim):             # the meshgrid's order: the first axis slowest
            phi = (phi[:, None] * g[k][None, :]).reshape(-1)
        return rbf.kappa * phi

    def apply(w, obs):
        return features(obs) @ w

    return Parametrisation("rbf", init, apply, num_params(cfg, rbf.dim, out_dim))
