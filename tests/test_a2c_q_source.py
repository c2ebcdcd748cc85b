"""algorithm="a2c" with q_source "rollout" and "oracle" (jaxmvd/algorithms/a2c.py): the first
update's direction against the LQR's exact gradient, common random numbers in the branches,
branches stopping at the episode's end, the env-step count, and the one-line refusals."""
import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import Config, algorithms, train, trainer
from jaxmvd.algorithms import a2c, shared
from envs.lqr import LQR


def lqr_cfg(estimator, q_source, **changes):
    base = dict(policy="linear", critic="mlp", hidden=(16,), num_seeds=4, epochs=1,
                actor_lr=1e-2, bootstrap_on_truncation=False, q_source=q_source)
    base.update(changes)
    return Config.a2c("lqr-1d", estimator, **base)


@pytest.mark.parametrize("estimator, q_source, changes, least", [
    ("sf", "rollout", {}, 0.7),
    ("mvd", "rollout", dict(branch_horizon=None), 0.9),
    ("sf", "oracle", {}, 0.9),
    ("mvd", "oracle", {}, 0.9),
])
def test_first_update_points_along_the_exact_gradient(estimator, q_source, changes, least):
    """With Q from returns or the exact Q, the epoch's first update direction (a batch of
    E T = 128 samples) is close to dJ/d(K, b) itself, which a time-blind learned critic at its
    initialisation is not (issue 25): the mean cosine over 16 runs. SF's returns are the
    noisiest signal: over 64 runs its cosine measured 0.89-0.90 on average with a standard
    deviation of 0.20-0.26 (a mean of 16 runs: about 0.06), MVD's 0.98 (0.02), the oracle's
    0.98 (0.03)."""
    res = train(lqr_cfg(estimator, q_source, num_seeds=16, **changes), jax.random.key(1))
    assert np.mean(res.grad_cosine) > least, res.grad_cosine


def branch_values(cfg, env, t_env, key=0):
    """One env_step of cfg's runner on env at its reset state with step count t_env: the
    executed action, the branch actions' first rewards, and branch_ret / branch_disc."""
    runner = algorithms.make_runner(cfg, env)
    nets = shared.nets(runner, cfg)
    k_init, k_reset, k_step = jax.random.split(jax.random.key(key), 3)
    theta = nets[0].init(k_init)
    theta = dict(w=theta["w"] + 0.3, b=theta["b"] + 0.1)   # actions that depend on x
    eta = nets[1].init(k_init)
    sigma = jnp.full((runner.action_dim,), 0.5)
    state = env.reset(k_reset)
    _, out = runner.env_step(cfg, nets, theta, eta, sigma, state, jnp.int32(t_env), k_step)
    return out


@pytest.mark.parametrize("schedule", ["std", "learn"])
def test_plus_and_minus_branches_share_their_random_numbers(schedule):
    """With B = 0 the action does not move the state: with the same policy noise and the same
    process noise after the branch, a coordinate's + and - branches see the same states and
    actions from their second step on, so Q+ - Q- of a 4-step branch is that of its first step
    (horizon 1, the same first actions) exactly; independent noise per branch would leave three
    steps of noise in it."""
    env = LQR(A=0.9 * np.eye(2), B=np.zeros((2, 2)), Q=np.eye(2), R=np.diag([1.0, 2.0]),
              S0=np.eye(2), max_episode_steps=10, noise_cov=0.1 * np.eye(2))
    cfg = Config.a2c("lqr-4x2", "mvd", policy="linear", critic="linear", q_source="rollout",
                     branch_horizon=4, sigma_schedule=schedule)
    long, one = (branch_values(c, env, 0) for c in (cfg, cfg.replace(branch_horizon=1)))
    pairs = lambda x: np.asarray(x).reshape((-1, 2, 2) + np.shape(x)[1:])  # noqa: E731
    ret, ret_one = pairs(long["branch_ret"]), pairs(one["branch_ret"])    # (blocks, +/-, i)
    assert ret.shape[0] == (2 if schedule == "learn" else 1)
    chex.assert_trees_all_close(ret[:, 0] - ret[:, 1], ret_one[:, 0] - ret_one[:, 1],
                                atol=1e-4)
    assert np.all(np.abs(ret - ret_one) > 1e-2)        # the later steps did add rewards
    obs = pairs(long["branch_obs"])                     # and both bootstrap from one state
    chex.assert_trees_all_close(obs[:, 0], obs[:, 1], atol=1e-6)


def test_a_branch_stops_at_the_time_limit():
    """From a step one before the time limit a branch of horizon 4 runs one step after its
    first, as a branch of horizon 2 from the episode's start does (same noise), and does not
    bootstrap without bootstrap_on_truncation (the horizon-2 branch bootstraps gamma^2 V)."""
    env = envs.make("lqr-1d")
    cfg = Config.a2c("lqr-1d", "mvd", policy="linear", critic="linear", q_source="rollout",
                     branch_horizon=4, bootstrap_on_truncation=False, gamma=0.9)
    late = branch_values(cfg, env, 18)
    early = branch_values(cfg.replace(branch_horizon=2), env, 0)
    chex.assert_trees_all_close(late["branch_ret"], early["branch_ret"], rtol=1e-6)
    chex.assert_trees_all_equal(np.asarray(late["branch_disc"]), np.zeros(2, np.float32))
    chex.assert_trees_all_close(early["branch_disc"], np.full(2, 0.81, np.float32), rtol=1e-6)
    # with bootstrap_on_truncation the late branch bootstraps from the time limit's state
    boot = branch_values(cfg.replace(bootstrap_on_truncation=True), env, 18)
    chex.assert_trees_all_close(boot["branch_disc"], np.full(2, 0.81, np.float32), rtol=1e-6)
    chex.assert_trees_all_close(boot["branch_obs"], early["branch_obs"], rtol=1e-6)


def test_mvd_rollout_of_horizon_one_is_the_critic():
    """branch_horizon=1 is r + gamma V(s'): the same training as q_source 'critic'."""
    cfg = Config.a2c("lqr-1d", "mvd", policy="linear", critic="linear", num_seeds=2, epochs=2)
    a = train(cfg, jax.random.key(0))
    b = train(cfg.replace(q_source="rollout", branch_horizon=1), jax.random.key(0))
    chex.assert_trees_all_equal(a.returns, b.returns)


def test_env_steps_count_the_branch_steps_as_run():
    base = Config.a2c("lqr-4x2", "mvd", policy="linear", num_envs=4, rollout_length=5)
    per = 4 * 5 * updates(base)                                 # E T per update x updates
    count = lambda cfg: a2c.env_steps_per_epoch(cfg, 2, 30)    # noqa: E731  (D = 2, L = 30)
    assert count(base) == per * (1 + 4)                         # 2D branches, one step each
    assert count(base.replace(q_source="rollout", branch_horizon=3)) == per * (1 + 4 * 3)
    assert count(base.replace(q_source="rollout")) == per * (1 + 4 * 30)        # None: L
    assert count(base.replace(q_source="rollout", branch_horizon=99)) == per * (1 + 4 * 30)
    assert count(base.replace(q_source="rollout", sigma_schedule="learn")) == per * (1 + 8 * 30)
    assert count(base.replace(q_source="oracle")) == per                  # nothing simulated
    assert count(base.replace(estimator="sf", q_source="rollout")) == per
    assert a2c.horizon(base.replace(q_source="rollout", branch_horizon=3)) == 3
    with pytest.raises(ValueError, match="needs the episode length"):
        a2c.horizon(base.replace(q_source="rollout"))
    # the Result counts the same, and the branch loop runs that many steps
    cfg = lqr_cfg("mvd", "rollout", num_seeds=1, epochs=1, num_envs=2, rollout_length=4)
    res = train(cfg, jax.random.key(0))
    assert res.env_steps[0, 0, 0] == a2c.env_steps_per_epoch(cfg, 1, 20) == 5 * 2 * 4 * (1 + 40)


def updates(cfg):
    return a2c.updates_per_epoch(cfg, 30)


@pytest.mark.parametrize("changes, message", [
    (dict(env="pendulum", q_source="oracle"), "q_source='oracle' needs an env with exact_q "
     "and exact_value"),
    (dict(q_source="oracle", policy="mlp"), "q_source='oracle' needs policy='linear'"),
    (dict(q_source="oracle", episode_length=10), "q_source='oracle' needs episode_length = "
     "the env's horizon 20"),
    (dict(q_source="rollout", estimator="pathwise"), "q_source='rollout' with "
     "estimator='pathwise' is not built"),
    (dict(critic_time=True), "critic_time=True is not built for algorithm='a2c'"),
    (dict(truth_samples=10), "truth_samples=10 is algorithm 'ac''s truth probe"),
    # the one budget rule of jaxmvd.spec, as under "ac": 2 x 1 x 2000^2 steps > 2^22
    (dict(env="pendulum", q_source="rollout", episode_length=2000), "set a branch_horizon, "
     "e.g. 1048"),
])
def test_values_that_do_not_apply_are_one_line_errors(changes, message):
    cfg = Config.a2c("lqr-1d", "mvd", policy="linear").replace(**changes)
    with pytest.raises(ValueError) as info:
        train(cfg, jax.random.key(0))
    assert message in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("env_name, horizon", [("lqr-1d", 20), ("lqr-4x2", 30)])
def test_the_lqr_preset_under_a2c_updates_from_whole_episodes(env_name, horizon):
    # Config.lqr(algorithm="a2c"): 16 whole episodes per update (rollout_length = T), the
    # returns as the critic's targets, no normalisation, no critic_time (refused by a2c);
    # every estimator and source it allows passes the checks, and an override still wins
    for source in ("critic", "rollout", "oracle"):
        for estimator in ("sf", "sf-nobaseline", "mvd", "mvd-uncoupled", "pathwise"):
            if source == "rollout" and estimator == "pathwise":
                continue
            cfg = Config.lqr(env_name, estimator, q_source=source, algorithm="a2c")
            trainer.check(cfg)
            assert (cfg.algorithm, cfg.num_envs, cfg.rollout_length, cfg.gae_lambda,
                    cfg.normalize_advantage, cfg.critic_time) == ("a2c", 16, horizon, 1.0,
                                                                  False, False)
            assert (cfg.policy, cfg.critic, cfg.actor_lr, cfg.epochs) == ("linear",
                                                                          "quadratic", 1e-2, 200)
            assert a2c.updates_per_epoch(cfg, horizon) == 1
    assert Config.lqr(env_name, "sf", algorithm="a2c", num_envs=4).num_envs == 4
    assert Config.lqr(env_name, "sf").algorithm == "ac"


def test_a2c_reports_the_exact_return_of_each_epochs_starting_policy():
    # true_return: J at sigma = 0 of the epoch's starting (K, b) (K = 0, b = 0 at epoch 0),
    # true_return_sigma at the epoch's sigma; with actor_lr = 0 the policy never moves, so J
    # stays and only sigma's annealing moves true_return_sigma
    env = envs.make("lqr-4x2")
    zero = np.zeros((2, 4)), np.zeros(2)
    cfg = Config.lqr("lqr-4x2", "sf", q_source="rollout", algorithm="a2c", num_envs=2,
                     num_seeds=2, epochs=3)
    r = train(cfg, jax.random.key(0))
    assert r.true_return.shape == r.true_return_sigma.shape == (2, 1, 3)
    np.testing.assert_allclose(r.true_return[..., 0], env.exact_return(*zero, np.zeros(2),
                                                                       0.99), rtol=1e-5)
    np.testing.assert_allclose(r.true_return_sigma[..., 0], env.exact_return(
        *zero, np.full(2, 0.5), 0.99), rtol=1e-5)
    assert np.all(r.true_return[..., 1:] != r.true_return[..., :1])     # the policy moved
    still = train(cfg.replace(actor_lr=0.0), jax.random.key(0))
    np.testing.assert_allclose(still.true_return, still.true_return[..., :1].repeat(3, -1),
                               rtol=1e-6)
    np.testing.assert_allclose(still.true_return_sigma[..., -1], env.exact_return(
        *zero, np.full(2, float(still.sigma[0, 0, -1].mean())), 0.99), rtol=1e-5)
    assert "true_return_median" in r.summary()
