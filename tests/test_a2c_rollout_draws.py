"""a2c's rollout draws its steps' keys and its envs' resets ahead of the step loop
(`A2C.rollout_draws`): the same batch, bit for bit, as a rollout that derives each step's keys
and resets its envs inside the loop (the way it ran before, written out here), with episodes
ending inside the rollout; and the benchmark's gymnax wrapper for rejax
(`benchmarks/a2c_peer.py`: `DoneEnv`, `peer_config`)."""
from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import algorithms
from jaxmvd.algorithms import shared
from jaxmvd.config import Config

ROOT = Path(__file__).resolve().parents[1]


def step_by_step(runner, cfg, nets, theta, eta, sigma, carry, key):
    """The rollout with every key and reset drawn inside the loop, step by step."""
    def one(c, t):
        states, t_env, ep_ret, ended_sum, ended_count = c
        k = jax.random.fold_in(key, t)
        keys = jax.random.split(k, cfg.num_envs)
        nxt, out = jax.vmap(lambda s, te, kk: runner.env_step(cfg, nets, theta, eta, sigma, s,
                                                              te, kk))(states, t_env, keys)
        end = jnp.maximum(out["done"], out["trunc"])
        ep_ret = ep_ret + out["reward"]
        ended_sum = ended_sum + jnp.sum(end * ep_ret)
        ended_count = ended_count + jnp.sum(end)
        fresh = jax.vmap(runner.env.reset)(jax.random.split(jax.random.fold_in(k, 1),
                                                            cfg.num_envs))
        states = jax.tree.map(lambda f, n: jnp.where(
            jnp.reshape(end, end.shape + (1,) * (f.ndim - 1)) > 0, f, n), fresh, nxt)
        return (states, jnp.where(end > 0, 0, t_env + 1), jnp.where(end > 0, 0.0, ep_ret),
                ended_sum, ended_count), out
    return jax.lax.scan(one, carry, jnp.arange(cfg.rollout_length))


@pytest.mark.parametrize("estimator", ["sf", "mvd"])
def test_keys_and_resets_drawn_ahead_give_the_same_rollout_bit_for_bit(estimator):
    # episodes of 3 steps in rollouts of 4: every env is reset inside each rollout
    cfg = Config.a2c("pendulum", estimator, num_seeds=2, epochs=1, num_envs=3,
                     rollout_length=4, episode_length=3, hidden=(4,))
    env = envs.make(cfg.env)
    runner = algorithms.make_runner(cfg, env)
    keys = jax.random.split(jax.random.key(0), 2)
    carry = runner.initial_carry(cfg, jnp.log(jnp.full(2, 0.5)), keys)
    nets = shared.nets(runner, cfg)
    sigma = jnp.full((1,), 0.5)

    def batch(rollout):
        def lane(k, c):
            zero = jnp.zeros((), jnp.float32)
            return rollout(cfg, nets, c.params.theta, c.params.eta, sigma,
                           tuple(c.envs) + (zero, zero), k)
        return jax.jit(jax.vmap(lane))(keys, carry)

    ahead = batch(runner.rollout)
    reference = batch(lambda *a: step_by_step(runner, *a))
    (_, _, _, _, ended), _ = reference
    assert np.all(np.asarray(ended) >= cfg.num_envs)   # resets happened
    paths = jax.tree_util.tree_leaves_with_path(reference)
    for (path, want), got in zip(paths, jax.tree.leaves(ahead)):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want),
                                      err_msg=jax.tree_util.keystr(path))


def test_done_env_gives_rejax_the_old_five_values_done_at_the_time_limit():
    gymnax = pytest.importorskip("gymnax")
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from a2c_peer import DoneEnv

    env, params = gymnax.make("Pendulum-v1")
    params = params.replace(max_steps_in_episode=5)
    wrapped = DoneEnv(env)
    assert wrapped.action_space(params).shape == env.action_space(params).shape

    def run(step):
        obs, state = wrapped.reset(jax.random.key(0), params)

        def one(s, k):
            out = step(k, s, jnp.ones((1,)), params)
            return out[1], out
        return jax.lax.scan(one, state, jax.random.split(jax.random.key(1), 7))[1]

    five = jax.jit(lambda: run(wrapped.step))()
    six = jax.jit(lambda: run(env.step))()
    assert len(five) == 5
    np.testing.assert_array_equal(five[3], np.asarray(six[3]) | np.asarray(six[4]))
    assert np.asarray(five[3]).tolist() == [False] * 4 + [True] + [False] * 2  # the 5th step
    np.testing.assert_array_equal(five[0], six[0])   # gymnax's reset at the end, unchanged


def test_peer_config_runs_the_settings_it_names():
    pytest.importorskip("gymnax")
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from a2c_peer import peer_config
    from jaxmvd import check

    cfg = peer_config("sf", 2 * 3200, 2)
    env = check(cfg)
    runner = algorithms.make_runner(cfg, env)
    assert runner.length == 200 and runner.updates == 25
    assert cfg.epochs * runner.env_steps_per_epoch(cfg) == 2 * 3200   # agent steps per seed
    assert cfg.grad_variance_samples == 0 and not cfg.bootstrap_on_truncation
