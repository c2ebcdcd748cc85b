""""mlp": a multilayer perceptron written out in a few lines: hidden layers of `hidden` units with
tanh or relu, LeCun-normal weights (variance 1 / fan-in), zero biases, and a zero output layer
(so the policy's mean and the critic start at 0, as the paper's linear ones do).

Written by hand rather than with flax or equinox: the parameters are a plain list of
(w, b) arrays, a pytree that `vmap`s over runs and `jax.vjp` differentiates with nothing else,
and `train` stays one pure jitted function; a library would add a module system for 10 lines.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxmvd.parametrisations import Parametrisation

_ACT = {"tanh": jnp.tanh, "relu": jax.nn.relu}


def make_mlp(obs_dim, out_dim, hidden, activation) -> Parametrisation:
    sizes = (obs_dim,) + tuple(hidden) + (out_dim,)
    act = _ACT[activation]

    def init(key):
        keys = jax.random.split(key, len(sizes) - 1)
        layers = []
        for i, (k, m, n) in enumerate(zip(keys, sizes[:-1], sizes[1:])):
            last = i == len(sizes) - 2
            w = jnp.zeros((m, n)) if last else jax.random.normal(k, (m, n)) / jnp.sqrt(m)
            layers.append((w.astype(jnp.float32), jnp.zeros((n,), jnp.float32)))
        return layers

    def apply(layers, obs):
        x = obs
        for w, b in layers[:-1]:
            x = act(x @ w + b)
        w, b = layers[-1]
        return x @ w + b

    n = sum((m + 1) * k for m, k in zip(sizes[:-1], sizes[1:]))
    return Parametrisation("mlp", init, apply, int(n))
