"""Parametrisations of the policy's mean and of the critic: `(init, apply)` pairs.

    init(key) -> params (a pytree of float32 arrays; vmappable, one per run)
    apply(params, obs) -> outputs, shape (out_dim,)

`make(name, cfg, obs_dim, out_dim, low, high)` builds one: "rbf" (the paper's: linear in the
full RBF grid of `jaxmvd.features`, weights starting at zero), "linear" (weights on the raw
observation plus a bias, zero at the start), "mlp" (`Config.hidden` layers, `Config.activation`,
hand-written in `mlp.py`), "quadratic" (the critic's only: linear in s_i s_j, s and 1,
`quadratic.py`). The general actor-critic (`jaxmvd.algorithms.general_ac`)
differentiates apply with `jax.vjp`, whatever it computes. `REGISTRY` is the one list of them:
each module gives `make(cfg, obs_dim, out_dim, low, high)` and `num_params(cfg, obs_dim,
out_dim)` (the count the memory check uses and the built one reports).
"""
from __future__ import annotations

from jaxmvd.parametrisations import linear, mlp, quadratic, rbf
from jaxmvd.parametrisations.base import Parametrisation
from jaxmvd.parametrisations.mlp import ACTIVATIONS

REGISTRY = {"rbf": rbf, "linear": linear, "mlp": mlp, "quadratic": quadratic}
# "rbf" holds rbf_per_dim ** obs_dim weights per output; beyond this many it is refused.
MAX_RBF_FEATURES = 10**6


def names() -> tuple:
    """The parametrisations' names, in registration order."""
    return tuple(REGISTRY)


def _module(name: str):
    if name not in REGISTRY:
        raise ValueError(f"unknown parametrisation {name!r}; allowed: {', '.join(names())}")
    return REGISTRY[name]


def check(name: str, what: str, cfg, obs_dim: int, low, high) -> None:
    """One-line ValueError for a parametrisation `name` (of the `what`: "policy" or "critic")
    that cannot be built for this config and observation."""
    if name not in REGISTRY:
        raise ValueError(f"{what}={name!r} is unknown; allowed: {', '.join(names())}")
    if what == "policy" and not getattr(REGISTRY[name], "FOR_POLICY", True):
        raise ValueError(f"policy={name!r} is a critic's parametrisation (see "
                         f"jaxmvd/parametrisations/{name}.py): use "
                         + ", ".join(repr(n) for n in names()
                                     if getattr(REGISTRY[n], "FOR_POLICY", True)))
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
    return _module(name).make(cfg, obs_dim, out_dim, low, high)


def num_params(name: str, cfg, obs_dim: int, out_dim: int) -> int:
    """Parameters of one run's `name` parametrisation (the memory check counts them)."""
    return _module(name).num_params(cfg, obs_dim, out_dim)


__all__ = ["REGISTRY", "ACTIVATIONS", "MAX_RBF_FEATURES", "Parametrisation", "names", "make",
           "check", "num_params"]
