"""What a parametrisation is: a named `(init, apply)` pair and its parameter count, with an
optional hand-written `(forward, pullback)` pair for algorithms that take the forward pass once
and pull back through it later (`jaxmvd.algorithms.a2c`: the rollout's step keeps what the
update's backward pass needs, so the update runs no second forward pass of the actor).

    forward(params, obs) -> (outputs, residuals): apply's outputs, and a pytree of arrays
    pullback(params, obs, residuals, g) -> d/dparams of sum_n g_n . outputs_n, for a batch:
      obs (N, obs_dim), residuals stacked over it (leading axis N, forward's of each
      observation), g (N, out_dim)

Both None where a parametrisation gives none: the algorithm then pulls back with `jax.vjp` of
apply over the batch, the same derivative. A module that gives them gives `residual_size(cfg,
obs_dim)` too, the floats of one observation's residuals (`jaxmvd.parametrisations.residual_size`,
the memory check's count).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable, Optional


@dataclasses.dataclass(frozen=True)
class Parametrisation:
    name: str
    init: Callable[[Any], Any]
    apply: Callable[[Any, Any], Any]
    num_params: int
    forward: Optional[Callable[[Any, Any], Any]] = None
    pullback: Optional[Callable[[Any, Any, Any, Any], Any]] = None


__all__ = ["Parametrisation"]
