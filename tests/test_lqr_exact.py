"""The LQR's exact values (envs/lqr.py): V_t and Q_t against sampled returns of env.step, E_a Q = V,
the policy gradient rebuilt from exact_q's derivatives against exact_gradient, and the optima
(Riccati's time-varying gains, the best constant gain) against perturbations of them."""
import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs

# (preset, overrides, K, b, sigma, gamma): a stabilising gain off the optimum, an offset, stds.
CASES = {
    "lqr-1d": ("lqr-1d", {}, [[-0.4]], [0.2], [0.3], 0.95),
    "lqr-4x2": ("lqr-4x2", {}, [[-1.0, -1.2, 0.1, 0.0], [0.05, 0.0, -0.8, -1.5]], [0.1, -0.2],
                [0.3, 0.5], 0.99),
    "lqr-4x2-noise": ("lqr-4x2", dict(noise_cov=0.01 * np.eye(4)),
                      [[-1.0, -1.2, 0.1, 0.0], [0.05, 0.0, -0.8, -1.5]], [0.1, -0.2], [0.3, 0.5],
                      0.99),
}


def case(name):
    preset, overrides, K, b, sigma, gamma = CASES[name]
    return envs.make(preset, **overrides), np.asarray(K), np.asarray(b), np.asarray(sigma), gamma


def sampled(env, K, b, sigma, gamma, x, steps, key, episodes, first_action=None):
    """Discounted returns of `steps` steps of env.step from state x under the policy (the first
    action `first_action` if given), each episode with its own policy and process noise."""
    a0 = np.zeros(env.action_size) if first_action is None else first_action
    run = _sampler(env, episodes)
    return np.asarray(run(*(jnp.asarray(v, jnp.float32) for v in (K, b, sigma, gamma, x, a0)),
                          steps, first_action is not None, key), np.float64)


_SAMPLERS = {}


def _sampler(env, episodes):
    """One compiled program per env: T steps, those past `steps` masked out."""
    if (env, episodes) in _SAMPLERS:
        return _SAMPLERS[env, episodes]
    T = env.max_episode_steps

    def run(K, b, sigma, gamma, x, a0, steps, fixed_first, key):
        def episode(k):
            k_state, k_act = jax.random.split(k)

            def step(carry, inputs):
                state, discount, total = carry
                i, k_t = inputs
                a = K @ state.obs + b + sigma * jax.random.normal(k_t, b.shape)
                a = jnp.where((i == 0) & fixed_first, a0, a)
                nxt = env.step(state, a)
                total = total + jnp.where(i < steps, discount * nxt.reward, 0.0)
                return (nxt, discount * gamma, total), None
            inputs = (jnp.arange(T), jax.random.split(k_act, T))
            init = (env.reset_to(x, k_state), jnp.float32(1.0), jnp.float32(0.0))
            (_, _, total), _ = jax.lax.scan(step, init, inputs)
            return total
        return jax.vmap(episode)(jax.random.split(key, episodes))
    _SAMPLERS[env, episodes] = jax.jit(run)
    return _SAMPLERS[env, episodes]


def z_score(returns, exact):
    return (returns.mean() - exact) / (returns.std(ddof=1) / np.sqrt(returns.size))


@pytest.mark.parametrize("name", list(CASES))
def test_expected_v0_is_exact_return(name):
    env, K, b, sigma, gamma = case(name)
    with jax.enable_x64(True):
        for s in (sigma, np.float64(0.7), np.float64(0.0)):
            P, p, c = env.value_coefficients(K, b, s, gamma)
            T, n = env.max_episode_steps, env.observation_size
            chex.assert_shape((P, p, c), [(T + 1, n, n), (T + 1, n), (T + 1,)])
            # x_0 ~ N(0, S0): E V_0 = tr(P_0 S0) + c_0
            np.testing.assert_allclose(np.sum(P[0] * env.S0) + c[0],
                                       env.exact_return(K, b, s, gamma), rtol=1e-12)
            # V_T = 0, and exact_value at T - 1 is the expected reward of one step
            x = np.linspace(-1.0, 1.0, n)
            assert float(env.exact_value(K, b, s, gamma, T, x)) == 0.0
            mean = K @ x + b
            reward = -(x @ env.Q @ x + mean @ env.R @ mean
                       + np.sum(np.diag(env.R) * np.broadcast_to(s**2, b.shape)))
            np.testing.assert_allclose(env.exact_value(K, b, s, gamma, T - 1, x), reward,
                                       rtol=1e-12)


@pytest.mark.parametrize("name", list(CASES))
def test_exact_value_and_q_match_sampled_returns(name):
    env, K, b, sigma, gamma = case(name)
    T, n, m = env.max_episode_steps, env.observation_size, env.action_size
    x = np.linspace(-0.8, 0.6, n)
    a = np.linspace(0.5, -0.7, m)
    for i, t in enumerate((0, T // 2, T - 1)):
        key_v, key_q = jax.random.split(jax.random.key(10 + i))
        returns = sampled(env, K, b, sigma, gamma, x, T - t, key_v, 20000)
        exact = float(env.exact_value(K, b, sigma, gamma, t, x))
        assert abs(z_score(returns, exact)) < 4.0, (t, exact, returns.mean())
        returns = sampled(env, K, b, sigma, gamma, x, T - t, key_q, 20000, first_action=a)
        exact_q = float(env.exact_q(K, b, sigma, gamma, t, x, a))
        if t == T - 1:   # one step: Q is the reward, no sampling noise
            np.testing.assert_allclose(returns, exact_q, rtol=1e-5)
        else:
            assert abs(z_score(returns, exact_q)) < 4.0, (t, exact_q, returns.mean())
    # the tests above can tell V from Q: the action off the policy's mean changes the value
    assert abs(exact_q - float(env.exact_value(K, b, sigma, gamma, T - 1, x))) > 0.1


@pytest.mark.parametrize("name", list(CASES))
def test_q_averaged_over_the_policy_is_v(name):
    """Q_t is quadratic in a, so E_{a ~ N(mu, S)} Q = Q(mu) + tr(H S) / 2 (H its Hessian in a)."""
    env, K, b, sigma, gamma = case(name)
    T, n = env.max_episode_steps, env.observation_size
    with jax.enable_x64(True):
        xs = np.random.default_rng(0).normal(size=(5, n))
        hessian = jax.jit(jax.hessian(lambda t, x, a: env.exact_q(K, b, sigma, gamma, t, x, a),
                                      argnums=2))
        for t in (0, 3, T - 1):
            for x in xs:
                mu = K @ x + b
                q = lambda a: env.exact_q(K, b, sigma, gamma, t, x, a)  # noqa: E731
                H = hessian(t, x, mu)
                expected = q(mu) + 0.5 * np.sum(np.diag(H) * sigma**2)
                np.testing.assert_allclose(expected, env.exact_value(K, b, sigma, gamma, t, x),
                                           rtol=1e-10)


@pytest.mark.parametrize("name", list(CASES))
def test_gradient_from_exact_q_is_exact_gradient(name):
    """The reparametrised policy gradient sum_t gamma^t E[dQ_t/da (x_t, a_t) (x_t, 1, eps)]
    with a_t = K x_t + b + sigma eps. dQ/da = G_x x + G_a a + g is linear, so the expectations
    take the state's mean m_t and covariance C_t (forward recursion here); this holds exact_q
    against jax.grad of exact_return's independent forward recursion."""
    env, K, b, sigma, gamma = case(name)
    T, n, m = env.max_episode_steps, env.observation_size, env.action_size
    W = np.zeros((n, n)) if env.W is None else env.W
    with jax.enable_x64(True):
        dq = jax.grad(lambda t, x, a: env.exact_q(K, b, sigma, gamma, t, x, a), argnums=2)
        G_x, G_a = jax.jit(jax.jacfwd(dq, argnums=1)), jax.jit(jax.jacfwd(dq, argnums=2))
        dq = jax.jit(dq)
        mean, cov = np.zeros(n), env.S0.copy()
        g_K, g_b, g_sigma = np.zeros((m, n)), np.zeros(m), np.zeros(m)
        F = env.A + env.B @ K
        x0, a0 = np.zeros(n), np.zeros(m)
        for t in range(T):
            gx, ga = np.asarray(G_x(t, x0, a0)), np.asarray(G_a(t, x0, a0))
            g = np.asarray(dq(t, x0, a0))
            second = cov + np.outer(mean, mean)
            g_K += gamma**t * ((gx + ga @ K) @ second + np.outer(ga @ b + g, mean))
            g_b += gamma**t * ((gx + ga @ K) @ mean + ga @ b + g)
            g_sigma += gamma**t * np.diag(ga) * sigma
            mean, cov = F @ mean + env.B @ b, F @ cov @ F.T + (env.B * sigma**2) @ env.B.T + W
        truth = env.exact_gradient(K, b, sigma, gamma)
        for mine, exact in zip((g_K, g_b, g_sigma), truth):
            np.testing.assert_allclose(mine, exact, rtol=1e-9, atol=1e-9)


def test_values_jit_and_vmap_over_states_and_times():
    env, K, b, sigma, gamma = case("lqr-4x2")
    T = env.max_episode_steps
    xs = jnp.asarray(np.random.default_rng(1).normal(size=(7, 4)), jnp.float32)
    acts = jnp.asarray(np.random.default_rng(2).normal(size=(7, 2)), jnp.float32)
    ts = jnp.arange(7) * 4                                  # 0, 4, ..., 24
    v = jax.jit(jax.vmap(lambda t, x, k: env.exact_value(k, b, sigma, gamma, t, x),
                         in_axes=(0, 0, None)))(ts, xs, jnp.asarray(K, jnp.float32))
    q = jax.jit(lambda t, x, a: env.exact_q(K, b, sigma, gamma, t, x, a))(ts, xs, acts)
    chex.assert_shape((v, q), (7,))
    chex.assert_trees_all_close(v, env.exact_value(K, b, sigma, gamma, np.asarray(ts), xs),
                                rtol=1e-5)
    for i in range(7):
        chex.assert_trees_all_close(q[i], env.exact_q(K, b, sigma, gamma, int(ts[i]), xs[i],
                                                      acts[i]), rtol=1e-5)
    # one time for a batch of states broadcasts; T is a valid time for V (0), not for Q
    chex.assert_shape(env.exact_value(K, b, sigma, gamma, T, xs), (7,))


@pytest.mark.parametrize("name", ["lqr-1d", "lqr-4x2", "lqr-4x2-noise"])
def test_riccati_gains_are_the_optimum(name):
    env, _, _, _, gamma = case(name)
    T, n, m = env.max_episode_steps, env.observation_size, env.action_size
    gains = env.optimal_gains(gamma)
    J = env.optimal_return(gamma)
    chex.assert_shape(gains, (T, m, n))
    zero_b = np.zeros(m)
    with jax.enable_x64(True):
        def value(Ks):
            P, _, c = env.value_coefficients(Ks, zero_b, np.float64(0.0), gamma)
            return float(np.sum(P[0] * env.S0) + c[0])
        assert value(gains) == pytest.approx(J, rel=1e-10)
        rng = np.random.default_rng(3)
        for h in (1e-3, 1e-1):
            for _ in range(5):
                assert value(gains + h * rng.normal(size=gains.shape)) < J
        # the best constant gain is in the class the time-varying gains contain
        K, J_const = env.best_constant_gain(gamma)
        assert J_const <= J + 1e-9 * abs(J)
        assert value(np.broadcast_to(K, gains.shape)) == pytest.approx(J_const, rel=1e-10)
    # the env's own sampled episodes under the time-varying gains reach J
    Ks = jnp.asarray(gains, jnp.float32)

    def episode(k):
        def step(carry, inputs):
            state, discount, total = carry
            nxt = env.step(state, inputs @ state.obs)
            return (nxt, discount * gamma, total + discount * nxt.reward), None
        (_, _, total), _ = jax.lax.scan(step, (env.reset(k), 1.0, 0.0), Ks)
        return total
    returns = np.asarray(jax.jit(jax.vmap(episode))(jax.random.split(jax.random.key(4), 20000)),
                         np.float64)
    assert abs(z_score(returns, J)) < 4.0, (J, returns.mean())


@pytest.mark.parametrize("name", ["lqr-1d", "lqr-4x2"])
def test_best_constant_gain_is_a_maximum(name):
    env, _, _, _, gamma = case(name)
    m = env.action_size
    K, J = env.best_constant_gain(gamma)
    with jax.enable_x64(True):
        zero_b = np.zeros(m)

        def J_at(k, bb=zero_b, s=0.0):
            return float(env.exact_return(k, bb, np.float64(s), gamma))
        assert J_at(K) == pytest.approx(J, rel=1e-12)
        g_K, _, _ = env.exact_gradient(K, zero_b, np.zeros(m), gamma)
        g0 = env.exact_gradient(np.zeros_like(K), zero_b, np.zeros(m), gamma)[0]
        assert np.linalg.norm(g_K) < 1e-6 * np.linalg.norm(g0)
        rng = np.random.default_rng(5)
        for h in (1e-4, 1e-2, 0.3):
            for _ in range(5):
                assert J_at(K + h * rng.normal(size=K.shape)) < J
        assert J_at(K, bb=0.1 * rng.normal(size=m)) < J          # b = 0 is optimal
        assert J_at(K, s=0.1) < J                                # so is sigma = 0
    assert J > env.exact_return(np.zeros_like(K), zero_b, 0.0, gamma)


def test_documented_figures():
    """The module docstring's (and REFERENCE.md's) figures of lqr-4x2 at gamma 0.99."""
    env = envs.make("lqr-4x2")
    K0, b0 = np.zeros((2, 4)), np.zeros(2)
    assert float(env.exact_return(K0, b0, 0.5, 0.99)) == pytest.approx(-243.3, abs=0.05)
    assert float(env.exact_return(K0, b0, 0.0, 0.99)) == pytest.approx(-105.4, abs=0.05)
    g_K, g_b, _ = env.exact_gradient(K0, b0, np.full(2, 0.5), 0.99)
    assert np.sqrt(np.sum(np.square(g_K)) + np.sum(np.square(g_b))) == pytest.approx(2185, abs=1)
    assert env.optimal_return(0.99) == pytest.approx(-6.31, abs=0.005)
    assert env.best_constant_gain(0.99)[1] == pytest.approx(-6.325, abs=0.005)


@pytest.mark.parametrize("call, message", [
    (lambda e, p: e.exact_value(*p, 31, np.zeros(4)), "t=31 must be integers in [0, 30]"),
    (lambda e, p: e.exact_value(*p, 0.5, np.zeros(4)), "t=0.5 must be integers"),
    (lambda e, p: e.exact_q(*p, 30, np.zeros(4), np.zeros(2)), "t=30 must be integers in [0, 29]"),
    (lambda e, p: e.exact_value(*p, 0, np.zeros(3)), "x has shape (3,); for lqr-4x2 it must be "
                                                     "(..., 4)"),
    (lambda e, p: e.exact_q(*p, 0, np.zeros(4), np.zeros(4)), "a has shape (4,)"),
    (lambda e, p: e.exact_value(*p, np.zeros(3, int), np.zeros((2, 4))), "t has shape (3,)"),
    (lambda e, p: e.exact_value(np.zeros((2, 2)), *p[1:], 0, np.zeros(4)), "K has shape (2, 2)"),
    (lambda e, p: e.optimal_return(1.5), "gamma=1.5 must be in [0, 1]"),
])
def test_bad_arguments_are_one_line_errors(call, message):
    env = envs.make("lqr-4x2")
    with pytest.raises(ValueError) as err:
        call(env, (np.zeros((2, 4)), np.zeros(2), 0.5, 0.99))
    assert message in str(err.value) and "\n" not in str(err.value), str(err.value)


def test_quadratic_critic_holds_the_exact_value():
    """"quadratic" (jaxmvd/parametrisations/quadratic.py): its weights set from V_t's (P, p, c)
    and fitted by least squares to exact_value at random states both give V_t exactly."""
    from jaxmvd import Config, parametrisations
    env, K, b, sigma, gamma = case("lqr-4x2-noise")
    n = env.observation_size
    cfg = Config()
    critic = parametrisations.make("quadratic", cfg, n, 1)
    assert critic.num_params == parametrisations.num_params("quadratic", cfg, n, 1) == 15
    w0 = critic.init(jax.random.key(0))
    chex.assert_shape(w0, (15, 1))
    xs = np.random.default_rng(6).normal(size=(200, n))
    chex.assert_shape(critic.apply(w0, jnp.asarray(xs[0], jnp.float32)), (1,))
    chex.assert_shape(jax.vmap(critic.apply, (None, 0))(w0, jnp.asarray(xs, jnp.float32)),
                      (200, 1))
    with jax.enable_x64(True):
        P, p, c = (np.asarray(v) for v in env.value_coefficients(K, b, sigma, gamma))
        for t in (0, 17):
            v = np.asarray(env.exact_value(K, b, sigma, gamma, t, xs))
            rows, cols = np.triu_indices(n)
            w = np.concatenate([np.where(rows == cols, 1.0, 2.0) * P[t][rows, cols], p[t],
                                [c[t]]])[:, None]
            np.testing.assert_allclose(critic.apply(jnp.asarray(w), jnp.asarray(xs))[:, 0], v,
                                       rtol=1e-10)
            phi = jax.vmap(jax.jacfwd(critic.apply), (None, 0))(jnp.zeros((15, 1)),
                                                               jnp.asarray(xs))[:, 0, :, 0]
            fit, *_ = np.linalg.lstsq(np.asarray(phi), v, rcond=None)
            np.testing.assert_allclose(fit, w[:, 0], rtol=1e-8, atol=1e-8)
    # the policy may not be quadratic: a one-line error before anything is built
    for what, ok in (("critic", True), ("policy", False)):
        if ok:
            parametrisations.check("quadratic", what, cfg, n, None, None)
        else:
            with pytest.raises(ValueError) as err:
                parametrisations.check("quadratic", what, cfg, n, None, None)
            assert "policy='quadratic' is a critic's" in str(err.value)
            assert "\n" not in str(err.value)


def test_timed_quadratic_critic_fits_the_time_varying_value():
    """With critic_time the quadratic critic's features are phi(x) tau^k (k = 0..3, tau the
    time left, the input's last coordinate): on lqr-4x2 at K = 0, sigma = 0.5, where P_t's
    curvature grows with the time left, the least-squares fit of the exact V_t over the states
    of 100 episodes is within 3% (RMS) on 100 fresh episodes' states. A quadratic of the input
    with tau appended (what the critic was before: no x_i x_j tau term) stays at about 50%."""
    from jaxmvd import Config, parametrisations
    env = envs.make("lqr-4x2")
    n, m, T, gamma = env.observation_size, env.action_size, env.max_episode_steps, 0.99
    K, b, sigma = np.zeros((m, n)), np.zeros(m), np.full(m, 0.5)
    cfg = Config.lqr("lqr-4x2", "mvd", "critic", critic="quadratic", critic_time=True)
    timed = parametrisations.make("quadratic", cfg, n + 1, 1)
    appended = parametrisations.make("quadratic", Config(), n + 1, 1)
    assert timed.num_params == parametrisations.num_params("quadratic", cfg, n + 1, 1) == 60
    assert appended.num_params == 21
    # the memory check counts the built critic: (10 policy + 60 critic) x (1 + Adam's 2) floats
    from jaxmvd.spec import weight_bytes
    assert weight_bytes(cfg, env) == 4 * (10 + 60) * 3 * cfg.num_runs
    rng = np.random.default_rng(3)
    A, B = np.asarray(env.A), np.asarray(env.B)

    def states(episodes):   # (x_t, t) of episodes of the policy, each from x_0 ~ N(0, S0)
        xs, ts = [], []
        x = rng.multivariate_normal(np.zeros(n), np.asarray(env.S0), size=episodes)
        for t in range(T):
            xs.append(x)
            ts.append(np.full(episodes, t))
            x = x @ A.T + (x @ K.T + sigma * rng.standard_normal((episodes, m))) @ B.T
        return np.concatenate(xs), np.concatenate(ts)

    def error(critic, train, test):
        def feats(x, t):   # the critic's features: its Jacobian in its (linear) weights
            inputs = jnp.asarray(np.c_[x, (T - t) / T], jnp.float32)
            jac = jax.vmap(jax.jacfwd(critic.apply), (None, 0))(
                jnp.zeros((critic.num_params, 1)), inputs)
            return np.asarray(jac[:, 0, :, 0], np.float64)
        with jax.enable_x64(True):
            v_train, v_test = (np.asarray(env.exact_value(K, b, sigma, gamma, t, x))
                               for x, t in (train, test))
        w, *_ = np.linalg.lstsq(feats(*train), v_train, rcond=None)
        return np.sqrt(np.mean((feats(*test) @ w - v_test) ** 2) / np.mean(v_test ** 2))

    train, test = states(100), states(100)
    assert error(timed, train, test) < 0.03
    assert error(appended, train, test) > 0.3
