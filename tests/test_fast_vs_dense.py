"""The optimised trainer (factorised features, buffered rank-one updates, carried values, early
exit, sharding) computes what the plain dense Algorithms 1 and 2 compute."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import envs
from jaxmvd import Config, train
from tests.dense_reference import train_dense

ROOT = Path(__file__).resolve().parents[1]
SMALL = dict(num_seeds=2, num_repeats=1, epochs=3, rbf_per_dim=7, rbf_width=0.25)

# these tests train long enough for the optimised code to pay (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("optimized")


def _compare(cfg, env=None, rtol=2e-4):
    env = env or envs.make(cfg.env)
    fast = train(cfg, jax.random.key(3), env=env)
    ret, eval_ret, theta, eta, sigma = train_dense(cfg, jax.random.key(3), env)
    n = cfg.num_runs
    np.testing.assert_allclose(fast.sigma.reshape(n, -1), sigma, rtol=1e-4)
    np.testing.assert_allclose(fast.returns.reshape(n, -1), ret, rtol=rtol, atol=1e-3)
    np.testing.assert_allclose(fast.eval_returns.reshape(n, -1), eval_ret, rtol=rtol, atol=1e-3)
    for got, want in ((fast.actor_weights.reshape(n, -1), theta),
                      (fast.critic_weights.reshape(n, -1), eta)):
        scale = np.abs(want).max() + 1e-12
        assert np.abs(got - want).max() / scale < 1e-3
    return fast


@pytest.mark.parametrize("estimator", ["sf", "sf-nobaseline", "mvd", "mvd-uncoupled", "pathwise"])
def test_paper_preset_matches_dense_reference(estimator):
    # critic first, V(s') = 0 at the time limit (the authors' code), with c
    cfg = Config.paper("pendulum", estimator, episode_length=60, actor_lr=1e-3, **SMALL)
    fast = _compare(cfg)
    assert np.abs(fast.actor_weights).max() > 0  # the actor moved: the comparison means something


@pytest.mark.parametrize("estimator", ["sf", "mvd", "pathwise"])
def test_paper_mathematics_defaults_match_dense_reference(estimator):
    # Algorithm 2's order, with c, bootstrapping at the time limit, variance schedule
    cfg = Config(env="pendulum", estimator=estimator, episode_length=45, actor_lr=1e-3,
                 sigma_schedule="variance", **SMALL)
    _compare(cfg)


@pytest.mark.parametrize("estimator,sigma_lr,floor", [
    ("sf", 2e-3, 0.3), ("mvd", 1.0, 0.49), ("pathwise", 1.0, 0.3)])
def test_learned_sigma_matches_dense_reference(estimator, sigma_lr, floor):
    # Config()'s order of updates (actor before critic, with c); sigma_lr large enough that every
    # run's sigma moves by a percent or more, and for mvd a floor that binds (both checked)
    cfg = Config(env="pendulum", estimator=estimator, episode_length=40, actor_lr=1e-3,
                 sigma_schedule="learn", sigma_lr=sigma_lr, sigma_final=floor, **SMALL)
    fast = _compare(cfg)
    moved = np.abs(np.log(fast.sigma / cfg.sigma_init)).max(axis=-1)
    assert moved.min() > 0.01, fast.sigma
    if estimator == "mvd":
        assert np.isclose(fast.sigma, floor, rtol=1e-6).any(), fast.sigma


def test_switch_matches_dense_reference():
    # the paper preset (critic first, the mean's c left out, the std's 1/sigma kept); sf for
    # epoch 0, mvd for epochs 1-2, with a learned sigma carried across the switch
    cfg = Config.paper("pendulum", "sf", episode_length=40, actor_lr=1e-3, switch_estimator="mvd",
                       switch_epoch=1, sigma_schedule="learn", sigma_lr=2e-3, **SMALL)
    _compare(cfg)


def test_clipping_matches_optax_on_the_dense_gradient():
    cfg = Config.paper("pendulum", "mvd", episode_length=40, actor_lr=1e-2, critic_lr=0.05,
                       max_grad_norm=0.05, **SMALL)
    _compare(cfg)


def test_mountaincar_termination_matches_dense_reference():
    # a flag close to the start, so that episodes terminate at different steps in different
    # runs: the trainer stops its loops once all have, the dense reference masks to the end
    env = envs.make("mountaincar", goal_position=-0.45)
    cfg = Config.paper("mountaincar", "mvd", episode_length=300, actor_lr=0.05, **SMALL)
    fast = _compare(cfg, env=env)
    assert 0.2 < (fast.returns > 50).mean() < 1.0, "the episodes must end at different steps"


def test_episode_length_not_a_multiple_of_the_update_block():
    cfg = Config.paper("pendulum", "sf", episode_length=37, actor_lr=1e-3, **SMALL)
    _compare(cfg)


# One process with two CPU devices trains on one of them, then on both.
_SHARDED = """
import json, sys, jax
sys.path.insert(0, {root!r})
from jaxmvd import Config, train
cfg = Config.paper("pendulum", "mvd", num_seeds=3, num_repeats=1, epochs=3, episode_length=50,
                   rbf_per_dim=7, rbf_width=0.25, actor_lr=1e-3)
out = {{}}
for name, devices in (("one", jax.devices()[:1]), ("two", jax.devices())):
    r = train(cfg, jax.random.key(5), devices=devices)
    out[name] = dict(devices=len(devices), returns=r.returns.tolist(),
                     theta=r.actor_weights.tolist())
print(json.dumps(out))
"""


def _run_on_one_and_two_devices():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", _SHARDED.format(root=str(ROOT))], env=env,
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_sharding_over_two_devices_gives_the_same_runs():
    runs = _run_on_one_and_two_devices()
    one, two = runs["one"], runs["two"]
    assert (one["devices"], two["devices"]) == (1, 2)
    # 3 runs on 2 devices: a padding run is computed and dropped
    np.testing.assert_allclose(np.array(two["returns"]), np.array(one["returns"]), rtol=1e-5)
    np.testing.assert_allclose(np.array(two["theta"]), np.array(one["theta"]), rtol=1e-4,
                               atol=1e-6)


# mvd_branch_state "next" (the authors' code): a+- stepped from s_{t+1}, bootstrapping unless the
# branch step terminates. The paper preset takes V(s') = 0 at the time limit for the executed
# step, so the last step tells the branches' continuation apart from the executed one's.
@pytest.mark.parametrize("estimator", ["mvd", "pathwise"])
def test_branches_from_the_next_state_match_dense_reference(estimator):
    cfg = Config.paper("pendulum", estimator, episode_length=36, actor_lr=1e-3,
                       mvd_branch_state="next", **SMALL)
    fast = _compare(cfg)
    current = train(cfg.replace(mvd_branch_state="current"), jax.random.key(3))
    assert np.abs(fast.actor_weights - current.actor_weights).max() > 1e-3 * np.abs(
        current.actor_weights).max(), "'next' must branch from another state than 'current'"


def test_branches_from_the_next_state_at_termination_match_dense_reference():
    env = envs.make("mountaincar", goal_position=-0.45)
    # the public code without c: the actor's signal is Q+ - Q-
    cfg = Config.authors_code("mountaincar", "mvd", episode_length=300, actor_lr=0.05, **SMALL)
    fast = _compare(cfg, env=env)
    assert 0.2 < (fast.returns > 50).mean() < 1.0, "the episodes must end at different steps"
