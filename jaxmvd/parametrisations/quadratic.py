""""quadratic": outputs linear in phi(s) = (s_i s_j for i <= j, s, 1), weights
(n (n + 1) / 2 + n + 1, out_dim) starting at zero. A critic that can hold the value of a linear
Gaussian policy on an LQR exactly: V_t(x) = x'P x + p'x + c is phi(x)'w with w = (P_ii on the
diagonal, 2 P_ij off it; p; c) (envs/lqr.py; one t per critic: the value depends on the time
left, which this critic does not see).

The critic only: `check` refuses it for the policy. The policy's class on the LQR is the linear
one, which contains the optimum (the Riccati gains are linear in x) and is the one whose exact
gradient is known; a mean quadratic in s adds only features the optimum does not use, and its
action grows as |s|^2 on an open-loop unstable system. Elsewhere "rbf" and "mlp" are the
non-linear policies.
"""
from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxmvd.parametrisations.base import Parametrisation

# the policy may not use it (`jaxmvd.parametrisations.check`)
FOR_POLICY = False


def num_features(obs_dim: int) -> int:
    return obs_dim * (obs_dim + 1) // 2 + obs_dim + 1


def num_params(cfg, obs_dim: int, out_dim: int) -> int:
    return num_features(obs_dim) * out_dim


def make(cfg, obs_dim, out_dim, low=None, high=None) -> Parametrisation:
    return make_quadratic(obs_dim, out_dim)


def make_quadratic(obs_dim, out_dim) -> Parametrisation:
    rows, cols = np.triu_indices(obs_dim)       # (0, 0), (0, 1), ..., (n-1, n-1)

    def init(key):
        return jnp.zeros((num_features(obs_dim), out_dim), jnp.float32)

    def features(obs):
        ones = jnp.ones(obs.shape[:-1] + (1,), obs.dtype)
        return jnp.concatenate([obs[..., rows] * obs[..., cols], obs, ones], axis=-1)

    def apply(w, obs):
        return features(obs) @ w

    return Parametrisation("quadratic", init, apply, num_features(obs_dim) * out_dim)
