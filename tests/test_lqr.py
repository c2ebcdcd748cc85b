"""The LQR env: its dynamics, its closed-form return against sampled episodes of the env itself,
and its exact gradient against central finite differences of that closed form."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.lqr import LQR

# (preset, K, b, sigma, gamma): a stabilising gain off the optimum, an offset, unequal stds.
POLICIES = {
    "lqr-1d": ([[-0.4]], [0.2], [0.3], 0.95),
    "lqr-4x2": ([[-1.0, -1.2, 0.1, 0.0], [0.05, 0.0, -0.8, -1.5]], [0.1, -0.2], [0.3, 0.5],
                0.99),
}


def sampled_returns(env, K, b, sigma, gamma, key, episodes):
    """Discounted returns of `episodes` episodes of env.step under a ~ N(K x + b, sigma^2)."""
    K, b, sigma = (jnp.asarray(x, jnp.float32) for x in (K, b, sigma))

    def episode(k):
        k_reset, k_act = jax.random.split(k)

        def step(carry, k_t):
            state, discount, total = carry
            a = K @ state.obs + b + sigma * jax.random.normal(k_t, b.shape)
            nxt = env.step(state, a)
            return (nxt, discount * gamma, total + discount * nxt.reward), None
        keys = jax.random.split(k_act, env.max_episode_steps)
        (_, _, total), _ = jax.lax.scan(step, (env.reset(k_reset), 1.0, 0.0), keys)
        return total
    return np.asarray(jax.jit(jax.vmap(episode))(jax.random.split(key, episodes)), np.float64)


def test_presets_and_their_matrices():
    one, four = envs.make("lqr-1d"), envs.make("lqr-4x2")
    assert (one.observation_size, one.action_size, one.max_episode_steps) == (1, 1, 20)
    assert (four.observation_size, four.action_size, four.max_episode_steps) == (4, 2, 30)
    for env in (one, four):
        for name in ("A", "B", "Q", "R", "S0"):
            assert isinstance(getattr(env, name), np.ndarray)
        assert env.observation_low is None and env.observation_high is None
    # lqr-4x2 is open-loop unstable, and a linear gain stabilises it
    assert np.abs(np.linalg.eigvals(four.A)).max() > 1.05
    K = np.array([[-1.43, -1.71, -0.02, 0.0], [-0.02, 0.0, -1.43, -1.71]])
    assert np.abs(np.linalg.eigvals(four.A + four.B @ K)).max() < 0.95
    # the documented scale of the returns
    assert float(four.exact_return(np.zeros((2, 4)), np.zeros(2), 0.0, 0.99)) == \
        pytest.approx(-105.4, abs=0.1)
    assert float(one.exact_return([[0.0]], [0.0], 0.0, 0.99)) == pytest.approx(-18.21, abs=0.01)


def test_step_is_the_linear_system():
    env = envs.make("lqr-4x2")
    x = np.array([0.3, -0.2, 0.5, 0.1], np.float32)
    a = np.array([0.7, -0.4], np.float32)
    state = env.step(env.reset_to(x), a)
    np.testing.assert_allclose(state.obs, env.A @ x + env.B @ a, rtol=1e-6)
    np.testing.assert_allclose(state.pipeline_state["x"], state.obs)
    assert float(state.reward) == pytest.approx(-(x @ env.Q @ x + a @ env.R @ a), rel=1e-6)
    assert float(state.done) == 0.0
    # reset draws x_0 ~ N(0, S0)
    x0 = jax.vmap(lambda k: env.reset(k).obs)(jax.random.split(jax.random.key(0), 20000))
    np.testing.assert_allclose(np.cov(np.asarray(x0).T), env.S0, atol=0.01)
    # branching: one State stepped twice gives the same next state for the same action
    s = env.reset(jax.random.key(3))
    np.testing.assert_array_equal(env.step(s, a).obs, env.step(s, a).obs)


@pytest.mark.parametrize("name", list(POLICIES))
def test_exact_return_matches_sampled_episodes(name):
    env = envs.make(name)
    K, b, sigma, gamma = POLICIES[name]
    exact = float(env.exact_return(K, b, sigma, gamma))
    returns = sampled_returns(env, K, b, sigma, gamma, jax.random.key(1), 40000)
    z = (returns.mean() - exact) / (returns.std(ddof=1) / np.sqrt(returns.size))
    assert abs(z) < 4.0, (name, exact, returns.mean(), z)


def test_exact_return_with_process_noise_matches_sampled_episodes():
    env = envs.make("lqr-4x2", noise_cov=0.01 * np.eye(4))
    K, b, sigma, gamma = POLICIES["lqr-4x2"]
    exact = float(env.exact_return(K, b, sigma, gamma))
    assert exact < float(envs.make("lqr-4x2").exact_return(K, b, sigma, gamma)) - 0.5
    returns = sampled_returns(env, K, b, sigma, gamma, jax.random.key(2), 40000)
    z = (returns.mean() - exact) / (returns.std(ddof=1) / np.sqrt(returns.size))
    assert abs(z) < 4.0, (exact, returns.mean(), z)


@pytest.mark.parametrize("name", list(POLICIES))
def test_exact_gradient_matches_finite_differences(name):
    env = envs.make(name)
    K, b, sigma, gamma = POLICIES[name]
    with jax.enable_x64(True):
        params = [np.asarray(x, np.float64) for x in (K, b, sigma)]
        grads = env.exact_gradient(*params, gamma)
        assert all(g.dtype == jnp.float64 for g in grads)
        h = 1e-6
        for i, (p, g) in enumerate(zip(params, grads)):
            assert g.shape == p.shape
            fd = np.zeros_like(p)
            for idx in np.ndindex(p.shape):
                up, down = [q.copy() for q in params], [q.copy() for q in params]
                up[i][idx] += h
                down[i][idx] -= h
                fd[idx] = (float(env.exact_return(*up, gamma))
                           - float(env.exact_return(*down, gamma))) / (2 * h)
            np.testing.assert_allclose(np.asarray(g), fd, rtol=1e-6, atol=1e-7 * np.abs(fd).max())
    # a scalar sigma (one std for all actions) has a scalar gradient
    _, _, g_sigma = env.exact_gradient(K, b, 0.4, gamma)
    assert np.shape(g_sigma) == ()


def test_gradient_signs_and_symmetry():
    """Noise only costs (dJ/dsigma < 0); with b = 0 the return is even in b, so dJ/db = 0."""
    env = envs.make("lqr-4x2")
    K, _, sigma, gamma = POLICIES["lqr-4x2"]
    _, g_b, g_sigma = env.exact_gradient(K, np.zeros(2), sigma, gamma)
    np.testing.assert_allclose(g_b, 0.0, atol=1e-6)
    assert np.all(np.asarray(g_sigma) < 0)


@pytest.mark.parametrize("kwargs, message", [
    (dict(A=[[1.0, 0.0]]), "A has shape (1, 2); it must be square"),
    (dict(B=[[1.0, 0.0, 0.0]]), "B has shape (1, 3); it must be (n, m) = (4, m)"),
    (dict(Q=-np.eye(4)), "Q=.* must be positive semi-definite"),
    (dict(Q=[[0.0, 1.0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]), "Q=.* symmetric"),
    (dict(R=np.zeros((2, 2))), "R=.* must be positive definite"),
    (dict(S0=np.diag([1.0, 1.0, 1.0, -1.0])), "S0=.* must be positive semi-definite"),
    (dict(R=np.eye(3)), r"R has shape \(3, 3\); it must be \(2, 2\)"),
    (dict(max_episode_steps=0), "max_episode_steps=0 must be an integer >= 1"),
    (dict(noise_cov=-np.eye(4)), "noise_cov=.* positive semi-definite"),
    (dict(C=1), "unknown parameter 'C' for lqr-4x2"),
])
def test_bad_matrices_are_one_line_errors(kwargs, message):
    if "A" in kwargs or "B" in kwargs:  # the sizes come from A and B
        args = dict(A=np.eye(4), B=np.ones((4, 2)), Q=np.eye(4), R=np.eye(2), S0=np.eye(4))
        args.update(kwargs)
        pattern = message.replace("(", r"\(").replace(")", r"\)")
        with pytest.raises(ValueError, match=pattern) as err:
            LQR(**args)
    else:
        with pytest.raises(ValueError, match=message) as err:
            envs.make("lqr-4x2", **kwargs)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("args, message", [
    (([[0.0]], [0.0], [0.1], 0.9), "K has shape (1, 1); for lqr-4x2 (n=4 states, m=2 actions) "
                                   "it must be (2, 4)"),
    ((np.zeros((2, 4)), [0.0], [0.1, 0.1], 0.9), "b has shape (1,)"),
    ((np.zeros((2, 4)), [0.0, 0.0], [0.1, 0.1, 0.1], 0.9), "sigma has shape (3,)"),
    ((np.zeros((2, 4)), [0.0, 0.0], 0.1, 1.5), "gamma=1.5 must be in [0, 1]"),
])
def test_bad_policy_is_a_one_line_error(args, message):
    env = envs.make("lqr-4x2")
    for fn in (env.exact_return, env.exact_gradient):
        with pytest.raises(ValueError) as err:
            fn(*args)
        assert message in str(err.value) and "\n" not in str(err.value)


def test_equal_envs_hash_alike():
    assert envs.make("lqr-4x2") == envs.make("lqr-4x2")
    assert hash(envs.make("lqr-1d")) == hash(envs.make("lqr-1d"))
    assert envs.make("lqr-4x2") != envs.make("lqr-4x2", max_episode_steps=10)


@pytest.mark.parametrize("name, message", [
    ("lqr-1d", "has no observation_low/observation_high"),
    ("lqr-4x2", "use 'linear' or 'mlp'"),   # two actions: the general path's rbf check
])
def test_rbf_trainer_refuses_the_lqr_in_one_line(name, message):
    """The RBF policy needs finite observation bounds; the LQR has none: a one-line error
    before anything compiles that names the parametrisations that work (4x2's two actions take
    the general path, whose rbf check says the same)."""
    from jaxmvd import Config, train
    with pytest.raises(ValueError) as err:
        train(Config(env=name, num_seeds=1, num_repeats=1, epochs=1), jax.random.key(0))
    assert message in str(err.value) and "\n" not in str(err.value)
