"""One-line checks of a Config value (ValueError naming the value and what is allowed), shared by
`Config.validate` and the algorithms' own `validate`."""
from __future__ import annotations

import math
import sys


def is_tracer(value) -> bool:
    """Whether value is a JAX tracer (never, where JAX is not imported)."""
    jax = sys.modules.get("jax")
    return jax is not None and isinstance(value, jax.core.Tracer)


def check_int(name, value, lo):
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ValueError(f"{name}={value!r} must be an integer >= {lo}")


def check_real(name, value, lo=None, hi=None, lo_open=True):
    if is_tracer(value):
        return
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} must be a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{name}={value!r} must be finite")
    if lo is not None and (x <= lo if lo_open else x < lo):
        raise ValueError(f"{name}={value!r} must be {'>' if lo_open else '>='} {lo}")
    if hi is not None and x > hi:
        raise ValueError(f"{name}={value!r} must be <= {hi}")


def same_value(value, default) -> bool:
    """value equals default (numbers to 1e-6 relative; anything else by ==): whether a field
    was left at its default."""
    try:
        return math.isclose(float(value), float(default), rel_tol=1e-6)
    except (TypeError, ValueError):
        return value == default


__all__ = ["is_tracer", "check_int", "check_real", "same_value"]
