"""Parametrisations of the policy's mean and of the critic: `(init, apply)` pairs.

    init(key) -> params (a pytree of float32 arrays; vmappable, one per run)
    apply(params, obs) -> outputs, shape (out_dim,)

`make(name, cfg, obs_dim, out_dim, low, high)` builds one: "rbf" (the paper's: linear in the
full RBF grid of `jaxmvd.features`, weights starting at zero), "linear" (weights on the raw
observation plus a bias, zero at the start), "mlp" (`Config.hidden` layers, `Config.activation`,
hand-written in `mlp.py`), "quadratic" (the critic's only: linear in s_i s_j, s and 1,
`quadratic.py`). The general actor-critic (`jaxmvd.algorithms.general_ac`)
differentiates apply with `jax.vjp`, whatever it computes; a parametrisation may also give a
hand-written `(forward, pullback)` pair (`base.py`; the MLP does, and a2c's update pulls back
through its rollout's forward pass with it). `REGISTRY` is the one list of them:
each module gives `make(cfg, obs_dim, out_dim, low, high)` and `num_params(cfg, obs_dim,
out_dim)` (the count the memory check uses and the built one reports), and a module that reads
Config fields of its own lists them as `FIELDS` (rbf: rbf_per_dim, rbf_width; mlp: hidden,
activation): `check_fields` refuses them away from their defaults where neither the policy nor
the critic uses that parametrisation.
"""
from __future__ import annotations

import dataclasses

import jax

from jaxmvd.checks import same_value
from jaxmvd.fields import check_built_in

from jaxmvd.parametrisations import linear, mlp, quadratic, rbf
from jaxmvd.parametrisations.base import Parametrisation
from jaxmvd.parametrisations.mlp import ACTIVATIONS

REGISTRY = {"rbf": rbf, "linear": linear, "mlp": mlp, "quadratic": quadratic}
check_built_in("parametrisation", REGISTRY)
check_built_in("activation", ACTIVATIONS)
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


def check_fields(cfg) -> None:
    """One-line ValueError for a parametrisation's own field (its module's `FIELDS`) set away
    from its default where neither cfg.policy nor cfg.critic is that parametrisation: it would
    do nothing (e.g. hidden=(3,) with policy='linear')."""
    used = {cfg.policy, cfg.critic}
    defaults = {f.name: f.default for f in dataclasses.fields(cfg)}
    for name, module in REGISTRY.items():
        if name in used:
            continue
        for field in getattr(module, "FIELDS", ()):
            value, default = getattr(cfg, field), defaults[field]
            if not isinstance(value, jax.core.Tracer) and not same_value(value, default):
                raise ValueError(f"{field}={value!r} applies to policy or critic {name!r} only "
                                 f"(here policy={cfg.policy!r}, critic={cfg.critic!r}); leave "
                                 f"it at {default!r}")


def make(name: str, cfg, obs_dim: int, out_dim: int, low=None, high=None) -> Parametrisation:
    return _module(name).make(cfg, obs_dim, out_dim, low, high)


def num_params(name: str, cfg, obs_dim: int, out_dim: int) -> int:
    """Parameters of one run's `name` parametrisation (the memory check counts them)."""
    return _module(name).num_params(cfg, obs_dim, out_dim)


def residual_size(name: str, cfg, obs_dim: int) -> int:
    """The floats one observation's residuals hold where `name` gives a `(forward, pullback)`
    pair (`jaxmvd.parametrisations.base`), else 0."""
    size = getattr(_module(name), "residual_size", None)
    return 0 if size is None else int(size(cfg, obs_dim))


__all__ = ["REGISTRY", "ACTIVATIONS", "MAX_RBF_FEATURES", "Parametrisation", "names", "make",
           "check", "check_fields", "num_params", "residual_size"]
