"""Result.episode_length and eval_length: the steps of each epoch's training and evaluation
episode, to the termination or the time limit, on the fast path and the general path.

Checked on an env whose episode ends at a step its reset draws (independent of the actions), so
that every episode's length is known from its key, and on MountainCar, whose evaluation episode
is replayed step by step with envs/ and the final weights."""
from __future__ import annotations

import contextlib
import io

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmvd import Config, train
from jaxmvd.spec import uses_fast_path

with contextlib.redirect_stdout(io.StringIO()):
    from brax.envs.base import Env, State


class Timer(Env):
    """x in [-1, 1] moved by the action; the episode terminates after `end` steps, end drawn
    at reset from [3, 12] (so it is known from the reset key); time limit `length`."""

    def __init__(self, length: int):
        self.max_episode_steps = length
        self.observation_low, self.observation_high = (np.array([v], np.float32)
                                                       for v in (-1.0, 1.0))

    @staticmethod
    def end(rng):
        return jax.random.randint(rng, (), 3, 13)

    def reset(self, rng) -> State:
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=(zero, jnp.zeros((), jnp.int32), self.end(rng)),
                     obs=jnp.zeros((1,), jnp.float32), reward=zero, done=zero)

    def step(self, state, action) -> State:
        x, n, end = state.pipeline_state
        x = jnp.clip(x + 0.1 * jnp.clip(jnp.reshape(action, ()), -1.0, 1.0), -1.0, 1.0)
        n = n + 1
        return state.replace(pipeline_state=(x, n, end), obs=jnp.reshape(x, (1,)),
                             reward=-x**2, done=(n >= end).astype(jnp.float32))

    observation_size = property(lambda self: 1)
    action_size = property(lambda self: 1)
    backend = property(lambda self: "jax")
    __hash__ = lambda self: hash((Timer, self.max_episode_steps))  # noqa: E731
    __eq__ = lambda self, o: isinstance(o, Timer) and hash(self) == hash(o)  # noqa: E731


def _expected(cfg, length):
    """(training, evaluation) lengths per run and epoch from the epochs' reset keys: the
    trainer's keys of epoch i are split(fold_in(run key, i), 4) (reset, probe, steps, eval)."""
    from jaxmvd.trainer import run_keys
    keys = run_keys(0, cfg.num_seeds, cfg.num_repeats)
    split = jax.vmap(lambda k: jax.vmap(lambda i: jax.random.split(
        jax.random.fold_in(k, i), 4))(jnp.arange(cfg.epochs)))(keys)     # (runs, epochs, 4)
    ends = jax.vmap(jax.vmap(lambda ks: jax.vmap(Timer.end)(ks)))(split)
    ends = np.minimum(np.asarray(ends), length)
    shape = (cfg.num_seeds, cfg.num_repeats, cfg.epochs)
    return ends[..., 0].reshape(shape), ends[..., 3].reshape(shape)


@pytest.mark.parametrize("policy, length", [("rbf", 50), ("rbf", 7), ("linear", 50),
                                            ("linear", 7)])
def test_lengths_are_the_episodes_steps(policy, length):
    """The fast path (rbf, sgd) and the general path (linear), each episode ending at its own
    drawn step or at the time limit (length 7 cuts the ends drawn above 7)."""
    env = Timer(length)
    own = dict(rbf_per_dim=3) if policy == "rbf" else {}
    cfg = Config(env="pendulum", estimator="mvd", policy=policy, critic=policy, **own, epochs=4, num_seeds=3, num_repeats=2, grad_variance_samples=2)
    assert uses_fast_path(cfg, env) == (policy == "rbf")
    res = train(cfg, 0, env=env)
    train_len, eval_len = _expected(cfg, length)
    assert res.episode_length.dtype == np.int32 and res.eval_length.dtype == np.int32
    np.testing.assert_array_equal(res.episode_length, train_len)
    np.testing.assert_array_equal(res.eval_length, eval_len)
    assert len(np.unique(train_len)) > 2          # the lanes' episodes end at different steps


def test_mountaincar_evaluation_replayed():
    """The last evaluation episode of a MountainCar paper run (the fast path) replayed with
    envs/ and the mean action theta . phi(s) of the final weights, phi by the RBF's direct
    formula: its steps and return are Result's."""
    import envs
    from jaxmvd.features import RBF
    cfg = Config.paper("mountaincar", "sf", num_seeds=1, num_repeats=1, epochs=6)
    res = train(cfg, 0)
    assert np.all(res.episode_length >= 1) and np.all(res.episode_length <= 999)
    env = envs.make(cfg.env)
    from jaxmvd.trainer import run_keys
    k_eval = jax.random.split(jax.random.fold_in(run_keys(0, 1, 1)[0], cfg.epochs - 1), 4)[3]
    rbf = RBF(env.observation_low, env.observation_high, cfg.rbf_per_dim, cfg.rbf_width)
    theta = jnp.asarray(res.actor_weights[0, 0])
    step = jax.jit(lambda s: env.step(s, jnp.reshape(rbf.dense(s.obs) @ theta, (1,))))
    state, steps, ret = env.reset(k_eval), 0, 0.0
    while steps < 999:
        state = step(state)
        steps, ret = steps + 1, ret + float(state.reward)
        if float(state.done):
            break
    assert res.eval_length[0, 0, -1] == steps
    np.testing.assert_allclose(res.eval_returns[0, 0, -1], ret, rtol=1e-4, atol=1e-3)
