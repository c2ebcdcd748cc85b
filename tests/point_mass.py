"""A D-dimensional point mass behind brax's `Env` interface, for the trainer's tests only.

Position x in [-1, 1]^D, action u in R^D: x' = clip(x + 0.1 clip(u, -1, 1), -1, 1), reward
-scale |x'|^2 (the best policy pushes to the origin), no termination. `scale` large makes
returns huge but finite (the divergence bound's test).
"""
from __future__ import annotations

import contextlib
import io

import jax
import jax.numpy as jnp
import numpy as np

with contextlib.redirect_stdout(io.StringIO()):
    from brax.envs.base import Env, State


class PointMass(Env):
    def __init__(self, dim: int = 2, scale: float = 1.0, length: int = 20):
        self.dim, self.scale, self.max_episode_steps = dim, float(scale), length
        self.observation_low = -np.ones(dim, np.float32)
        self.observation_high = np.ones(dim, np.float32)

    def reset(self, rng) -> State:
        x = jax.random.uniform(rng, (self.dim,), minval=-0.8, maxval=0.8)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=x, obs=x, reward=zero, done=zero)

    def step(self, state: State, action) -> State:
        u = jnp.clip(jnp.reshape(action, (self.dim,)), -1.0, 1.0)
        x = jnp.clip(state.pipeline_state + 0.1 * u, -1.0, 1.0)
        reward = -self.scale * jnp.sum(x**2)
        return state.replace(pipeline_state=x, obs=x, reward=reward.astype(jnp.float32),
                             done=jnp.zeros((), jnp.float32))

    @property
    def observation_size(self) -> int:
        return self.dim

    @property
    def action_size(self) -> int:
        return self.dim

    @property
    def backend(self) -> str:
        return "jax"

    def __hash__(self):
        return hash((PointMass, self.dim, self.scale, self.max_episode_steps))

    def __eq__(self, other):
        return isinstance(other, PointMass) and hash(self) == hash(other)
