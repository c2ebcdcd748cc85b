"""a2c's TD(0) reads V(s'_t) from the critic's pass over s_{t+1} where that is the same state
(`a2c.next_values`, bootstrap_on_truncation False): the same values as a pass over every s'_t
wherever k_t > 0, on a rollout whose episodes end inside it."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import algorithms
from jaxmvd.algorithms import a2c, shared
from jaxmvd.config import Config


def rollout_batch(bootstrap):
    # episodes of 3 steps in rollouts of 4: every env ends an episode (and is reset) inside it
    cfg = Config.a2c("pendulum", "sf", num_seeds=1, epochs=1, num_envs=3, rollout_length=4,
                     episode_length=3, hidden=(4,), bootstrap_on_truncation=bootstrap)
    env = envs.make(cfg.env)
    runner = algorithms.make_runner(cfg, env)
    carry = runner.initial_carry(cfg, jnp.log(jnp.full(1, 0.5)), jax.random.split(
        jax.random.key(0), 1))
    nets = shared.nets(runner, cfg)
    params = jax.tree.map(lambda x: x[0], carry.params)
    envs_ = jax.tree.map(lambda x: x[0], carry.envs)
    zero = jnp.zeros((), jnp.float32)
    _, batch = runner.rollout(cfg, nets, params.theta, params.eta, jnp.full((1,), 0.5),
                              tuple(envs_) + (zero, zero), jax.random.key(1))
    leaves, tree = jax.tree.flatten(params.eta)    # a critic whose values differ (its output
    eta = jax.tree.unflatten(tree, [jax.random.normal(jax.random.key(i), x.shape)  # layer
                                    for i, x in enumerate(leaves)])                # starts at 0)
    value = jax.vmap(lambda o: nets[1].apply(eta, o)[0])
    return cfg, batch, value


@pytest.mark.parametrize("bootstrap", [False, True])
def test_next_values_are_the_critics_values_of_s_prime_where_td_reads_them(bootstrap):
    cfg, batch, value = rollout_batch(bootstrap)
    n = batch["reward"].size
    flat = lambda x: np.reshape(np.asarray(x), (n,) + np.shape(x)[2:])  # noqa: E731
    v = value(jnp.asarray(flat(batch["obs"])))
    got = np.asarray(a2c.next_values(cfg, value, v, batch))
    want = np.asarray(value(jnp.asarray(flat(batch["next_obs"]))))
    keep = (1.0 - flat(batch["done"])) * (1.0 if bootstrap else 1.0 - flat(batch["trunc"]))
    ends = np.maximum(flat(batch["done"]), flat(batch["trunc"])) > 0
    assert ends.any() and not ends.all()           # episode ends inside the rollout
    np.testing.assert_array_equal(got * keep, want * keep)
    if not bootstrap:  # at an end s_{t+1} is the next episode's first state, not s'_t
        assert not np.allclose(got[ends], want[ends])
    else:
        np.testing.assert_array_equal(got, want)
