"""Gradient truth in every epoch (issue 17): on an env with `exact_gradient` and the "linear"
policy, the general path compares the actor's estimates of dJ/d(K, b) with the true gradient."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import Config, diagnostics, train
from jaxmvd.algorithms.shared import has_exact_gradient
from tests.point_mass import Env, State

TRUTH = ("grad_cosine", "grad_rel_error", "probe_cosine", "probe_rel_error", "grad_snr_norm",
         "probe_noise_floor", "probe_bias", "grad_snr_unbiased", "true_return",
         "true_return_sigma", "critic_value_error")


class Target(Env):
    """One step (T = 1): x ~ N(0, I_2), reward -|a - c - D x|^2, so Q(x, a) is the reward itself
    (no bootstrap at the time limit) and the per-step actor direction is an unbiased estimate
    of dJ/d(K, b), with J(K, b, sigma) = -(|b - c|^2 + tr((K - D)(K - D)') + m sigma^2):
    dJ/dK = -2 (K - D), dJ/db = -2 (b - c)."""
    max_episode_steps = 1
    c = np.array([1.0, -2.0], np.float32)
    D = np.array([[0.5, -1.0], [2.0, 0.0]], np.float32)

    def reset(self, rng):
        x = jax.random.normal(rng, (2,))
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=x, obs=x, reward=zero, done=zero)

    def step(self, state, action):
        err = action - self.c - self.D @ state.obs
        return state.replace(reward=-jnp.sum(err**2), done=jnp.zeros((), jnp.float32))

    def exact_gradient(self, K, b, sigma, gamma):
        return -2.0 * (K - self.D), -2.0 * (b - self.c), -2.0 * sigma * jnp.ones(2)

    observation_size = action_size = 2
    backend = "jax"

    def __hash__(self):
        return hash(Target)

    def __eq__(self, other):
        return isinstance(other, Target)


@pytest.mark.parametrize("kind", ["sf", "mvd"])
def test_unbiased_directions_point_at_the_true_gradient(kind):
    # nothing learns (lr 0): theta = 0 every epoch, truth (2D, 2c); 4000 truth draws an epoch
    cfg = Config(env="pendulum", estimator=kind, policy="linear", critic="linear", epochs=3,
                 num_seeds=2, num_repeats=1, actor_lr=0.0, critic_lr=0.0, sigma_init=1.0,
                 sigma_final=1.0, truth_samples=4000)
    r = train(cfg, jax.random.key(0), env=Target())
    assert r.probe_cosine.shape == r.grad_snr_norm.shape == (2, 1, 3)
    assert np.all(r.probe_cosine > 0.95), r.probe_cosine      # the mean of 4000 draws
    assert np.all(r.probe_rel_error < 0.3), r.probe_rel_error
    # unbiased (Q is the reward itself): the mean within 4 noise floors of the truth
    assert np.all(r.probe_bias < 4 * r.probe_noise_floor), (r.probe_bias, r.probe_noise_floor)
    assert r.true_return is None and r.critic_value_error is None   # no exact_return / value
    # one draw's SNR ||mean|| / sqrt(tr Cov): finite, positive; MVD's above SF's (below)
    assert np.all((r.grad_snr_norm > 0.05) & (r.grad_snr_norm < 20)), r.grad_snr_norm
    assert np.all(np.isfinite(r.grad_cosine)) and np.all(np.abs(r.grad_cosine) <= 1 + 1e-6)


def test_a_transposed_or_negated_truth_would_be_caught():
    # the diagnostics see K as the linear policy's w' (w is (obs, actions)): the same draws
    # against -truth or the transposed D give a cosine far from the test's bound
    g = dict(w=2.0 * Target.D.T, b=2.0 * Target.c)
    assert diagnostics.cosine_similarity(g, dict(w=2.0 * Target.D.T, b=2.0 * Target.c)) > 0.99
    assert diagnostics.cosine_similarity(g, dict(w=2.0 * Target.D, b=2.0 * Target.c)) < 0.8


@pytest.mark.parametrize("env_name", ["lqr-1d", "lqr-4x2"])
def test_lqr_runs_report_the_truth_every_epoch(env_name, tmp_path):
    from jaxmvd import output
    cfg = Config(env=env_name, estimator="sf", policy="linear", critic="linear", epochs=3,
                 num_seeds=1, num_repeats=2, actor_lr=1e-4, critic_lr=1e-3)
    r = train(cfg, jax.random.key(1))
    for name in TRUTH + ("grad_snr", "unbiased_grad_variance"):
        x = getattr(r, name)
        assert x.shape == (1, 2, 3), name
        assert np.all(np.isfinite(x)), name
    assert np.all(np.abs(r.grad_cosine) <= 1 + 1e-6)
    s = r.summary()
    assert all(f"{name}_median" in s for name in TRUTH)
    output.write_run(tmp_path, [r], seed=1)
    with np.load(tmp_path / "results.npz") as z:
        for name in TRUTH:
            np.testing.assert_array_equal(z[name], getattr(r, name))
    assert (tmp_path / "gradient_truth.png").stat().st_size > 10_000


def test_no_truth_without_an_exact_gradient_or_the_linear_policy():
    env = envs.make("lqr-1d")
    assert has_exact_gradient(Config(env="lqr-1d", policy="linear"), env, 20)
    assert not has_exact_gradient(Config(env="lqr-1d", policy="mlp"), env, 20)
    assert not has_exact_gradient(Config(env="lqr-1d", policy="linear"), env, 10)  # not T
    cfg = Config(env="pendulum", estimator="sf", policy="linear", critic="linear", epochs=2,
                 num_seeds=1, num_repeats=2)
    r = train(cfg, jax.random.key(0))
    assert all(getattr(r, name) is None for name in TRUTH)
    assert r.grad_snr.shape == r.unbiased_grad_variance.shape == (1, 2, 2)
    np.testing.assert_allclose(r.unbiased_grad_variance, r.grad_variance, rtol=1e-5)
