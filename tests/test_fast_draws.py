"""The paper's fast path draws an episode's random numbers up front where every episode runs its
whole length, and block by block where episodes end early (`FastAC.draws_ahead`): the same
numbers either way, so the same runs, bit for bit."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import Config, algorithms, trainer
from jaxmvd.algorithms.fast_ac import BLOCK, FastAC
from jaxmvd.spec import env_spec

FIELDS = ("returns", "eval_returns", "grad_variance", "episode_length", "sigma")


class Ahead(FastAC):
    def draws_ahead(self):
        return True


class PerBlock(FastAC):
    def draws_ahead(self):
        return False


def built(cls, cfg, env):
    return cls(cfg, env, env_spec(env, cfg))


@pytest.mark.parametrize("env,want", [("pendulum", True), ("mountaincar", False)])
def test_draws_ahead_where_every_episode_runs_its_whole_length(env, want):
    cfg = Config.paper(env, "mvd")
    assert algorithms.make_runner(cfg, envs.make(env)).draws_ahead() is want


@pytest.mark.parametrize("estimator,extra", [
    ("mvd", dict(sigma_schedule="learn", sigma_lr=1e-3)),  # eps, W and the sigma's M, N
    ("sf", {}),                                           # eps alone
])
def test_a_blocks_draws_are_those_of_its_steps_drawn_up_front(estimator, extra):
    cfg = Config.paper("mountaincar", estimator, **extra)
    runner = algorithms.make_runner(cfg, envs.make("mountaincar"))
    key = jax.random.key(7)
    t = jnp.arange(3 * BLOCK)
    ahead = runner.step_draws(cfg, key, t)
    for b in range(3):
        block = runner.step_draws(cfg, key, b * BLOCK + jnp.arange(BLOCK))
        for i, (x, y) in enumerate(zip(ahead, block)):
            if x is None:
                assert y is None
                continue
            np.testing.assert_array_equal(np.asarray(x)[b * BLOCK:(b + 1) * BLOCK],
                                          np.asarray(y), err_msg=f"leaf {i}, block {b}")
    assert (ahead[3] is not None) is (estimator == "mvd")
    assert (ahead[4] is not None) is (estimator == "mvd")


@pytest.mark.parametrize("env,estimator,extra", [
    ("mountaincar", "mvd", dict(epochs=200)),  # its episodes reach the goal from epoch 17-25
    ("mountaincar", "sf", dict(epochs=200)),
    ("pendulum", "mvd", dict(epochs=20, sigma_schedule="learn", sigma_lr=1e-3)),  # M, N too
])
def test_the_runs_are_the_same_drawn_up_front_or_block_by_block(env, estimator, extra):
    cfg = Config.paper(env, estimator, num_seeds=4, num_repeats=1, **extra)
    e = trainer.check(cfg)
    keys = trainer.run_keys(0, cfg.num_seeds, cfg.num_repeats)
    devices = jax.devices()[:1]
    out = [trainer.execute(cfg, keys, e, built(cls, cfg, e), devices=devices)[0]
           for cls in (Ahead, PerBlock)]
    steps = np.asarray(out[0]["episode_length"])
    if env == "mountaincar":  # episodes that reach the goal: their loops stop early
        assert steps.min() < 999, steps
    for name in FIELDS:
        np.testing.assert_array_equal(np.asarray(out[0][name]), np.asarray(out[1][name]),
                                      err_msg=name)
