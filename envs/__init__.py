"""Pure-functional JAX classic-control environments behind brax's `Env` interface.

>>> import envs
>>> env = envs.make("pendulum")          # gymnasium's Pendulum-v1
>>> state = env.reset_to(jnp.array([3.0, 0.0]))
>>> state = env.step(state, jnp.array([1.0]))

This package knows nothing of the trainer.
"""
from __future__ import annotations

import functools

from envs._base import ClassicControlEnv, Env, State
from envs.lqr import LQR
from envs.mountain_car import MountainCar, MountainCarParams
from envs.pendulum import Pendulum, PendulumParams, PendulumV0

_REGISTRY = {
    "pendulum": Pendulum, "Pendulum-v1": Pendulum,
    "pendulum-v0": PendulumV0, "Pendulum-v0": PendulumV0,
    "mountaincar": MountainCar, "MountainCarContinuous-v0": MountainCar,
    "lqr-1d": functools.partial(LQR.preset, "1d"), "lqr-4x2": functools.partial(LQR.preset, "4x2"),
}
NAMES = tuple(_REGISTRY)


def make(name: str, **params) -> ClassicControlEnv:
    """The environment registered as `name`, with physical constants overridden by `params`."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown environment {name!r}; valid names: {', '.join(NAMES)}")
    return _REGISTRY[name](**params)


def _register_with_brax() -> None:
    from brax import envs as brax_envs
    for name, cls in _REGISTRY.items():
        brax_envs.register_environment(f"jaxmvd/{name}", cls)


_register_with_brax()

__all__ = ["make", "NAMES", "Env", "State", "ClassicControlEnv", "Pendulum", "PendulumV0",
           "PendulumParams", "MountainCar", "MountainCarParams"]
