""""linear": outputs W^T s + b on the raw observation s, zero at the start (the parametrisation
whose exact gradient is known on an LQR)."""
from __future__ import annotations

import jax.numpy as jnp

from jaxmvd.parametrisations.base import Parametrisation


def num_params(cfg, obs_dim: int, out_dim: int) -> int:
    return (obs_dim + 1) * out_dim


def make(cfg, obs_dim, out_dim, low=None, high=None) -> Parametrisation:
    return make_linear(obs_dim, out_dim)


def make_linear(obs_dim, out_dim) -> Parametrisation:
    def init(key):
        return dict(w=jnp.zeros((obs_dim, out_dim), jnp.float32),
                    b=jnp.zeros((out_dim,), jnp.float32))

    def apply(p, obs):
        return obs @ p["w"] + p["b"]

    return Parametrisation("linear", init, apply, num_params(None, obs_dim, out_dim))
