"""noise_floor, bias, snr_unbiased and mean_cosine_at (jaxmvd/diagnostics.py) on Gaussian
estimators whose mean and covariance are known: many independent trials of N draws each."""
import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmvd import diagnostics

P = 8
SCALES = jnp.linspace(0.5, 2.0, P)          # per-coordinate std: tr Cov = sum(SCALES^2)
TRACE = float(jnp.sum(SCALES**2))


def trials(key, num_trials, n, mean):
    """(num_trials, n, P) draws of mean + diag(SCALES) z."""
    return mean + SCALES * jax.random.normal(key, (num_trials, n, P))


def over_trials(fn, draws, *args):
    return np.asarray(jax.jit(jax.vmap(lambda d: fn(d, *args)))(draws))


@pytest.mark.parametrize("n", [10, 100])
def test_zero_mean_estimator_snr_unbiased_is_zero_and_snr_norm_is_the_floor(n):
    draws = trials(jax.random.key(0), 2000, n, jnp.zeros(P))
    old = over_trials(diagnostics.snr_norm, draws)
    new = over_trials(diagnostics.snr_unbiased, draws)
    # ||mean|| / sqrt(tr Cov) of pure noise sits at 1 / sqrt(N): it reads as a signal
    assert np.mean(old) == pytest.approx(1 / np.sqrt(n), rel=0.05)
    # the unbiased SNR is 0 in most trials and small where not, far below the floor
    assert np.median(new) == 0.0
    assert np.mean(new) < 0.4 * np.mean(old)


@pytest.mark.parametrize("n", [10, 100])
def test_snr_unbiased_reads_the_true_snr_where_snr_norm_is_inflated(n):
    true_snr = 0.5
    mean = jnp.ones(P) * true_snr * np.sqrt(TRACE / P)       # ||mean|| / sqrt(tr Cov) = 0.5
    draws = trials(jax.random.key(1), 2000, n, mean)
    new = over_trials(diagnostics.snr_unbiased, draws)
    old = over_trials(diagnostics.snr_norm, draws)
    assert np.median(new) == pytest.approx(true_snr, rel=0.1 if n == 10 else 0.03)
    assert np.median(old) == pytest.approx(np.sqrt(true_snr**2 + 1 / n), rel=0.1)


def test_unbiased_estimator_bias_is_within_its_noise_floor():
    n = 1000
    truth = jnp.linspace(-1.0, 3.0, P)
    draws = trials(jax.random.key(2), 300, n, truth)
    floor = over_trials(diagnostics.noise_floor, draws, truth)
    b = over_trials(diagnostics.bias, draws, truth)
    # the floor is sqrt(tr Cov / N) / ||g*|| with the known tr Cov, up to the sample's trace
    formula = np.sqrt(TRACE / n) / np.linalg.norm(truth)
    np.testing.assert_allclose(floor, formula, rtol=0.15)
    assert np.mean(floor) == pytest.approx(formula, rel=0.01)
    # E ||mean - g*||^2 = tr Cov / N: the bias of an unbiased estimator is its noise floor
    assert np.all(b < 3 * floor)
    assert np.mean(b**2 / floor**2) == pytest.approx(1.0, rel=0.1)
    # one trial against NumPy's covariance
    d = np.asarray(draws[0], np.float64)
    expected = np.sqrt(np.trace(np.cov(d.T, ddof=1)) / n) / np.linalg.norm(truth)
    chex.assert_trees_all_close(diagnostics.noise_floor(draws[0], truth), expected, rtol=1e-4)
    chex.assert_trees_all_close(diagnostics.bias(draws[0], truth),
                                np.linalg.norm(d.mean(0) - truth) / np.linalg.norm(truth),
                                rtol=1e-4)


def test_a_biased_estimator_is_detected():
    n = 1000
    truth = jnp.linspace(-1.0, 3.0, P)
    offset = 0.1 * jnp.linalg.norm(truth) * jnp.eye(P)[0]     # relative bias 0.1
    draws = trials(jax.random.key(3), 100, n, truth + offset)
    floor = over_trials(diagnostics.noise_floor, draws, truth)
    b = over_trials(diagnostics.bias, draws, truth)
    assert np.all(b > 3 * floor)
    assert np.mean(b) == pytest.approx(0.1, abs=2 * float(np.mean(floor)))


def test_mean_cosine_at_averages_disjoint_blocks():
    truth = jnp.linspace(-1.0, 3.0, P)
    draws = trials(jax.random.key(4), 1, 1000, 0.2 * truth)[0]
    cos = diagnostics.mean_cosine_at(draws, truth, (1, 10, 100, 1000, 2000))
    chex.assert_shape(cos, (5,))
    per_draw = jax.vmap(lambda g: diagnostics.cosine_similarity(g, truth))(draws)
    chex.assert_trees_all_close(cos[0], jnp.mean(per_draw), rtol=1e-5)
    blocks = draws.reshape(10, 100, P).mean(axis=1)
    chex.assert_trees_all_close(cos[2], jnp.mean(jax.vmap(
        lambda g: diagnostics.cosine_similarity(g, truth))(blocks)), rtol=1e-5)
    chex.assert_trees_all_close(cos[3], diagnostics.cosine_similarity(draws.mean(0), truth),
                                rtol=1e-5)
    assert np.isnan(cos[4])
    assert cos[0] < cos[1] < cos[2] < cos[3]                  # averaging removes noise
    # 1003 draws: the last 3 are left out of the blocks of 10
    more = jnp.concatenate([draws, -100.0 * jnp.tile(truth, (3, 1))])
    chex.assert_trees_all_close(diagnostics.mean_cosine_at(more, truth, (10,)), cos[1:2],
                                rtol=1e-5)


def test_pytrees_and_errors():
    key = jax.random.key(5)
    draws = dict(K=jax.random.normal(key, (50, 2, 4)), b=jax.random.normal(key, (50, 2)) + 1.0)
    truth = dict(K=jnp.ones((2, 4)), b=jnp.ones(2))
    flat = jnp.concatenate([draws["K"].reshape(50, -1), draws["b"]], axis=1)
    flat_truth = jnp.ones(10)
    for fn in (diagnostics.noise_floor, diagnostics.bias):
        chex.assert_trees_all_close(jax.jit(fn)(draws, truth), fn(flat, flat_truth), rtol=1e-6)
    chex.assert_trees_all_close(diagnostics.snr_unbiased(draws), diagnostics.snr_unbiased(flat),
                                rtol=1e-6)
    assert np.isnan(diagnostics.bias(flat, jnp.zeros(10)))
    with pytest.raises(ValueError, match="differ in shape"):
        diagnostics.bias(draws, dict(K=jnp.ones((4, 2)), b=jnp.ones(2)))
    with pytest.raises(ValueError, match="at least 2 draws"):
        diagnostics.noise_floor(flat[:1], flat_truth)
    with pytest.raises(ValueError, match="ns=.* must be positive integers"):
        diagnostics.mean_cosine_at(flat, flat_truth, (0, 10))
