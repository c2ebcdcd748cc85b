"""The truth probe measures the estimator (issue 25): noise floor and unbiased SNR on a
zero-mean estimator, true_return against exact_return, the critic's value error against the
exact value, and the time-aware critic's input."""
import jax
import jax.numpy as jnp
import numpy as np

import envs
from jaxmvd import Config, train
from jaxmvd.algorithms import shared
from tests.test_gradient_truth import Target
from tests.test_q_source import params_at, runner_for


def truth_probe(cfg, env, params, sigma, key=jax.random.key(0)):
    run = runner_for(cfg, env)
    return jax.jit(lambda k: run.truth_probe(cfg, shared.nets(run, cfg), shared.optimisers(cfg),
                                             params, sigma, k))(key)


def test_a_zero_mean_estimator_reads_no_signal():
    # Target at K = D, b = c: the true gradient is 0, so the draws are zero-mean noise;
    # grad_snr_norm reads the noise floor 1/sqrt(N), grad_snr_unbiased about 0 (well above it at
    # K = 0)
    env, n = Target(), 1000
    cfg = Config(env="pendulum", estimator="mvd", policy="linear", critic="linear",
                 sigma_init=1.0, sigma_final=1.0, truth_samples=n)
    run = runner_for(cfg, env)
    sigma = jnp.ones(2)
    _, at_opt = truth_probe(cfg, env, params_at(run, cfg, Target.D, Target.c), sigma)
    assert float(at_opt["grad_snr_unbiased"]) < 0.1, at_opt
    assert 0.5 / np.sqrt(n) < float(at_opt["grad_snr_norm"]) < 2.0 / np.sqrt(n), at_opt
    assert np.isnan(float(at_opt["probe_noise_floor"]))      # ||g*|| = 0
    _, at_zero = truth_probe(cfg, env, params_at(run, cfg, np.zeros((2, 2)), np.zeros(2)), sigma)
    assert float(at_zero["grad_snr_unbiased"]) > 0.3, at_zero


def test_true_return_and_the_new_fields_every_epoch(tmp_path):
    from jaxmvd import output
    env = envs.make("lqr-1d")
    cfg = Config.lqr("lqr-1d", "mvd", q_source="oracle", actor_lr=0.0, num_seeds=1,
                     num_repeats=2, epochs=2, truth_samples=50, sigma_final=0.3)
    r = train(cfg, jax.random.key(1))
    w = r.actor_weights[0, 0]                   # lr 0: the initial {w = K', b} all along
    K, b = w[:1].reshape(1, 1), w[1:]
    assert r.critic_value_error is None       # asked under q_source "critic" only
    for name in ("probe_noise_floor", "probe_bias", "grad_snr_unbiased", "true_return",
                 "true_return_sigma"):
        assert getattr(r, name).shape == (1, 2, 2), name
        assert np.all(np.isfinite(getattr(r, name))), name
    np.testing.assert_allclose(r.true_return[0, 0],
                               float(env.exact_return(K, b, 0.0, cfg.gamma)), rtol=1e-5)
    np.testing.assert_allclose(r.true_return_sigma[0, 0, 1],
                               float(env.exact_return(K, b, 0.3, cfg.gamma)), rtol=1e-5)
    assert r.true_return_sigma[0, 0, 0] < r.true_return[0, 0, 0]      # noise costs
    output.write_run(tmp_path, [r], seed=1)
    with np.load(tmp_path / "results.npz") as z:
        np.testing.assert_array_equal(z["probe_bias"], r.probe_bias)


def test_critic_value_error_against_the_exact_value():
    # one step (T = 1): V_0(x) = P x^2 + p x + c is a quadratic critic's phi(x)' eta exactly, so
    # the error is ~0 with those weights and 1 with the zero critic
    env = envs.LQR.preset("1d", max_episode_steps=1)
    cfg = Config(env="lqr-1d", estimator="sf", policy="linear", critic="quadratic",
                 truth_samples=64)
    run = runner_for(cfg, env)
    K, b, sigma = np.array([[-0.4]]), np.array([0.3]), jnp.array([0.5])
    params = params_at(run, cfg, K, b)
    _, zero = truth_probe(cfg, env, params, sigma)
    np.testing.assert_allclose(float(zero["critic_value_error"]), 1.0, rtol=1e-6)
    P, p, c = env.value_coefficients(K, b, sigma, cfg.gamma)
    eta = jnp.array([[P[0, 0, 0]], [p[0, 0]], [c[0]]], jnp.float32)
    _, exact = truth_probe(cfg, env, params._replace(eta=eta), sigma)
    assert float(exact["critic_value_error"]) < 1e-5, exact


def test_critic_time_appends_the_time_left():
    cfg = Config.lqr("lqr-1d", "sf", q_source="critic")
    obs = jnp.array([0.7])
    np.testing.assert_allclose(shared.critic_input(cfg, obs, 0, 20), [0.7, 1.0])
    np.testing.assert_allclose(shared.critic_input(cfg, obs, 15, 20), [0.7, 0.25])
    np.testing.assert_array_equal(shared.critic_input(cfg.replace(critic_time=False), obs, 15,
                                                      20), obs)
    run = runner_for(cfg, envs.make("lqr-1d"))
    assert shared.nets(run, cfg)[1].num_params == 12   # (x^2, x, 1) x (1, tau, tau^2, tau^3)
    assert shared.nets(run, cfg.replace(critic_time=False))[1].num_params == 3
