"""The authors' public code's two slips as switches (Config.mvd_branch_state, Config.probe) and
Config.authors_code: the mixed probe against a hand computation at known states, bad
combinations as one-line errors. (Branching from s_{t+1} is checked against the dense reference
in tests/test_fast_vs_dense.py.)
"""
from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs  # noqa: F401  (first: it silences the line mujoco prints when brax is imported)
from brax.envs.base import Env, State  # noqa: E402,I001
from jaxmvd import Config, train  # noqa: E402
from jaxmvd import estimators as est  # noqa: E402
from jaxmvd.features import RBF  # noqa: E402
from jaxmvd.trainer import run_keys  # noqa: E402

STEPS = 6  # not a multiple of the trainer's update block: the padding steps must not count


class Counter(Env):
    """q = (x, n): x is drawn at reset and never moves, n counts the steps, so the state an
    episode ends in is known, (x_0, STEPS). Reward and value depend on both and on the action."""

    observation_low = np.array([-1.0, 0.0], np.float32)
    observation_high = np.array([1.0, 10.0], np.float32)
    max_episode_steps = STEPS

    def reset(self, rng):
        q = jnp.stack([jax.random.uniform(rng, (), minval=-0.8, maxval=0.8), jnp.float32(0.0)])
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=q, obs=q, reward=zero, done=zero)

    def step(self, state, action):
        q, u = state.pipeline_state, jnp.reshape(action, ())
        reward = -(q[0] - 0.3) ** 2 - 0.05 * q[1] + (0.5 + 0.2 * q[1]) * u - 0.1 * u**2
        q_next = q + jnp.array([0.0, 1.0])
        return state.replace(pipeline_state=q_next, obs=q_next, reward=reward)

    @property
    def observation_size(self):
        return 2

    @property
    def action_size(self):
        return 1

    @property
    def backend(self):
        return "jax"


# sigma constant, so that a one-epoch run's final weights are the two-epoch run's after epoch 0
CFG = Config(env="pendulum", num_seeds=1, num_repeats=1, epochs=2, sigma_init=0.4,
             sigma_final=0.4, rbf_per_dim=4, rbf_width=0.4, actor_lr=0.05, critic_lr=0.2,
             grad_variance_samples=5)
KEY = 11


def _hand_variance(cfg, env, theta, eta, epoch, origin):
    """The probe of `epoch` written out: mu, V(s) at the epoch's s_0; Q one step from origin."""
    rbf = RBF(env.observation_low, env.observation_high, cfg.rbf_per_dim, cfg.rbf_width)
    run_key = run_keys(jax.random.key(KEY), 1, 1)[0]

    def first_state(i):
        return env.reset(jax.random.split(jax.random.fold_in(run_key, i), 4)[0])

    k_probe = jax.random.split(jax.random.fold_in(run_key, epoch), 4)[1]
    s0 = first_state(epoch)
    phi = rbf.dense(s0.obs)
    mu, v, sigma = float(theta @ phi), float(eta @ phi), cfg.sigma_init
    start = s0
    if origin == "last":  # the previous episode started at (x, 0) and ended in (x, STEPS)
        end = first_state(epoch - 1).pipeline_state + jnp.array([0.0, STEPS])
        start = s0.replace(pipeline_state=end, obs=end)

    def q(a):
        nxt = env.step(start, jnp.reshape(a, (1,)))
        return float(nxt.reward) + cfg.gamma * (1.0 - float(nxt.done)) * float(
            eta @ rbf.dense(nxt.obs))

    draws = []
    for k in jax.random.split(k_probe, cfg.grad_variance_samples):
        if cfg.estimator == "sf":
            a = mu + sigma * float(est.normal_noise(k))
            draws.append((q(a) - v) * (a - mu) / sigma**2)
        else:
            w = float(est.weibull_noise(k)[0])
            c = 1.0 / (math.sqrt(2.0 * math.pi) * sigma)
            draws.append(c * (q(mu + sigma * w) - q(mu - sigma * w)))
    return np.var(draws, ddof=1)


@pytest.mark.parametrize("estimator", ["sf", "mvd"])
def test_probes_against_a_hand_computation_at_known_states(estimator):
    env = Counter()
    cfg = CFG.replace(estimator=estimator)
    first = train(cfg.replace(epochs=1), KEY, env=env)     # the weights after epoch 0
    theta, eta = first.actor_weights[0, 0], first.critic_weights[0, 0]
    assert np.abs(theta).max() > 1e-3 and np.abs(eta).max() > 1e-3
    zeros = np.zeros_like(theta)
    frozen = train(cfg, KEY, env=env)
    mixed = train(cfg.replace(probe="mixed"), KEY, env=env)
    # the probe updates nothing: training is the same under both probes
    np.testing.assert_array_equal(mixed.returns, frozen.returns)
    np.testing.assert_array_equal(mixed.actor_weights, frozen.actor_weights)
    cases = [(frozen, 0, zeros, zeros, "s0"), (frozen, 1, theta, eta, "s0"),
             (mixed, 0, zeros, zeros, "s0"),         # the first epoch uses its own s_0
             (mixed, 1, theta, eta, "last")]        # then the previous episode's last state
    for result, epoch, th, et, origin in cases:
        want = _hand_variance(cfg, env, th, et, epoch, origin)
        got = result.grad_variance[0, 0, epoch]
        np.testing.assert_allclose(got, want, rtol=2e-4, err_msg=f"{origin} epoch {epoch}")
    assert not np.isclose(mixed.grad_variance[0, 0, 1], frozen.grad_variance[0, 0, 1],
                          rtol=1e-2), "the two probes must look at different states"
    # the last state is carried from one jitted chunk to the next
    chunked = train(cfg.replace(probe="mixed"), KEY, env=env, chunk_epochs=1)
    np.testing.assert_array_equal(chunked.grad_variance, mixed.grad_variance)


def test_mixed_probe_on_a_terminating_env_steps_from_the_terminal_state():
    """MountainCar with the flag next to the start: an episode ends at the flag, and the next
    epoch's mixed probe steps from there, so its Q's carry the flag's reward of 100."""
    env = envs.make("mountaincar", goal_position=-0.45)
    cfg = Config.paper("mountaincar", "sf", num_seeds=2, num_repeats=1, epochs=3,
                       episode_length=300, rbf_per_dim=5, actor_lr=0.05, probe="mixed")
    r = train(cfg, 0, env=env)
    frozen = train(cfg.replace(probe="frozen"), 0, env=env)
    reached = r.returns[..., :-1] > 50                       # episode i ended at the flag
    assert reached.any()
    ratio = r.grad_variance[..., 1:] / frozen.grad_variance[..., 1:]
    assert np.all(ratio[reached] > 100), ratio


@pytest.mark.parametrize("overrides, words", [
    (dict(estimator="sf", mvd_branch_state="next"), "mvd_branch_state='next'"),
    (dict(estimator="sf-nobaseline", mvd_branch_state="next"), "estimator='sf-nobaseline'"),
    (dict(mvd_branch_state="previous"), "allowed: current, next"),
    (dict(probe="thawed"), "probe='thawed'; allowed: frozen, mixed"),
    (dict(probe=None), "probe=None"),
])
def test_bad_combinations_are_one_line_errors_before_compiling(overrides, words):
    cfg = Config(num_seeds=1, num_repeats=1, epochs=1, rbf_per_dim=4, **overrides)
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as err:
        train(cfg, 0)
    assert time.perf_counter() - t0 < 2.0
    assert words in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_authors_code_preset():
    paper = Config.paper("pendulum", "mvd", epochs=7)
    for kind in ("mvd", "mvd-uncoupled", "pathwise"):
        cfg = Config.authors_code("pendulum", kind, epochs=7)
        assert cfg == paper.replace(estimator=kind, mvd_branch_state="next", probe="mixed",
                                    mvd_constant=False)
        cfg.validate()
    for kind in ("sf", "sf-nobaseline"):
        cfg = Config.authors_code("pendulum", kind)
        assert (cfg.mvd_branch_state, cfg.probe, cfg.env) == ("current", "mixed", "pendulum-v0")
        cfg.validate()
    assert Config.authors_code("mountaincar", "mvd", mvd_constant=True).mvd_constant is True
    assert Config().mvd_branch_state == "current" and Config().probe == "frozen"
