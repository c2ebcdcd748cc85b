"""Pure-functional JAX classic-control environments behind brax's `Env` interface.

>>> import envs
>>> env = envs.make("pendulum")          # gymnasium's Pendulum-v1
>>> state = env.reset_to(jnp.array([3.0, 0.0]))
>>> state = env.step(state, jnp.array([1.0]))
>>> envs.make("lqr-4x2").exact_gradient(K, b, sigma, 0.99)   # envs/lqr.py
>>> envs.make("gymnax:Reacher-misc")     # any gymnax or brax id: envs/adapters.py

`import envs` imports neither JAX nor brax: the names (`NAMES`, `is_name`, `check_name`) come
from `envs.ids`; the classes and `make` load the environments' modules on first use, which then
registers the built-in ones with brax as "jaxmvd/<name>". This package knows nothing of the
trainer.
"""
from __future__ import annotations

import contextlib
import functools
import importlib
import io

from envs.ids import BUILT_IN, EXTRA, NAMES, PREFIXES, check_name, is_adapter_id, is_name

# public class -> its module of envs/
_CLASSES = {"Env": "_base", "State": "_base", "ClassicControlEnv": "_base", "LQR": "lqr",
            "MountainCar": "mountain_car", "MountainCarParams": "mountain_car",
            "Pendulum": "pendulum", "PendulumParams": "pendulum", "PendulumV0": "pendulum"}
_SUBMODULES = ("adapters", "lqr", "mountain_car", "pendulum")


@functools.cache
def _registry() -> dict:
    """name -> the factory of NAMES' envs, their modules imported (brax's print on import kept
    off stdout), each registered with brax as "jaxmvd/<name>"."""
    with contextlib.redirect_stdout(io.StringIO()):   # brax -> mujoco prints on import
        from brax import envs as brax_envs
    registry = {}
    for name, (module, cls_name, preset) in BUILT_IN.items():
        cls = getattr(importlib.import_module(f"envs.{module}"), cls_name)
        registry[name] = cls if preset is None else functools.partial(cls.preset, preset)
        brax_envs.register_environment(f"jaxmvd/{name}", cls)
    return registry


def make(name: str, **params):
    """The environment registered as `name`, with its parameters (physical constants, LQR
    matrices, gymnax EnvParams fields, brax constructor arguments) overridden by `params`."""
    registry = _registry()
    if is_adapter_id(name):
        from envs import adapters
        return adapters.make(name, **params)
    if name not in registry:
        raise ValueError(f"unknown environment {name!r}; valid names: {', '.join(NAMES)}, or "
                         f"gymnax:ID / brax:ID (gymnax: {EXTRA})")
    return registry[name](**params)


def __getattr__(name):
    if name in _CLASSES or name in _SUBMODULES:
        _registry()
        module = importlib.import_module(f"envs.{_CLASSES.get(name, name)}")
        value = module if name in _SUBMODULES else getattr(module, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'envs' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))


__all__ = ["make", "NAMES", "PREFIXES", "is_name", "check_name", "LQR", "Env", "State",
           "ClassicControlEnv", "Pendulum", "PendulumV0", "PendulumParams", "MountainCar",
           "MountainCarParams"]
