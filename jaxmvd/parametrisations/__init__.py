"""Parametrisations of the policy's mean and of the critic: `(init, apply)` pairs.

    init(key) -> params (a pytree of float32 arrays; vmappable, one per run)
    apply(params, obs) -> outputs, shape (out_dim,)

`make(name, cfg, obs_dim, out_dim, low, high)` builds one: "rbf" (the paper's: linear in the
full RBF grid of `jaxmvd.features`, weights starting at zero), "linear" (weights on the raw
observation plus a bias, zero at the start), "mlp" (`Config.hidden` layers, `Config.activation`,
hand-written in `mlp.py`), "quadratic" (the critic's only: linear in s s', s and 1,
`quadratic.py`). The general actor-critic step (`jaxmvd.algorithms.ac_general`) differentiates
apply with `jax.vjp`, whatever it computes.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable

from jaxmvd.config import ACTIVATIONS, PARAMETRISATIONS

# "rbf" holds rbf_per_dim ** obs_dim weights per output; beyond this many it is refused.
MAX_RBF_FEATURES = 10**6
# "quadratic" (quadratic.py) beside config.PARAMETRISATIONS, which may not list it yet.
NAMES = tuple(dict.fromkeys(PARAMETRISATIONS + ("quadratic",)))


@dataclasses.dataclass(frozen=True)
class Parametrisation:
    name: str
    init: Callable[[Any], Any]
    apply: Callable[[Any, Any], Any]
    num_params: int


def check(name: str, what: str, cfg, obs_dim: int, low, high) -> None:
    """One-line ValueError for a parametrisation `name` (of the `what`: "policy" or "critic")
    that cannot be built for this config and observation."""
    if name not in NAMES:
        raise ValueError(f"{what}={name!r} is unknown; allowed: {', '.join(NAMES)}")
    if name == "quadratic" and what == "policy":
        raise ValueError("policy='quadratic' is a critic's parametrisation (see "
                         "jaxmvd/parametrisations/quadratic.py): use 'linear', 'mlp' or 'rbf'")
    if name == "rbf":
        if low is None or high is None:
            raise ValueError(f"{what}='rbf' needs finite observation bounds (observation_low/"
                             "observation_high), which this env has not: use 'linear' or 'mlp'")
        features = cfg.rbf_per_dim ** obs_dim
        if features > MAX_RBF_FEATURES:
            raise ValueError(f"{what}='rbf' on a {obs_dim}-dimensional observation has "
                             f"rbf_per_dim ** {obs_dim} = {features} features, over "
                             f"{MAX_RBF_FEATURES}: use 'linear' or 'mlp'")


def make(name: str, cfg, obs_dim: int, out_dim: int, low=None, high=None) -> Parametrisation:
    if name == "rbf":
        from jaxmvd.parametrisations.rbf import make_rbf
        return make_rbf(cfg, out_dim, low, high)
    if name == "linear":
        from jaxmvd.parametrisations.linear import make_linear
        return make_linear(obs_dim, out_dim)
    if name == "mlp":
        from jaxmvd.parametrisations.mlp import make_mlp
        return make_mlp(obs_dim, out_dim, tuple(cfg.hidden), cfg.activation)
    if name == "quadratic":
        from jaxmvd.parametrisations.quadratic import make_quadratic
        return make_quadratic(obs_dim, out_dim)
    raise ValueError(f"unknown parametrisation {name!r}; allowed: {', '.join(NAMES)}")


def num_params(name: str, cfg, obs_dim: int, out_dim: int) -> int:
    """Parameters of one run's `name` parametrisation (the memory check counts them)."""
    if name == "rbf":
        return cfg.rbf_per_dim ** obs_dim * out_dim
    if name == "linear":
        return (obs_dim + 1) * out_dim
    if name == "quadratic":
        return (obs_dim * (obs_dim + 1) // 2 + obs_dim + 1) * out_dim
    sizes = (obs_dim,) + tuple(cfg.hidden) + (out_dim,)
    return int(sum((m + 1) * n for m, n in zip(sizes[:-1], sizes[1:])))


__all__ = ["PARAMETRISATIONS", "NAMES", "ACTIVATIONS", "MAX_RBF_FEATURES", "Parametrisation",
           "make", "check", "num_params"]
