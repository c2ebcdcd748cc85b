"""The general actor-critic path (`jaxmvd.algorithms.general_ac`): parametrisations, optax optimisers, D > 1.

The general path with policy = critic = "rbf" and sgd must be the fast factorised path (the same
updates through jax.vjp of the dense features instead of the factorised ones): equal to float
tolerance on the paper's settings over a few epochs.
"""
from __future__ import annotations

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import envs
from jaxmvd import Config, train
from jaxmvd import parametrisations
from jaxmvd import optim
from jaxmvd.algorithms.general_ac import GeneralAC
from jaxmvd.spec import env_spec, uses_fast_path
from jaxmvd.trainer import execute, make_result, run_keys
from tests.point_mass import PointMass


def train_general(cfg, key, env=None):
    """train(cfg, key) forced onto the general path (whatever the config)."""
    env = env or envs.make(cfg.env)
    runner = GeneralAC(cfg, env, env_spec(env, cfg))
    keys = run_keys(key, cfg.num_seeds, cfg.num_repeats)
    outs, theta, eta, timings = execute(cfg, keys, env, runner)
    return make_result(cfg, outs, theta, eta, timings, runner)


# (MVD with the std schedule on MountainCar, MVD on Pendulum with a learned sigma and clipping:
# a plain Pendulum MVD case would add two compiles and no path these do not take)
@pytest.mark.parametrize("env_name, kind, extra", [
    ("pendulum", "sf", {}),
    ("mountaincar", "mvd", {}),
    ("pendulum", "pathwise", dict(sigma_schedule="learn", sigma_lr=1e-2)),
    ("pendulum", "mvd", dict(sigma_schedule="learn", sigma_lr=1e-2, max_grad_norm=0.5)),
])
def test_general_rbf_sgd_equals_the_fast_path(env_name, kind, extra):
    cfg = Config.paper(env_name, kind, epochs=3, num_seeds=2, num_repeats=1,
                       episode_length=60 if env_name == "mountaincar" else None, **extra)
    fast = train(cfg, jax.random.key(0))
    gen = train_general(cfg, jax.random.key(0))
    assert fast.grad_variance_per_action is None and gen.grad_variance_per_action.shape == (2, 1, 3, 1)
    # the first epoch to float32 rounding; later ones drift apart as float rounding does in a
    # chaotic system (dense vs factorised features round differently)
    np.testing.assert_allclose(gen.returns[..., 0], fast.returns[..., 0], rtol=1e-5)
    np.testing.assert_allclose(gen.grad_variance[..., 0], fast.grad_variance[..., 0], rtol=1e-3,
                               atol=1e-7)
    np.testing.assert_allclose(gen.returns, fast.returns, rtol=5e-3)
    np.testing.assert_allclose(gen.eval_returns, fast.eval_returns, rtol=5e-3)
    for name in ("actor_weights", "critic_weights"):
        g, f = getattr(gen, name), getattr(fast, name)
        assert np.abs(g - f).max() <= 1e-2 * np.abs(f).max(), name
    np.testing.assert_allclose(gen.sigma, fast.sigma, rtol=1e-3)


def test_sgd_transform_is_optax_sgd_and_adam_is_optax_adam():
    """Our lr-free transforms scaled by lr are optax.sgd / optax.adam (with clipping first)."""
    params = dict(w=jnp.array([0.5, -1.0, 2.0]))
    ascent = dict(w=jnp.array([3.0, 0.5, -4.0]))
    for name, ref in (("sgd", optax.sgd(0.1)), ("adam", optax.adam(0.1)),
                      ("rmsprop", optax.rmsprop(0.1, eps=1e-8))):
        for clip in (None, 1.0):
            ref_tx = ref if clip is None else optax.chain(optax.clip_by_global_norm(clip), ref)
            tx = optim.transform(name, clip)
            p, st, rp, rst = params, tx.init(params), params, ref_tx.init(params)
            for _ in range(3):
                p, st = optim.ascend(tx, 0.1, p, st, ascent)
                upd, rst = ref_tx.update(jax.tree.map(jnp.negative, ascent), rst, rp)
                rp = optax.apply_updates(rp, upd)
            np.testing.assert_allclose(p["w"], rp["w"], rtol=1e-5, err_msg=f"{name} clip={clip}")


@pytest.mark.parametrize("policy, critic, opt", [("mlp", "mlp", "adam"), ("linear", "rbf", "sgd"),
                                                 ("linear", "linear", "rmsprop")])
def test_two_dimensional_actions_learn_on_a_point_mass(policy, critic, opt):
    """D = 2: the policy learns to push the point mass to the origin (returns rise), for every
    parametrisation and estimator family; the probe reports each coordinate's variance."""
    env = PointMass(dim=2, length=20)
    # each parametrisation's own fields only where it is used (Config.validate refuses others)
    own = dict(hidden=(16,)) if "mlp" in (policy, critic) else {}
    own.update(dict(rbf_per_dim=5, rbf_width=0.3) if "rbf" in (policy, critic) else {})
    cfg = Config(env="pendulum", estimator="mvd", policy=policy, critic=critic,
                 actor_optimizer=opt, critic_optimizer=opt, epochs=40, num_seeds=3, num_repeats=1,
                 actor_lr=3e-3 if opt != "sgd" else 3e-2, critic_lr=1e-2, gamma=0.9,
                 sigma_init=0.5, sigma_final=0.2, **own)
    res = train(cfg, 0, env=env)
    assert res.grad_variance_per_action.shape == (3, 1, 40, 2)
    np.testing.assert_allclose(res.grad_variance, res.grad_variance_per_action.sum(-1), rtol=1e-5)
    assert not res.diverged
    first, last = res.eval_returns[..., :5].mean(), res.eval_returns[..., -5:].mean()
    assert last > first + 0.5, (first, last)


def test_learned_sigma_per_action_dimension():
    env = PointMass(dim=2, length=10)
    cfg = Config(env="pendulum", estimator="sf", policy="linear", critic="linear", epochs=5,
                 num_seeds=1, num_repeats=2, sigma_schedule="learn", sigma_lr=1e-1)
    res = train(cfg, 0, env=env)
    assert res.sigma.shape == (1, 2, 5, 2) and np.all(res.sigma >= cfg.sigma_final - 1e-6)
    assert res.sigma_grad_variance.shape == (1, 2, 5)
    assert not np.allclose(res.sigma[..., 0], res.sigma[..., 1])  # each dimension its own
    s = res.summary()
    np.testing.assert_allclose(s["sigma_last_epoch_mean"], res.sigma[:, :, -1].mean(), rtol=1e-5)


@pytest.mark.parametrize("kwargs, words", [
    (dict(policy="cnn"), "policy='cnn' is unknown"),
    (dict(critic="mlp", hidden=(64, 0)), "hidden=(64, 0)"),
    (dict(policy="mlp", hidden=()), "hidden=()"),
    (dict(actor_optimizer="adamw"), "actor_optimizer='adamw' is unknown"),
    (dict(critic_optimizer="lbfgs"), "critic_optimizer='lbfgs'"),
    (dict(activation="gelu"), "activation='gelu'"),
])
def test_bad_general_settings_are_one_line_errors(kwargs, words):
    with pytest.raises(ValueError) as err:
        Config.paper("pendulum", "mvd", **kwargs).validate()
    assert words in str(err.value) and "\n" not in str(err.value)


class _NoBounds(PointMass):
    def __init__(self):
        super().__init__(dim=2)
        del self.observation_low


def test_rbf_on_an_env_without_bounds_or_too_many_dimensions_says_what_to_use():
    cfg = Config(env="pendulum", policy="linear", critic="rbf", epochs=2)
    with pytest.raises(ValueError, match="use 'linear' or 'mlp'") as err:
        train(cfg, 0, env=_NoBounds())
    assert "critic='rbf' needs finite observation bounds" in str(err.value)
    big = PointMass(dim=6)
    with pytest.raises(ValueError, match=r"rbf_per_dim \*\* 6 = 11390625 features.*'linear' or "
                                         "'mlp'"):
        train(Config(env="pendulum", policy="rbf", actor_optimizer="adam", epochs=2), 0, env=big)
    # linear and mlp need no bounds
    res = train(Config(env="pendulum", policy="mlp", critic="linear", hidden=(4,), epochs=2,
                       num_seeds=1, num_repeats=1, episode_length=5), 0, env=_NoBounds())
    assert res.returns.shape == (1, 1, 2)


def test_the_memory_check_counts_the_chosen_parametrisation():
    cfg = Config(policy="mlp", critic="mlp", hidden=(4096, 4096), actor_optimizer="adam",
                 critic_optimizer="adam", num_seeds=10, num_repeats=10)
    with pytest.raises(ValueError, match="GiB"):
        train(cfg, 0)
    assert parametrisations.num_params("mlp", cfg, 3, 1) == 4 * 4096 + 4097 * 4096 + 4097


def test_mlp_init_and_apply():
    cfg = dataclasses.replace(Config(), hidden=(8, 5), activation="relu")
    net = parametrisations.make("mlp", cfg, 3, 2)
    p = net.init(jax.random.key(0))
    assert [w.shape for w, _ in p] == [(3, 8), (8, 5), (5, 2)]
    assert net.num_params == sum(w.size + b.size for w, b in p)
    np.testing.assert_array_equal(net.apply(p, jnp.ones(3)), 0.0)  # zero output layer
    p[-1] = (jnp.ones((5, 2)), jnp.zeros(2))
    h = jax.nn.relu(jax.nn.relu(jnp.ones(3) @ p[0][0]) @ p[1][0])
    np.testing.assert_allclose(net.apply(p, jnp.ones(3)), [h.sum(), h.sum()], rtol=1e-6)
    # params vmap over runs
    ps = jax.vmap(net.init)(jax.random.split(jax.random.key(1), 4))
    assert jax.vmap(net.apply, in_axes=(0, None))(ps, jnp.ones(3)).shape == (4, 2)


def test_rbf_parametrisation_is_the_dense_rbf_grid():
    """The general path's rbf builds phi from the per-dimension factors; it must equal the
    direct formula `RBF.dense` (the Appendix's definition) to float32 rounding."""
    from jaxmvd.features import RBF
    from jaxmvd.parametrisations.rbf import make_rbf
    for name in ("pendulum", "mountaincar"):
        env = envs.make(name)
        low, high = env.observation_low, env.observation_high
        rbf = RBF(low, high, 15, 0.1)
        net = make_rbf(Config(), rbf.num_features, low, high)
        for i in range(4):
            obs = jax.random.uniform(jax.random.key(i), low.shape, minval=low, maxval=high)
            chex.assert_trees_all_close(net.apply(jnp.eye(rbf.num_features), obs),
                                        rbf.dense(obs), atol=1e-6)


def test_rbf_with_two_actions_trains_on_the_general_path():
    """The rule README, docs/cli.md and the code state alike (issue 27 item 9): rbf needs finite
    observation bounds, not one action; with two actions it trains on the general path (one
    weight vector per action coordinate), and without bounds it is a one-line error."""
    env = PointMass(dim=2, length=5)
    cfg = Config(env="pendulum", estimator="mvd", policy="rbf", critic="rbf", rbf_per_dim=3,
                 epochs=2, num_seeds=1, num_repeats=1)
    assert not uses_fast_path(cfg, env)
    res = train(cfg, 0, env=env)
    assert res.sigma.shape == (1, 1, 2, 2) and res.grad_variance_per_action.shape == (1, 1, 2, 2)
    assert res.actor_weights.shape == (1, 1, 3 ** 2 * 2) and not res.diverged
    unbounded = PointMass(dim=2, length=5)
    unbounded.observation_low = unbounded.observation_high = None
    with pytest.raises(ValueError, match="policy='rbf' needs finite observation bounds"):
        train(cfg, 0, env=unbounded)
