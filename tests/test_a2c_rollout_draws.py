"""a2c's rollout draws every random number of its steps, and its envs' resets, ahead of the
step loop in one batch (`A2C.rollout_draws`): the rollout is the step loop over those draws
(written out here, with episodes ending inside the rollout); the batch it writes into the
buffers the epoch carries from one update to the next is the same whatever those buffers held
before (`A2C.rollout`'s batch argument); a step's draws have
the structure one env's step reads (`A2C.step_draws`), and no two steps or envs share a number;
and the benchmark's gymnax wrapper for rejax (`benchmarks/a2c_peer.py`: `DoneEnv`,
`peer_config`)."""
from __future__ import annotations

import sys
from pathlib import Path

import chex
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
    """The rollout written out: step t of env e takes the (t, e) slice of the rollout's draws
    and, at an episode's end, its fresh State."""
    draws, fresh = runner.rollout_draws(cfg, key)
    if not runner.resets_per_step(cfg):   # one fresh State per env, for every step
        fresh = jax.tree.map(lambda x: jnp.broadcast_to(x, (cfg.rollout_length,) + x.shape),
                             fresh)
    states, t_env, ep_ret, ended_sum, ended_count = carry
    outs = []
    for t in range(cfg.rollout_length):
        step = jax.tree.map(lambda x: x[t], draws)
        nxt, out = jax.vmap(lambda s, te, d: runner.drawn_step(cfg, nets, theta, eta, sigma, s,
                                                               te, d))(states, t_env, step)
        end = jnp.maximum(out["done"], out["trunc"])
        ep_ret = ep_ret + out["reward"]
        ended_sum = ended_sum + jnp.sum(end * ep_ret)
        ended_count = ended_count + jnp.sum(end)
        states = jax.tree.map(lambda f, n: jnp.where(
            jnp.reshape(end, end.shape + (1,) * (n.ndim - 1)) > 0, f[t], n), fresh, nxt)
        t_env = jnp.where(end > 0, 0, t_env + 1)
        ep_ret = jnp.where(end > 0, 0.0, ep_ret)
        outs.append(out)
    return (states, t_env, ep_ret, ended_sum, ended_count), jax.tree.map(
        lambda *x: jnp.stack(x), *outs)


def small(estimator, episode_length=3, env="pendulum", **changes):
    # episodes of 3 steps in rollouts of 4: every env is reset inside each rollout
    cfg = Config.a2c(env, estimator, num_seeds=2, epochs=1, num_envs=3,
                     rollout_length=4, episode_length=episode_length, hidden=(4,), **changes)
    return cfg, algorithms.make_runner(cfg, envs.make(cfg.env))


@pytest.mark.parametrize("estimator, episode_length", [("sf", 3), ("mvd", 3), ("sf", 4),
                                                       ("mvd", 4)])
def test_the_rollout_is_the_step_loop_over_its_draws_bit_for_bit(estimator, episode_length):
    # episodes of 3 steps: T x E fresh States; of 4 (Pendulum never terminates early): each
    # env ends one episode in each rollout of 4 steps, from one fresh State per env
    cfg, runner = small(estimator, episode_length)
    assert runner.resets_per_step(cfg) is (episode_length == 3)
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
    # the batch and the envs' states bit for bit; the running sums of returns to float32
    # rounding (XLA orders the unrolled loop's additions differently)
    exact = (reference[0][:3], reference[1]), (ahead[0][:3], ahead[1])
    paths = jax.tree_util.tree_leaves_with_path(exact[0])
    for (path, want), got in zip(paths, jax.tree.leaves(exact[1])):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want),
                                      err_msg=jax.tree_util.keystr(path))
    np.testing.assert_allclose(ahead[0][3:], reference[0][3:], rtol=1e-6)


@pytest.mark.parametrize("estimator, changes, names", [
    ("sf", {}, {"eps"}),
    ("mvd", {}, {"eps", "noise"}),
    ("mvd", dict(sigma_schedule="learn"), {"eps", "noise", "std_noise"}),
    ("mvd", dict(q_source="rollout", branch_horizon=2), {"eps", "noise", "k_branch"}),
])
def test_a_rollouts_draws_are_one_steps_draws_for_every_step_and_env(estimator, changes,
                                                                    names):
    cfg, runner = small(estimator, **changes)
    draws, fresh = runner.rollout_draws(cfg, jax.random.key(3))
    one = runner.step_draws(cfg, jax.random.key(4))
    assert set(draws) == set(one) == names
    lead = (cfg.rollout_length, cfg.num_envs)
    chex.assert_trees_all_equal_shapes(jax.tree.map(lambda x: x[0, 0], draws), one)
    chex.assert_tree_shape_prefix((draws, fresh), lead)
    # no number is shared between steps or envs (a key used twice would repeat them)
    eps = np.asarray(draws["eps"]).reshape(-1)
    assert np.unique(eps).size == eps.size
    obs = np.asarray(fresh.obs).reshape(-1, fresh.obs.shape[-1])
    assert np.unique(obs, axis=0).shape[0] == obs.shape[0]
    if "noise" in draws:  # MVD's coupled W = W', one (2, D) pair a step, distinct across steps
        w = np.asarray(draws["noise"])
        assert w.shape == lead + (2, 1)
        np.testing.assert_array_equal(w[..., 0, :], w[..., 1, :])
        assert np.unique(w[..., 0, :]).size == np.prod(lead)
    other, _ = runner.rollout_draws(cfg, jax.random.key(5))
    assert not np.any(np.asarray(other["eps"]) == np.asarray(draws["eps"]))


@pytest.mark.parametrize("env, episode_length, per_step", [
    ("pendulum", 4, False), ("pendulum", 200, False), ("pendulum", 3, True),
    ("mountaincar", 4, True), ("gymnax:Pendulum-v1", 200, False),
    ("gymnax:MountainCarContinuous-v0", 200, True)])
def test_one_fresh_state_per_env_where_an_env_ends_at_most_once_a_rollout(env, episode_length,
                                                                          per_step):
    if env.startswith("gymnax:"):
        pytest.importorskip("gymnax")
    cfg, runner = small("sf", episode_length, env)
    assert runner.resets_per_step(cfg) is per_step
    _, fresh = runner.rollout_draws(cfg, jax.random.key(3))
    lead = (cfg.rollout_length, cfg.num_envs) if per_step else (cfg.num_envs,)
    chex.assert_tree_shape_prefix(fresh, lead)
    obs = np.asarray(fresh.obs).reshape(-1, fresh.obs.shape[-1])
    assert np.unique(obs, axis=0).shape[0] == obs.shape[0]   # a reset key per State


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


def _filled(x, value):
    return jnp.full(x.shape, value if jnp.issubdtype(x.dtype, jnp.floating) else 7, x.dtype)


@pytest.mark.parametrize("estimator, env, changes", [
    ("sf", "pendulum", {}),
    ("mvd", "pendulum", dict(sigma_schedule="learn")),
    ("mvd", "pendulum", dict(q_source="rollout", branch_horizon=2)),
    ("pathwise", "pendulum", {}),
    ("sf", "lqr-1d", dict(policy="linear", q_source="oracle")),
])
def test_the_rollout_overwrites_every_entry_of_the_buffers_it_is_given(estimator, env,
                                                                         changes):
    # the epoch hands each rollout the previous rollout's buffers: what they held (NaN here)
    # must not reach the batch, under the lanes' vmap as in the epoch
    episode = 3 if env == "pendulum" else None
    cfg, runner = small(estimator, episode, env=env, **changes)
    keys = jax.random.split(jax.random.key(0), 2)
    carry = runner.initial_carry(cfg, jnp.log(jnp.full(2, 0.5)), keys)
    nets = shared.nets(runner, cfg)
    sigma = jnp.full((runner.action_dim,), 0.5)
    zero = jnp.zeros((), jnp.float32)

    def lane(k, c, old):
        args = (cfg, nets, c.params.theta, c.params.eta, sigma, tuple(c.envs) + (zero, zero), k)
        empty = runner.empty_batch(*args[:-2], c.envs.states, c.envs.t_env, k)
        if old is None:
            return runner.rollout(*args)[1], empty
        return runner.rollout(*args, jax.tree.map(lambda x: _filled(x, old), empty))[1]

    fresh, empty = jax.jit(jax.vmap(lambda k, c: lane(k, c, None)))(keys, carry)
    chex.assert_trees_all_equal_shapes_and_dtypes(fresh, empty)
    assert not any(np.isnan(np.asarray(x)).any() for x in jax.tree.leaves(fresh))
    reuse = jax.jit(jax.vmap(lane, in_axes=(0, 0, None)))
    for value in (np.nan, -3.0):
        chex.assert_trees_all_equal(reuse(keys, carry, jnp.float32(value)), fresh)
