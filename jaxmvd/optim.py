"""The optimisers: optax's transformations without their learning rate, and the one ascent step
every algorithm takes with them.

`optax.identity` for sgd, `scale_by_adam`, `scale_by_rms`, after `clip_by_global_norm
(max_grad_norm)` where it is set; the learning rate (a Config leaf, one per lane in a sweep)
scales their output, so sgd is exactly w <- w + lr * gradient.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import optax

from jaxmvd.fields import check_built_in

# name -> (the transformation's constructor, its state's floats per parameter: the memory check)
REGISTRY = {"sgd": (optax.identity, 0), "adam": (optax.scale_by_adam, 2),
            "rmsprop": (optax.scale_by_rms, 1)}
STATE_PER_PARAM = {name: per for name, (_, per) in REGISTRY.items()}
check_built_in("optimizer", REGISTRY)


def names() -> tuple:
    """The optimisers' names, in registration order."""
    return tuple(REGISTRY)


def transform(name: str, max_grad_norm) -> optax.GradientTransformation:
    """The optimiser `name` without its learning rate, after clipping where max_grad_norm is set."""
    base = REGISTRY[name][0]()
    if max_grad_norm is None:
        return base
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), base)


def ascend(tx, lr, params, state, ascent):
    """One optimiser step up `ascent` (optax minimises, so it sees -ascent): params - lr * u."""
    updates, state = tx.update(jax.tree.map(jnp.negative, ascent), state, params)
    return jax.tree.map(lambda p, u: p - lr * u, params, updates), state


__all__ = ["REGISTRY", "STATE_PER_PARAM", "names", "transform", "ascend"]
