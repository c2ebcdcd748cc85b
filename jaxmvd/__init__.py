"""jaxmvd: score-function and measure-valued policy gradients in an on-policy actor-critic.

>>> from jaxmvd import Config, train, sweep
>>> result = train(Config.paper("pendulum", "mvd"), jax.random.key(0))
>>> result.summary()["reward_mean"]
>>> grid = sweep(Config.paper("pendulum", "mvd"), jax.random.key(0), actor_lr=[3e-5, 1e-4, 3e-4])
>>> grid.best()

Importing jaxmvd asks JAX for one CPU device per core (`jaxmvd.backend.use_all_cores`), unless
JAX has already started or a device count was chosen.
"""
from __future__ import annotations

import contextlib as _contextlib
import io as _io

from jaxmvd import backend as _backend

_backend.use_all_cores()  # before anything starts JAX's backend

with _contextlib.redirect_stdout(_io.StringIO()):  # brax -> mujoco prints on import
    import envs as _envs  # noqa: F401,E402

from jaxmvd.algorithms import Runner  # noqa: E402
from jaxmvd.algorithms import register as register_algorithm  # noqa: E402
from jaxmvd.backend import enable_compilation_cache  # noqa: E402
from jaxmvd.config import Config  # noqa: E402
from jaxmvd.estimators import ESTIMATORS, gaussian_mean_grad, gaussian_std_grad  # noqa: E402,E501
from jaxmvd.gradient_study import GradientDraws, gradient_draws  # noqa: E402
from jaxmvd.result import Result  # noqa: E402
from jaxmvd.sweeps import SweepResult, sweep  # noqa: E402
from jaxmvd.trainer import check, clear_compile_cache, train  # noqa: E402

__version__ = "0.1.0"
__all__ = ["Config", "Result", "train", "check", "sweep", "SweepResult", "Runner",
           "register_algorithm", "enable_compilation_cache", "clear_compile_cache",
           "gaussian_mean_grad", "gaussian_std_grad", "ESTIMATORS", "gradient_draws",
           "GradientDraws", "__version__"]
