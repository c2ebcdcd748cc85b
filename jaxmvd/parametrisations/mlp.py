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

from jaxmvd.parametrisations.base import Parametrisation

# The Config fields it reads (`jaxmvd.parametrisations.check_fields`).
FIELDS = ("hidden", "activation")

_ACT = {"tanh": jnp.tanh, "relu": jax.nn.relu}
ACTIVATIONS = tuple(_ACT)


def _sizes(obs_dim, out_dim, hidden) -> tuple:
    return (obs_dim,) + tuple(hidden) + (out_dim,)


def _count(sizes) -> int:
    """The weights and biases of the layers between `sizes`."""
    return int(sum((m + 1) * n for m, n in zip(sizes[:-1], sizes[1:])))


def num_params(cfg, obs_dim: int, out_dim: int) -> int:
    return _count(_sizes(obs_dim, out_dim, cfg.hidden))


def make(cfg, obs_dim, out_dim, low=None, high=None) -> Parametrisation:
    return make_mlp(obs_dim, out_dim, tuple(cfg.hidden), cfg.activation)


def make_mlp(obs_dim, out_dim, hidden, activation) -> Parametrisation:
    sizes = _sizes(obs_dim, out_dim, hidden)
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

    return Parametrisation("mlp", init, apply, _count(sizes))
