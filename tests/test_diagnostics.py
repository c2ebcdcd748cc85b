"""jaxmvd.diagnostics against NumPy written out by hand, on pytrees."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import diagnostics as dg


def as_vector(tree):
    return np.concatenate([np.ravel(np.asarray(x, np.float64)) for x in jax.tree.leaves(tree)])


def test_cosine_and_relative_error_match_numpy_on_pytrees():
    rng = np.random.default_rng(0)
    truth = (rng.normal(size=(2, 4)), rng.normal(size=2), rng.normal(size=2))
    est = jax.tree.map(lambda x: x + 0.3 * rng.normal(size=x.shape), truth)
    g, t = as_vector(est), as_vector(truth)
    assert float(dg.cosine_similarity(est, truth)) == pytest.approx(
        g @ t / np.linalg.norm(g) / np.linalg.norm(t), rel=1e-5)
    assert float(dg.relative_error(est, truth)) == pytest.approx(
        np.linalg.norm(g - t) / np.linalg.norm(t), rel=1e-5)
    # a dict pytree and jit work alike
    d_est, d_truth = dict(K=est[0], b=est[1]), dict(K=truth[0], b=truth[1])
    gd, td = as_vector(d_est), as_vector(d_truth)
    assert float(jax.jit(dg.cosine_similarity)(d_est, d_truth)) == pytest.approx(
        gd @ td / np.linalg.norm(gd) / np.linalg.norm(td), rel=1e-5)


def test_cosine_and_relative_error_extremes():
    t = (jnp.array([1.0, -2.0]), jnp.array(3.0))
    assert float(dg.cosine_similarity(jax.tree.map(lambda x: 5 * x, t), t)) == pytest.approx(1.0)
    assert float(dg.cosine_similarity(jax.tree.map(lambda x: -x, t), t)) == pytest.approx(-1.0)
    assert float(dg.relative_error(t, t)) == 0.0
    assert float(dg.relative_error(jax.tree.map(jnp.zeros_like, t), t)) == pytest.approx(1.0)
    zero = jax.tree.map(jnp.zeros_like, t)
    assert np.isnan(dg.cosine_similarity(zero, t)) and np.isnan(dg.relative_error(t, zero))


def test_snr_per_coordinate_and_norm_ratio():
    rng = np.random.default_rng(1)
    draws = dict(K=rng.normal(1.0, 2.0, size=(50, 2, 3)), b=rng.normal(-0.5, 0.1, size=(50, 2)))
    per = dg.snr(draws)
    for name, x in draws.items():
        np.testing.assert_allclose(per[name], np.abs(x.mean(0)) / x.std(0, ddof=1), rtol=1e-5)
    flat = np.concatenate([draws["K"].reshape(50, -1), draws["b"]], axis=1)
    assert float(dg.snr_norm(draws)) == pytest.approx(
        np.linalg.norm(flat.mean(0)) / np.sqrt(flat.var(0, ddof=1).sum()), rel=1e-5)
    one = rng.normal(2.0, 1.0, size=10)   # one coordinate: both are |mean| / std
    assert float(dg.snr_norm(one)) == pytest.approx(float(dg.snr(one)), rel=1e-6)


def test_snr_of_constant_draws():
    assert float(dg.snr(jnp.full(5, 2.0))) == np.inf
    assert np.isnan(dg.snr(jnp.zeros(5)))


@pytest.mark.parametrize("call, message", [
    (lambda: dg.cosine_similarity((1.0, 2.0), (1.0,)), "differ in structure"),
    (lambda: dg.relative_error(jnp.ones(3), jnp.ones(2)), "differ in shape: (3,) vs (2,)"),
    (lambda: dg.snr(jnp.ones(1)), "at least 2 draws"),
    (lambda: dg.snr_norm((jnp.ones(3), jnp.ones(4))), "at least 2 draws"),
])
def test_bad_inputs_are_one_line_errors(call, message):
    with pytest.raises(ValueError) as err:
        call()
    assert message in str(err.value) and "\n" not in str(err.value)


def test_sampled_lqr_gradient_has_cosine_near_one():
    """An unbiased Monte-Carlo gradient of the LQR (score function over many episodes of the
    env) against its exact gradient: cosine near 1, relative error small; a wrong sign gives -1."""
    env = envs.make("lqr-1d")
    K, b, sigma, gamma = np.array([[-0.4]]), np.array([0.2]), np.array([0.3]), 0.95
    truth = env.exact_gradient(K, b, sigma, gamma)

    def episode(key):
        k0, k1 = jax.random.split(key)

        def step(carry, k):
            state, disc, ret, score_k, score_b = carry
            x = state.obs
            eps = jax.random.normal(k, (1,))
            a = K @ x + b + sigma * eps
            nxt = env.step(state, a)
            # score d log pi / dtheta for the mean: (a - mu) / sigma^2 * dmu/dtheta
            score = eps / sigma
            return (nxt, disc * gamma, ret + disc * nxt.reward, score_k + jnp.outer(score, x),
                    score_b + score), (disc * nxt.reward, jnp.outer(score, x), score)
        init = (env.reset(k0), 1.0, 0.0, jnp.zeros((1, 1)), jnp.zeros(1))
        _, (r, sk, sb) = jax.lax.scan(step, init, jax.random.split(k1, env.max_episode_steps))
        # REINFORCE with reward-to-go: sum_t score_t * sum_{t' >= t} gamma^t' r_t'
        to_go = jnp.cumsum(r[::-1])[::-1]
        return (jnp.einsum("t,tij->ij", to_go, sk), jnp.einsum("t,ti->i", to_go, sb))

    gk, gb = jax.jit(jax.vmap(episode))(jax.random.split(jax.random.key(0), 200000))
    estimate = (gk.mean(0), gb.mean(0))
    assert float(dg.cosine_similarity(estimate, truth[:2])) > 0.99
    assert float(dg.relative_error(estimate, truth[:2])) < 0.1
    flipped = jax.tree.map(lambda x: -x, estimate)
    assert float(dg.cosine_similarity(flipped, truth[:2])) < -0.99
