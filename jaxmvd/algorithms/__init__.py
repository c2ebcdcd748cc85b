"""The learning algorithms: per-run programs that `jaxmvd.trainer`'s executor runs for every seed
and repeat at once.

- `ac.py`: the paper's one-sample online actor-critic, Algorithms 1 and 2 (`algorithm="ac"`),
  on its factorised fast path (RBF features, SGD, one action).
- `ac_general.py`: the same algorithm for any parametrisation (`jaxmvd.parametrisations`), optax
  optimiser and action dimension, through `jax.vjp`.
- `a2c.py`: the batched advantage actor-critic (`algorithm="a2c"`).

Every one is a class with the executor's interface (`initial_carry`, `epoch`, `chunk` /
`grouped_chunk`, `weights`, `feature_count`, the env spec `low`, `high`, `length`), and takes its
actor's gradient from the estimator registry (`jaxmvd.estimators`). To add an algorithm: write
its module and add it to `make_runner` (and its name to `config.ALGORITHMS`).
"""
from __future__ import annotations


def make_runner(cfg, env):
    """The per-run program for cfg on env: `ac._Run` (the fast path), `ac_general.GeneralRun`
    (algorithm "ac" on the general path) or `a2c.A2CRun` (algorithm "a2c")."""
    from jaxmvd.trainer import _env_spec, uses_general_path
    if cfg.algorithm == "a2c":
        from jaxmvd.algorithms.a2c import A2CRun
        return A2CRun(cfg, env, _env_spec(env, cfg))
    if uses_general_path(cfg, env):
        from jaxmvd.algorithms.ac_general import GeneralRun
        return GeneralRun(cfg, env, _env_spec(env, cfg))
    from jaxmvd.algorithms.ac import _Run
    return _Run(cfg, env)


__all__ = ["make_runner"]
