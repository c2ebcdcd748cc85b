"""jaxmvd: score-function and measure-valued policy gradients in an on-policy actor-critic.

>>> from jaxmvd import Config, train, sweep
>>> result = train(Config.paper("pendulum", "mvd"), jax.random.key(0))
>>> result.summary()["reward_mean"]
>>> grid = sweep(Config.paper("pendulum", "mvd"), jax.random.key(0), actor_lr=[3e-5, 1e-4, 3e-4])
>>> grid.best()

`import jaxmvd` alone imports neither JAX nor brax: each public name below is imported from its
module when first used (PEP 562). Importing jaxmvd asks JAX for one CPU device per core
(`jaxmvd.backend.use_all_cores`: through the environment when JAX is not imported yet), unless
JAX has already started or a device count was chosen, and XLA's CPU backend to compile small
loops (an episode's steps) into one kernel each (`jaxmvd.backend.use_small_loop_kernels`).
"""
from __future__ import annotations

import importlib as _importlib
from importlib.util import find_spec as _find_spec

from jaxmvd import backend as _backend

_backend.use_all_cores()  # before anything starts JAX's backend
_backend.use_small_loop_kernels()

__version__ = "0.1.0"

# public name -> (module, its name there)
_EXPORTS = {
    "Config": ("jaxmvd.config", "Config"),
    "Result": ("jaxmvd.result", "Result"),
    "train": ("jaxmvd.trainer", "train"),
    "check": ("jaxmvd.trainer", "check"),
    "clear_compile_cache": ("jaxmvd.trainer", "clear_compile_cache"),
    "sweep": ("jaxmvd.sweeps", "sweep"),
    "SweepResult": ("jaxmvd.sweeps", "SweepResult"),
    "Runner": ("jaxmvd.algorithms", "Runner"),
    "register_algorithm": ("jaxmvd.algorithms", "register"),
    "enable_compilation_cache": ("jaxmvd.backend", "enable_compilation_cache"),
    "gaussian_mean_grad": ("jaxmvd.estimators", "gaussian_mean_grad"),
    "gaussian_std_grad": ("jaxmvd.estimators", "gaussian_std_grad"),
    "ESTIMATORS": ("jaxmvd.estimators", "ESTIMATORS"),
    "gradient_draws": ("jaxmvd.gradient_study", "gradient_draws"),
    "GradientDraws": ("jaxmvd.gradient_study", "GradientDraws"),
}

__all__ = ["Config", "Result", "train", "check", "sweep", "SweepResult", "Runner",
           "register_algorithm", "enable_compilation_cache", "clear_compile_cache",
           "gaussian_mean_grad", "gaussian_std_grad", "ESTIMATORS", "gradient_draws",
           "GradientDraws", "__version__"]


def __getattr__(name):
    """A public name (`_EXPORTS`), or a submodule (`jaxmvd.trainer`), imported on first use."""
    if name in _EXPORTS:
        module, attr = _EXPORTS[name]
        _backend.start_jax()   # JAX first, with the device count use_all_cores asked for
        value = getattr(_importlib.import_module(module), attr)
        globals()[name] = value   # the next lookup is a plain attribute
        return value
    if not name.startswith("_") and _find_spec(f"jaxmvd.{name}") is not None:
        return _importlib.import_module(f"jaxmvd.{name}")
    raise AttributeError(f"module 'jaxmvd' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
