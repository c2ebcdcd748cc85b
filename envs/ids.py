"""The env ids `envs.make` takes, without importing JAX: the built-in names (`NAMES`, each with
the module and class that implements it) and the adapters' "gymnax:ID" / "brax:ID" form."""
from __future__ import annotations

# name -> (module of envs/, class, preset of its `preset` classmethod or None)
BUILT_IN = {
    "pendulum": ("pendulum", "Pendulum", None), "Pendulum-v1": ("pendulum", "Pendulum", None),
    "pendulum-v0": ("pendulum", "PendulumV0", None),
    "Pendulum-v0": ("pendulum", "PendulumV0", None),
    "mountaincar": ("mountain_car", "MountainCar", None),
    "MountainCarContinuous-v0": ("mountain_car", "MountainCar", None),
    "lqr-1d": ("lqr", "LQR", "1d"), "lqr-4x2": ("lqr", "LQR", "4x2"),
}
NAMES = tuple(BUILT_IN)
PREFIXES = ("gymnax:", "brax:")
EXTRA = "pip install 'jaxmvd[envs]'"


def is_adapter_id(name) -> bool:
    return isinstance(name, str) and any(name.startswith(p) and len(name) > len(p)
                                         for p in PREFIXES)


def is_name(name) -> bool:
    """Whether `name` is one of NAMES or has the form "gymnax:ID" / "brax:ID" (the id itself
    is checked by `envs.make`, which imports the library)."""
    return name in BUILT_IN or is_adapter_id(name)


def check_name(name) -> None:
    """A one-line ValueError unless `is_name(name)`."""
    if not is_name(name):
        raise ValueError(f"unknown env {name!r}; allowed: {', '.join(NAMES)}, or gymnax:ID / "
                         "brax:ID with ID in gymnax.registered_envs / brax.envs "
                         f"(gymnax: {EXTRA})")


__all__ = ["BUILT_IN", "NAMES", "PREFIXES", "EXTRA", "is_adapter_id", "is_name", "check_name"]
