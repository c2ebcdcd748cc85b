""""quadratic": outputs linear in phi(s) = (s_i s_j for i <= j, s, 1), weights
(n (n + 1) / 2 + n + 1, out_dim) starting at zero. A critic that can hold the value of a linear
Gaussian policy on an LQR exactly: V_t(x) = x'P x + p'x + c is phi(x)'w with w = (P_ii on the
diagonal, 2 P_ij off it; p; c) (envs/lqr.py; one t per critic: the value depends on the time
left, which this critic does not see without critic_time).

With the time left (`Config.critic_time`: tau = (T - t) / T is the input's last coordinate) the
features are phi(x) tau^k, k = 0..TIME_DEGREE: V_t's P_t, p_t and c_t as polynomials of degree 3
in the time left. A quadratic of the input with tau appended (x_i x_j, x_i tau, tau^2, ...) has
no x_i x_j tau term, and V_t's curvature P_t changes with t: on lqr-4x2 at K = 0, sigma = 0.5 the
least-squares fit of the exact V_t over 200 episodes' states has relative RMS error 0.50 on
fresh states with that appended input, 0.20 / 0.055 / 0.011 with degree 1 / 2 / 3 in tau, 0.15 /
0.020 / 0.016 / 0.003 at K = K*/2, sigma = 0.3 (the fit of the exact values, not what TD learns;
`tests/test_lqr_exact.py` checks the first two).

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


# the degree of the polynomial in the time left (critic_time): see the module's docstring
TIME_DEGREE = 3


def num_features(obs_dim: int, timed: bool = False) -> int:
    """Features of an input of obs_dim coordinates (the last the time left where `timed`)."""
    if timed:
        return num_features(obs_dim - 1) * (TIME_DEGREE + 1)
    return obs_dim * (obs_dim + 1) // 2 + obs_dim + 1


def _timed(cfg) -> bool:
    return bool(getattr(cfg, "critic_time", False))


def num_params(cfg, obs_dim: int, out_dim: int) -> int:
    return num_features(obs_dim, _timed(cfg)) * out_dim


def make(cfg, obs_dim, out_dim, low=None, high=None) -> Parametrisation:
    return make_quadratic(obs_dim, out_dim, _timed(cfg))


def make_quadratic(obs_dim, out_dim, timed: bool = False) -> Parametrisation:
    """The quadratic critic of an input of obs_dim coordinates; `timed`: its last is the time
    left tau, and the features phi(x) tau^k (k = 0..TIME_DEGREE) of the others, x."""
    n = obs_dim - 1 if timed else obs_dim
    rows, cols = np.triu_indices(n)       # (0, 0), (0, 1), ..., (n-1, n-1)
    size = num_features(obs_dim, timed)

    def init(key):
        return jnp.zeros((size, out_dim), jnp.float32)

    def phi(x):
        ones = jnp.ones(x.shape[:-1] + (1,), x.dtype)
        return jnp.concatenate([x[..., rows] * x[..., cols], x, ones], axis=-1)

    def features(obs):
        if not timed:
            return phi(obs)
        q, tau = phi(obs[..., :n]), obs[..., n:]
        return jnp.concatenate([q * tau**k for k in range(TIME_DEGREE + 1)], axis=-1)

    def apply(w, obs):
        return features(obs) @ w

    return Parametrisation("quadratic", init, apply, size * out_dim)
