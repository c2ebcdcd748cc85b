""""rbf": outputs linear in the full RBF grid, phi(s) from `jaxmvd.features.RBF.dense` (Appendix
A), weights (n^d, out_dim) starting at zero: the paper's actor and critic in general form (the
trainer's fast path computes the same thing with the factorised features)."""
from __future__ import annotations

import jax.numpy as jnp

from jaxmvd.features import RBF
from jaxmvd.parametrisations import Parametrisation


def make_rbf(cfg, out_dim, low, high) -> Parametrisation:
    rbf = RBF(low, high, cfg.rbf_per_dim, cfg.rbf_width)

    def init(key):
        return jnp.zeros((rbf.num_features, out_dim), jnp.float32)

    def apply(w, obs):
        return rbf.dense(obs) @ w

    return Parametrisation("rbf", init, apply, rbf.num_features * out_dim)
