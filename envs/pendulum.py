"""Pendulum, as gymnasium's Pendulum-v1 and gym's Pendulum-v0 (the paper's).

cost = angle_normalize(th)^2 + 0.1 thdot^2 + 0.001 u^2 with u clipped to [-max_torque, max_torque].
v1: newthdot = thdot + (3g/(2l) sin th + 3/(m l^2) u) dt, clipped, then newth = th + newthdot dt.
v0: newthdot = thdot + (-3g/(2l) sin(th + pi) + 3/(m l^2) u) dt, newth = th + newthdot dt with the
    UNCLIPPED velocity, then the velocity is clipped.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from envs._base import ClassicControlEnv, params_dataclass


@params_dataclass
class PendulumParams:
    max_speed: float = 8.0
    max_torque: float = 2.0
    dt: float = 0.05
    g: float = 10.0
    m: float = 1.0
    l: float = 1.0


def angle_normalize(x):
    """((x + pi) mod 2 pi) - pi, with floor division (NumPy's %): XLA's remainder is a scalar
    fmod call on the CPU; floor vectorises (measured: 27M -> 31M Pendulum steps/s at 10 000 envs)."""
    return x - 2 * jnp.pi * jnp.floor((x + jnp.pi) / (2 * jnp.pi))


class Pendulum(ClassicControlEnv):
    """gymnasium's Pendulum-v1: q = [theta, theta_dot], obs = [cos theta, sin theta, theta_dot]."""

    name = "pendulum"
    params_cls = PendulumParams
    positive_params = ("max_speed", "max_torque", "dt", "m", "l")
    max_episode_steps = 200
    terminates_early = False
    observation_low = np.array([-1.0, -1.0, -8.0], np.float32)
    observation_high = np.array([1.0, 1.0, 8.0], np.float32)
    action_low = -2.0
    action_high = 2.0
    clip_before_integrating = True

    @staticmethod
    def initial_q(params, rng):
        """th ~ U[-pi, pi], thdot ~ U[-1, 1]."""
        high = jnp.array([jnp.pi, 1.0], jnp.float32)
        return jax.random.uniform(rng, (2,), jnp.float32, -high, high)

    @classmethod
    def dynamics(cls, p, q, u):
        th, thdot = q[0], q[1]
        u = jnp.clip(u, -p.max_torque, p.max_torque)
        cost = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * u**2
        if cls.clip_before_integrating:  # v1
            newthdot = thdot + (3 * p.g / (2 * p.l) * jnp.sin(th) + 3.0 / (p.m * p.l**2) * u) * p.dt
            newthdot = jnp.clip(newthdot, -p.max_speed, p.max_speed)
            newth = th + newthdot * p.dt
        else:  # v0
            newthdot = thdot + (-3 * p.g / (2 * p.l) * jnp.sin(th + jnp.pi)
                                + 3.0 / (p.m * p.l**2) * u) * p.dt
            newth = th + newthdot * p.dt
            newthdot = jnp.clip(newthdot, -p.max_speed, p.max_speed)
        q_next = jnp.stack([newth, newthdot]).astype(q.dtype)
        return q_next, -cost, jnp.zeros((), q.dtype)

    @staticmethod
    def observe(q):
        return jnp.stack([jnp.cos(q[0]), jnp.sin(q[0]), q[1]])


class PendulumV0(Pendulum):
    """gym's Pendulum-v0 (gym <= 0.20), the paper's: the angle integrates the unclipped velocity."""

    name = "pendulum-v0"
    clip_before_integrating = False
