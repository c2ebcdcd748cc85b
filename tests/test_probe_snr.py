"""The variance probe's SNR and the variance of its unbiased estimates (Result.grad_snr,
Result.unbiased_grad_variance), recomputed for epoch 0 from the public pieces: the keys as the
README gives them, the env, and `gaussian_mean_grad` (at epoch 0 the weights are zero, so
mu = V(s) = 0 and Q(s, a) is the one-step reward). Pendulum's reward is even in a, which makes
every MVD estimate at mu = 0 exactly 0: the env here adds a term linear in a."""
import math

import jax
import numpy as np
import pytest

import envs
from jaxmvd import Config, train
from jaxmvd import estimators as est
from jaxmvd import output

class TiltedPendulum(envs.Pendulum):
    """Pendulum-v1 with reward + 0.5 a."""
    name = "tilted-pendulum"

    @classmethod
    def dynamics(cls, p, q, u):
        q_next, reward, done = super().dynamics(p, q, u)
        return q_next, reward + 0.5 * u, done


ENV = TiltedPendulum()
CFG = Config(env="pendulum", estimator="mvd", num_seeds=2, num_repeats=1, epochs=3,
             episode_length=20, rbf_per_dim=4, rbf_width=0.3)


def epoch0_draws(cfg, seed, key=0):
    env = ENV
    run_key = jax.random.fold_in(jax.random.fold_in(jax.random.key(key), seed), 0)
    k_reset, k_probe, _, _ = jax.random.split(jax.random.fold_in(run_key, 0), 4)
    state = env.reset(k_reset)

    def q(a):
        return env.step(state, a.reshape(1)).reward      # V = 0 at zero critic weights
    keys = jax.random.split(k_probe, cfg.grad_variance_samples)
    return np.asarray(jax.vmap(lambda k: est.gaussian_mean_grad(
        cfg.estimator, q, 0.0, cfg.sigma_init, k, baseline=0.0))(keys), np.float64)


@pytest.mark.parametrize("cfg", [CFG, CFG.replace(mvd_constant=False), CFG.replace(estimator="sf")],
                         ids=["mvd", "mvd-without-c", "sf"])
def test_probe_snr_and_unbiased_variance(cfg):
    result = train(cfg, jax.random.key(0), env=ENV)
    assert result.grad_snr.shape == result.unbiased_grad_variance.shape == (2, 1, 3)
    for seed in range(2):
        draws = epoch0_draws(cfg, seed)
        snr = abs(draws.mean()) / draws.std(ddof=1)
        assert result.grad_snr[seed, 0, 0] == pytest.approx(snr, rel=1e-4)
        assert result.unbiased_grad_variance[seed, 0, 0] == pytest.approx(draws.var(ddof=1),
                                                                          rel=1e-4)
    # the logged signal's variance: the same, or over c^2 where the MVD signal leaves c out
    ratio = result.unbiased_grad_variance / result.grad_variance
    expected = np.ones_like(ratio)
    if not cfg.mvd_constant:                        # c^2, with sigma's schedule per epoch
        expected = 1.0 / (2 * math.pi * result.sigma.astype(np.float64) ** 2)
    np.testing.assert_allclose(ratio, expected, rtol=1e-4)
    s = result.summary()
    assert s["grad_snr_median"] == pytest.approx(np.median(result.grad_snr))
    assert s["unbiased_grad_variance_median"] == pytest.approx(
        np.median(result.unbiased_grad_variance))


def test_output_folder_has_them(tmp_path):
    results = [train(CFG.replace(mvd_constant=False), jax.random.key(0), env=ENV)]
    output.write_run(tmp_path, results, seed=0, command=["test"])
    names = {p.name for p in tmp_path.iterdir()}
    assert {"grad_snr.png", "unbiased_grad_variance.png"} <= names
    loaded = output.load_results(tmp_path)["mvd"]
    np.testing.assert_array_equal(loaded["grad_snr"], results[0].grad_snr)
    np.testing.assert_array_equal(loaded["unbiased_grad_variance"],
                                  results[0].unbiased_grad_variance)
    output.write_run(tmp_path / "with_c", [train(CFG, jax.random.key(0), env=ENV)], seed=0,
                     command=["test"])
    assert "unbiased_grad_variance.png" not in {p.name for p in (tmp_path / "with_c").iterdir()}
