""""mlp": a multilayer perceptron written out in a few lines: hidden layers of `hidden` units with
tanh or relu, LeCun-normal weights (variance 1 / fan-in), zero biases, and a zero output layer
(so the policy's mean and the critic start at 0, as the paper's linear ones do).

Written by hand rather than with flax or equinox: the parameters are a plain list of
(w, b) arrays, a pytree that `vmap`s over runs and `jax.vjp` differentiates with nothing else,
and `train` stays one pure jitted function; a library would add a module system for 10 lines.
`forward` and `pullback` (`jaxmvd.parametrisations.base`) are backpropagation written out, so
that a2c's update pulls back through the hidden layers its rollout computed.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxmvd.parametrisations.base import Parametrisation

# The Config fields it reads (`jaxmvd.parametrisations.check_fields`).
FIELDS = ("hidden", "activation")

_ACT = {"tanh": jnp.tanh, "relu": jax.nn.relu}
# g * act'(z) from h = act(z), written as JAX's own derivatives are (tanh: (g + g h)(1 - h);
# relu: g where z > 0, i.e. h > 0), so that `pullback` gives jax.vjp's numbers up to rounding
_GRAD = {"tanh": lambda g, h: (g + g * h) * (1.0 - h),
         "relu": lambda g, h: jnp.where(h > 0, g, jnp.zeros_like(g))}
ACTIVATIONS = tuple(_ACT)


def _sizes(obs_dim, out_dim, hidden) -> tuple:
    return (obs_dim,) + tuple(hidden) + (out_dim,)


def _count(sizes) -> int:
    """The weights and biases of the layers between `sizes`."""
    return int(sum((m + 1) * n for m, n in zip(sizes[:-1], sizes[1:])))


def num_params(cfg, obs_dim: int, out_dim: int) -> int:
    return _count(_sizes(obs_dim, out_dim, cfg.hidden))


def residual_size(cfg, obs_dim: int) -> int:
    """The floats `forward` keeps per observation: each hidden layer's output."""
    return int(sum(cfg.hidden))


def make(cfg, obs_dim, out_dim, low=None, high=None) -> Parametrisation:
    return make_mlp(obs_dim, out_dim, tuple(cfg.hidden), cfg.activation)


def make_mlp(obs_dim, out_dim, hidden, activation) -> Parametrisation:
    sizes = _sizes(obs_dim, out_dim, hidden)
    act, grad_act = _ACT[activation], _GRAD[activation]

    def init(key):
        keys = jax.random.split(key, len(sizes) - 1)
        layers = []
        for i, (k, m, n) in enumerate(zip(keys, sizes[:-1], sizes[1:])):
            last = i == len(sizes) - 2
            w = jnp.zeros((m, n)) if last else jax.random.normal(k, (m, n)) / jnp.sqrt(m)
            layers.append((w.astype(jnp.float32), jnp.zeros((n,), jnp.float32)))
        return layers

    def forward(layers, obs):
        """apply's outputs, and the residuals: each hidden layer's output h_l."""
        x, hs = obs, []
        for w, b in layers[:-1]:
            x = act(x @ w + b)
            hs.append(x)
        w, b = layers[-1]
        return x @ w + b, tuple(hs)

    def apply(layers, obs):
        return forward(layers, obs)[0]

    def pullback(layers, obs, hs, g):
        """Backpropagation over a batch, per layer from the last, with G_L = g and the layers'
        inputs x_0 = obs, x_l = h_l: dW_l = x_l^T G_l, db_l = sum_n G_l,
        G_{l-1} = act'(h_l) * (G_l W_l^T), act' from the layer's output (`_GRAD`)."""
        inputs = (obs,) + tuple(hs)
        grads = []
        for i in reversed(range(len(layers))):
            w, _ = layers[i]
            grads.append((inputs[i].T @ g, jnp.sum(g, axis=0)))
            if i:
                g = grad_act(g @ w.T, inputs[i])
        return grads[::-1]

    return Parametrisation("mlp", init, apply, _count(sizes), forward, pullback)
