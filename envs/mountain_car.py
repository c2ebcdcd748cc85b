"""gymnasium's MountainCarContinuous-v0.

force = clip(a, -1, 1); velocity += force power - 0.0025 cos(3 position), clipped to +-max_speed;
position += velocity, clipped to [min_position, max_position]; at the left wall a negative velocity
is zeroed. Terminated when position >= goal_position and velocity >= goal_velocity;
reward = 100 on termination, minus 0.1 a^2 with the UNCLIPPED action.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from envs._base import ClassicControlEnv, params_dataclass


@params_dataclass
class MountainCarParams:
    min_position: float = -1.2
    max_position: float = 0.6
    max_speed: float = 0.07
    goal_position: float = 0.45
    goal_velocity: float = 0.0
    power: float = 0.0015
    min_action: float = -1.0
    max_action: float = 1.0


class MountainCar(ClassicControlEnv):
    """q = [position, velocity] = obs."""

    name = "mountaincar"
    params_cls = MountainCarParams
    positive_params = ("max_speed", "power")
    max_episode_steps = 999
    observation_low = np.array([-1.2, -0.07], np.float32)
    observation_high = np.array([0.6, 0.07], np.float32)
    action_low = -1.0
    action_high = 1.0

    @staticmethod
    def initial_q(params, rng):
        """position ~ U[-0.6, -0.4], velocity = 0."""
        position = jax.random.uniform(rng, (), jnp.float32, -0.6, -0.4)
        return jnp.stack([position, jnp.zeros((), jnp.float32)])

    @staticmethod
    def dynamics(p, q, a):
        position, velocity = q[0], q[1]
        force = jnp.clip(a, p.min_action, p.max_action)
        velocity = velocity + force * p.power - 0.0025 * jnp.cos(3 * position)
        velocity = jnp.clip(velocity, -p.max_speed, p.max_speed)
        position = jnp.clip(position + velocity, p.min_position, p.max_position)
        velocity = jnp.where((position == p.min_position) & (velocity < 0), 0.0, velocity)
        done = (position >= p.goal_position) & (velocity >= p.goal_velocity)
        reward = jnp.where(done, 100.0, 0.0) - 0.1 * a**2
        q_next = jnp.stack([position, velocity]).astype(q.dtype)
        return q_next, reward.astype(q.dtype), done.astype(q.dtype)

    @staticmethod
    def observe(q):
        return q
