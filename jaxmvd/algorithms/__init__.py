"""The learning algorithms: per-run programs (`Runner`s, `base.py`) that `jaxmvd.trainer`'s
executor runs for every seed and repeat at once, and the registry from `Config.algorithm` to
them.

- "ac": the paper's one-sample online actor-critic, Algorithms 1 and 2: `general_ac.GeneralAC`
  for any parametrisation (`jaxmvd.parametrisations`), optax optimiser and action dimension,
  which hands a config on its factorised fast path (RBF features, SGD, one action;
  `jaxmvd.spec.uses_fast_path`) to `fast_ac.FastAC` (`Runner.variant`).
- "a2c": the batched advantage actor-critic (`a2c.A2C`).

What GeneralAC and A2C share (nets, Q-hat, the probe, the evaluation, the exact gradient) is in
`shared.py`. Every algorithm takes its actor's gradient from the estimator registry
(`jaxmvd.estimators`). To add an algorithm: write a `Runner` subclass and `register` it (no
file of jaxmvd/ changes; tests/reinforce_algorithm.py is an example).
"""
from __future__ import annotations

from jaxmvd.algorithms.a2c import A2C
from jaxmvd.algorithms.base import MemoryPart, Runner, fields_of_others, get, names, register
from jaxmvd.algorithms.fast_ac import FastAC
from jaxmvd.algorithms.general_ac import GeneralAC
from jaxmvd.fields import check_built_in
from jaxmvd.spec import env_spec

register("ac", GeneralAC)
register("a2c", A2C)
check_built_in("algorithm", names())


def make_runner(cfg, env) -> Runner:
    """The runner of cfg on env: the registered class of cfg.algorithm, or the variant it
    names for them (`Runner.variant`: "ac" takes `FastAC` on the fast path), built with the
    env's spec."""
    cls = runner_class(cfg, env)
    return cls(cfg, env, env_spec(env, cfg))


def runner_class(cfg, env) -> type:
    """The Runner class that runs cfg on env (`make_runner`'s, unbuilt)."""
    return get(cfg.algorithm).variant(cfg, env)


def check_memory(cfg, env, max_weight_bytes: int) -> None:
    """`jaxmvd.spec.RunMemoryError` where cfg's runs hold more than max_weight_bytes
    (`Runner.check_memory`: what the algorithm holds per run, not only its weights)."""
    runner_class(cfg, env).check_memory(cfg, env, max_weight_bytes)


__all__ = ["Runner", "FastAC", "GeneralAC", "A2C", "register", "get", "names", "make_runner",
           "runner_class", "check_memory", "MemoryPart", "fields_of_others"]
