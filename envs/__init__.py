"""Pure-functional JAX classic-control environments behind brax's `Env` interface.

>>> import envs
>>> env = envs.make("pendulum")          # gymnasium's Pendulum-v1
>>> state = env.reset_to(jnp.array([3.0, 0.0]))
>>> state = env.step(state, jnp.array([1.0]))
>>> envs.make("lqr-4x2").exact_gradient(K, b, sigma, 0.99)   # envs/lqr.py
>>> envs.make("gymnax:Reacher-misc")     # any gymnax or brax id: envs/adapters.py

This package knows nothing of the trainer.
"""
from __future__ import annotations

import functools

from envs import adapters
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
# Besides NAMES: "gymnax:ID" and "brax:ID" for any id those libraries register (envs/adapters.py).
PREFIXES = adapters.PREFIXES


def is_name(name) -> bool:
    """Whether `name` is one of NAMES or has the form "gymnax:ID" / "brax:ID" (the id itself
    is checked by `make`, which imports the library)."""
    return name in _REGISTRY or adapters.is_adapter_id(name)


def check_name(name) -> None:
    """A one-line ValueError unless `is_name(name)`."""
    if not is_name(name):
        raise ValueError(f"unknown env {name!r}; allowed: {', '.join(NAMES)}, or gymnax:ID / "
                         "brax:ID with ID in gymnax.registered_envs / brax.envs "
                         f"(gymnax: {adapters.EXTRA})")


def make(name: str, **params) -> Env:
    """The environment registered as `name`, with its parameters (physical constants, LQR
    matrices, gymnax EnvParams fields, brax constructor arguments) overridden by `params`."""
    if adapters.is_adapter_id(name):
        return adapters.make(name, **params)
    if name not in _REGISTRY:
        raise ValueError(f"unknown environment {name!r}; valid names: {', '.join(NAMES)}, or "
                         f"gymnax:ID / brax:ID (gymnax: {adapters.EXTRA})")
    return _REGISTRY[name](**params)


def _register_with_brax() -> None:
    from brax import envs as brax_envs
    for name, cls in _REGISTRY.items():
        brax_envs.register_environment(f"jaxmvd/{name}", cls)


_register_with_brax()

__all__ = ["make", "NAMES", "PREFIXES", "is_name", "check_name", "LQR", "Env", "State",
           "ClassicControlEnv", "Pendulum", "PendulumV0", "PendulumParams", "MountainCar",
           "MountainCarParams"]
