"""The MLP's hand-written forward pass and pullback (`Parametrisation.forward` / `pullback`)
are apply and jax.vjp's derivative; a2c's update pulls its actor step back through the
rollout's forward pass with them and gives the update it gives without them (the jax.vjp path,
which linear and rbf actors take)."""
from __future__ import annotations

import dataclasses

import chex
import jax
from jax.flatten_util import ravel_pytree
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import algorithms, parametrisations
from jaxmvd.algorithms import shared
from jaxmvd.config import Config
from jaxmvd.parametrisations.mlp import make_mlp


@pytest.mark.parametrize("activation", ["tanh", "relu"])
@pytest.mark.parametrize("hidden", [(5,), (6, 4, 3)])
def test_mlp_pullback_is_the_vjp_of_apply(activation, hidden):
    net = make_mlp(3, 2, hidden, activation)
    theta = net.init(jax.random.key(0))
    # away from the zero output layer, so that every layer's gradient is non-zero
    theta = jax.tree.map(lambda x, k: x + 0.5 * jax.random.normal(k, x.shape), theta,
                         jax.tree.unflatten(jax.tree.structure(theta), list(
                             jax.random.split(jax.random.key(1), len(jax.tree.leaves(theta))))))
    obs = jax.random.normal(jax.random.key(2), (9, 3))
    g = jax.random.normal(jax.random.key(3), (9, 2))
    out, residuals = jax.vmap(lambda o: net.forward(theta, o))(obs)
    want, vjp = jax.vjp(lambda p: jax.vmap(lambda o: net.apply(p, o))(obs), theta)
    chex.assert_trees_all_equal(out, want)
    chex.assert_trees_all_close(net.pullback(theta, obs, residuals, g), vjp(g)[0],
                                rtol=1e-5, atol=1e-6)
    assert all(float(jnp.abs(x).max()) > 0 for x in jax.tree.leaves(vjp(g)[0]))
    assert sum(r.shape[1] for r in residuals) == parametrisations.residual_size(
        "mlp", Config(policy="mlp", hidden=hidden), 3)


def test_only_the_mlp_keeps_its_forward_pass():
    cfg = Config.a2c("pendulum", "sf", hidden=(4,))
    assert parametrisations.residual_size("linear", cfg, 3) == 0
    env = envs.make("pendulum")
    for name in ("linear", "rbf"):
        assert parametrisations.make(name, cfg, 3, 1, env.observation_low,
                                     env.observation_high).forward is None


@pytest.mark.parametrize("estimator, changes", [
    ("sf", {}), ("sf", dict(sigma_schedule="learn")), ("mvd", {}),
    ("pathwise", {}), ("sf", dict(activation="relu", hidden=(5, 3)))])
def test_a2c_update_through_the_rollouts_forward_pass_is_the_vjp_update(estimator, changes):
    cfg = Config.a2c("pendulum", estimator, num_seeds=2, epochs=1, num_envs=3,
                     rollout_length=4, episode_length=3,
                     **{"hidden": (4,), "normalize_advantage": True, **changes})
    runner = algorithms.make_runner(cfg, envs.make(cfg.env))
    keys = jax.random.split(jax.random.key(0), 2)
    carry = runner.initial_carry(cfg, jnp.log(jnp.full(2, 0.5)), keys)
    actor, critic = shared.nets(runner, cfg)
    assert actor.forward is not None
    plain = (dataclasses.replace(actor, forward=None, pullback=None), critic)
    txs = shared.optimisers(cfg)
    sigma = jnp.full((1,), 0.5)

    def one_update(nets):
        def lane(k, c):
            # a trained-looking actor: the zero output layer would hide the lower layers
            theta = jax.tree.map(lambda x: x + 0.3, c.params.theta)
            params = c.params._replace(theta=theta)
            zero = jnp.zeros((), jnp.float32)
            _, batch = runner.rollout(cfg, nets, theta, params.eta, sigma,
                                      tuple(c.envs) + (zero, zero), k)
            return batch, runner.update(cfg, nets, txs, params, sigma, batch)
        return jax.jit(jax.vmap(lane))(keys, carry)

    (kept, (new, direction)), (plain_batch, (new_ref, direction_ref)) = \
        one_update((actor, critic)), one_update(plain)
    assert "actor_residuals" in kept and "actor_residuals" not in plain_batch
    mu = jax.vmap(jax.vmap(jax.vmap(actor.apply, in_axes=(None, 0)), in_axes=(None, 0)))(
        jax.tree.map(lambda x: x + 0.3, carry.params.theta), kept["obs"])
    np.testing.assert_allclose(kept["mu"], mu, rtol=1e-6, atol=1e-7)
    scale = float(jnp.abs(ravel_pytree(direction_ref)[0]).max())
    assert scale > 0
    chex.assert_trees_all_close(direction, direction_ref, rtol=2e-5, atol=1e-6 * scale)
    chex.assert_trees_all_close(new, new_ref, rtol=2e-5, atol=1e-6)
