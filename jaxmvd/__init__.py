"""jaxmvd: score-function and measure-valued policy gradients in an on-policy actor-critic.

>>> from jaxmvd import Config, train
>>> result = train(Config.paper("pendulum", "mvd"), jax.random.key(0))
>>> result.summary()["reward_mean"]
"""
from __future__ import annotations

import contextlib as _contextlib
import io as _io

with _contextlib.redirect_stdout(_io.StringIO()):  # brax -> mujoco prints on import
    import envs as _envs  # noqa: F401

from jaxmvd.config import Config
from jaxmvd.estimators import ESTIMATORS, gaussian_mean_grad, gaussian_std_grad
from jaxmvd.trainer import Result, check, train

__version__ = "0.1.0"
__all__ = ["Config", "Result", "train", "check", "gaussian_mean_grad", "gaussian_std_grad",
           "ESTIMATORS", "__version__"]
