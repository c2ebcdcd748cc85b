"""q_source (issue 25): the actor's Q from rollouts or the LQR's exact Q. The estimators' whole-
episode draws against `env.exact_gradient` (an independent closed form), common random numbers
in MVD's rollout branches, and the one-line errors of what does not apply."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import Config, trainer
from jaxmvd.algorithms import shared
from jaxmvd.algorithms.general_ac import GeneralAC
from jaxmvd.spec import env_spec


def runner_for(cfg, env):
    return GeneralAC(cfg, env, env_spec(env, cfg))


def params_at(runner, cfg, K, b):
    """One run's Params with the linear policy's theta = {w = K', b}."""
    keys = jax.random.split(jax.random.key(0), 1)
    p = shared.initial_params(runner, cfg, jnp.log(jnp.full((1,), cfg.sigma_init)), keys)
    p = jax.tree.map(lambda x: x[0], p)
    return p._replace(theta=dict(w=jnp.asarray(K, jnp.float32).T, b=jnp.asarray(b, jnp.float32)))


def probe(cfg, K=((-0.3,),), b=(0.2,), env=None):
    env = env or envs.make(cfg.env)
    run = runner_for(cfg, env)
    params = params_at(run, cfg, K, b)
    sigma = jnp.full((run.action_dim,), cfg.sigma_init, jnp.float32)
    fn = jax.jit(lambda k: run.truth_probe(cfg, shared.nets(run, cfg), shared.optimisers(cfg),
                                           params, sigma, k))
    return fn(jax.random.key(3))


@pytest.mark.parametrize("estimator,source", [("sf", "rollout"), ("mvd", "rollout"),
                                              ("mvd", "oracle"), ("sf", "oracle"),
                                              ("pathwise", "oracle")])
def test_rollout_and_oracle_draws_are_unbiased_against_the_exact_gradient(estimator, source):
    # lqr-1d at K = -0.3, b = 0.2, sigma 0.5; 1500 whole-episode draws of sum_t gamma^t g_t:
    # an unbiased mean lies within ~2 noise floors of g* (2 coordinates), never 4
    cfg = Config.lqr("lqr-1d", estimator, q_source=source, truth_samples=1500)
    truth, out = probe(cfg)
    floor, bias = float(out["probe_noise_floor"]), float(out["probe_bias"])
    assert 0 < floor < 0.2, floor
    assert bias < 4 * floor, (bias, floor)
    assert float(out["probe_cosine"]) > 0.95


def test_a_biased_q_is_caught_by_the_same_test():
    # rollout with one branch step and the (zero-initialised) critic's bootstrap: Q+ - Q- is the
    # immediate reward's difference only, far from the truth by many noise floors
    cfg = Config.lqr("lqr-1d", "mvd", q_source="rollout", branch_horizon=1, truth_samples=1500)
    _, out = probe(cfg)
    assert float(out["probe_bias"]) > 10 * float(out["probe_noise_floor"]), out


def test_common_random_numbers_cancel_where_the_futures_are_identical():
    # action coordinate 1 does not move the state (B's column 1 is 0), process noise on: with the
    # same key the + and - branches of coordinate 1 have identical futures, so Q+ - Q- is the
    # immediate reward's difference -(a+_1^2 - a-_1^2) exactly (R = I); other keys would not give it
    env = envs.LQR(A=[[1.0]], B=[[1.0, 0.0]], Q=[[1.0]], R=np.eye(2), S0=[[1.0]],
                   max_episode_steps=10, noise_cov=[[0.3]])
    cfg = Config.lqr("lqr-1d", "mvd", q_source="rollout", sigma_init=0.7)
    run = runner_for(cfg, env)
    actor, critic = shared.nets(run, cfg)
    params = params_at(run, cfg, [[-0.5], [0.4]], [0.1, -0.2])
    value_at = shared.timed_value_fn(run, cfg, critic, params.eta)
    state = env.reset_to(jnp.array([0.8]), jax.random.key(5))
    sigma = jnp.array([0.7, 0.7])
    a_plus, a_minus = jnp.array([0.3, 1.1]), jnp.array([0.3, -0.6])

    @jax.jit
    def q(a, key):
        return run.rollout_q(cfg, actor, value_at, params.theta, sigma, state, 2, a, key)
    k = jax.random.key(9)
    diff = float(q(a_plus, k) - q(a_minus, k))
    np.testing.assert_allclose(diff, -(1.1**2 - 0.6**2), rtol=1e-5, atol=1e-5)
    other = float(q(a_plus, k) - q(a_minus, jax.random.key(10)))
    assert abs(other + (1.1**2 - 0.6**2)) > 1e-2, other


def test_the_episode_pairs_each_coordinates_branches():
    # through a training-free probe episode on that env: coordinate 1's draws of d/db_1 are then
    # exactly sum_t gamma^t c (r(a+) - r(a-)) = -c sum_t gamma^t ((mu+sW)^2 - (mu-sW')^2), whose
    # spread is that of the Weibull draws only; without the pairing the futures' noise adds to it
    env = envs.LQR(A=[[1.0]], B=[[1.0, 0.0]], Q=[[1.0]], R=np.eye(2), S0=[[1.0]],
                   max_episode_steps=10, noise_cov=[[0.3]])
    cfg = Config.lqr("lqr-1d", "mvd", q_source="rollout", truth_samples=400)
    run = runner_for(cfg, env)
    params = params_at(run, cfg, [[-0.5], [0.0]], [0.1, 0.0])
    sigma = jnp.full((2,), 0.5)
    nets, txs = shared.nets(run, cfg), shared.optimisers(cfg)
    draws = jax.jit(jax.vmap(lambda k: run.episode(cfg, nets, txs, params, env.reset(k), sigma,
                                                   jax.random.fold_in(k, 1), frozen=True).g_sum))(
        jax.random.split(jax.random.key(0), 400))
    # mu_1 = 0 (K row 1 and b_1 are 0): (sW)^2 - (sW')^2 = 0 for the coupled W = W'
    np.testing.assert_allclose(np.asarray(draws["b"][:, 1]), 0.0, atol=1e-5)
    np.testing.assert_allclose(np.asarray(draws["w"][:, :, 1]), 0.0, atol=1e-5)
    assert np.std(np.asarray(draws["b"][:, 0])) > 0.01


@pytest.mark.parametrize("cfg,env,match", [
    (Config(env="pendulum", policy="linear", critic="linear", q_source="oracle"), None,
     "q_source='oracle' needs an env with exact_q"),
    (Config(env="lqr-1d", policy="mlp", critic="linear", q_source="oracle"), None,
     "q_source='oracle' needs policy='linear'"),
    (Config(env="lqr-1d", policy="linear", critic="linear", q_source="oracle", episode_length=10),
     None, "episode_length = the env's horizon 20"),
    (Config(env="lqr-1d", policy="linear", critic="linear", estimator="pathwise",
            q_source="rollout"), None, "estimator='pathwise' is not supported"),
    (Config(env="lqr-1d", policy="linear", critic="rbf", critic_time=True), None,
     "critic_time=True with critic='rbf'"),
    (Config(env="lqr-1d", policy="linear", critic="linear", branch_horizon=3), None,
     "branch_horizon=3 applies to q_source='rollout' only"),
    (Config(env="lqr-1d", policy="linear", critic="linear", estimator="sf", q_source="rollout",
            branch_horizon=3), None, "needs MVD's branches"),
    (Config(env="lqr-1d", policy="linear", critic="linear", truth_samples=1), None,
     "truth_samples"),
    (Config(env="lqr-1d", policy="linear", critic="linear", q_source="rollout",
            critic_first=True), None, "critic_first=True applies to q_source='critic' only"),
    (Config(env="lqr-1d", policy="linear", critic="linear", q_source="oracle", probe="mixed"),
     None, "probe='mixed' applies to q_source='critic' only"),
    (Config(env="pendulum", policy="linear", critic="linear", q_source="rollout",
            episode_length=2000), None, "set a branch_horizon, e.g. 1048"),
    (Config(env="lqr-1d", q_source="sample"), None, "q_source='sample' is unknown"),
])
def test_what_does_not_apply_is_a_one_line_error(cfg, env, match):
    with pytest.raises(ValueError, match=match) as err:
        trainer.check(cfg, env)
    assert "\n" not in str(err.value)


def test_the_lqr_preset_is_valid_for_every_source_and_estimator():
    for source in ("critic", "rollout", "oracle"):
        for estimator in ("sf", "sf-nobaseline", "mvd", "mvd-uncoupled", "pathwise"):
            if source == "rollout" and estimator == "pathwise":
                continue
            cfg = Config.lqr("lqr-4x2", estimator, q_source=source)
            trainer.check(cfg)
            assert cfg.general and cfg.policy == "linear" and cfg.critic_time
