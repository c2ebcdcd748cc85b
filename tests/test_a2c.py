"""algorithm="a2c" (jaxmvd/algorithms/a2c.py): GAE, the env-step budget, the estimators' directions against
the LQR's exact gradient, sweeps over its leaf toggles, bad input, the CLI."""
import json

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import Config, sweep, train
from jaxmvd.algorithms import a2c

SMALL = dict(num_seeds=2, num_envs=4, rollout_length=4, epochs=3, hidden=(16,))


def test_gae_matches_its_recursion_by_hand():
    rng = np.random.default_rng(0)
    delta = rng.normal(size=(6, 3)).astype(np.float32)
    ends = np.zeros((6, 3), np.float32)
    ends[2, 0] = ends[4, 1] = 1.0
    gamma, lam = 0.9, 0.7
    want = np.zeros_like(delta)
    nxt = np.zeros(3, np.float32)
    for t in reversed(range(6)):
        nxt = delta[t] + gamma * lam * (1.0 - ends[t]) * nxt
        want[t] = nxt
    chex.assert_trees_all_close(np.asarray(a2c.gae(jnp.asarray(delta), jnp.asarray(ends),
                                                   gamma, lam)), want, rtol=1e-5)
    # lambda = 0: the TD errors themselves (one-step targets)
    chex.assert_trees_all_close(np.asarray(a2c.gae(jnp.asarray(delta), jnp.asarray(ends),
                                                   gamma, 0.0)), delta)


def test_env_steps_count_every_branch_step():
    pend = envs.make("pendulum")                # L = 200, one action
    base = Config.a2c("pendulum", "sf", num_envs=16, rollout_length=8)
    assert a2c.updates_per_epoch(base, 200) == 25
    assert a2c.env_steps_per_epoch(base, 1, 200) == 16 * 8 * 25
    assert a2c.env_steps_per_epoch(base.replace(estimator="mvd"), 1, 200) == 3 * 16 * 8 * 25
    assert a2c.env_steps_per_epoch(base.replace(estimator="mvd", q_source="rollout",
                                                branch_horizon=3), 1,
                                   200) == (1 + 2 * 3) * 16 * 8 * 25
    learn = base.replace(estimator="mvd", sigma_schedule="learn")
    assert a2c.branch_actions_per_step(learn, 2) == 8          # 2D mean + 2D std branches
    assert a2c.branch_actions_per_step(base.replace(estimator="pathwise"), 1) == 1
    assert a2c.epochs_for_budget(base, pend, 3200 * 10) == 10
    assert a2c.epochs_for_budget(base.replace(estimator="mvd"), pend, 3200 * 10) == 3
    # the Result's count is the same formula, per epoch
    cfg = Config.a2c("lqr-1d", "mvd", policy="linear", **SMALL)
    res = train(cfg, jax.random.key(0))
    per = a2c.env_steps_per_epoch(cfg, 1, 20)
    chex.assert_trees_all_equal(res.env_steps[1, 0], per * np.arange(1.0, 4.0))
    assert res.summary()["env_steps"] == 3 * per and res.summary()["algorithm"] == "a2c"


@pytest.mark.parametrize("estimator, source", [("sf", dict()),
                                               ("mvd", dict(q_source="rollout", branch_horizon=5))])
def test_first_update_points_along_the_true_gradient(estimator, source):
    """On the 1-D LQR the epoch's first update direction agrees with dJ/d(K, b): mean cosine
    well above 0 over runs (a sign or scale slip in the estimator's slot sends it to <= 0)."""
    cfg = Config.a2c("lqr-1d", estimator, policy="linear", critic="mlp", num_seeds=4, epochs=8,
                     actor_lr=1e-2, **source)
    res = train(cfg, jax.random.key(1))
    assert res.grad_cosine is not None and res.probe_cosine is None
    assert np.nanmean(res.grad_cosine[:, 0, :4]) > 0.5
    # and it learns: the last epochs' return above the first's (returns are negative costs)
    assert res.returns[:, 0, -2:].mean() > res.returns[:, 0, 0].mean()


def test_leaf_toggles_sweep_in_one_computation():
    cfg = Config.a2c("lqr-1d", "sf", policy="linear", **SMALL)
    grid = sweep(cfg, jax.random.key(0), gae_lambda=[0.0, 1.0], normalize_advantage=[True, False],
                 sigma_final=[0.1, 0.5])
    assert grid.timings["computations"] == 1
    assert grid.returns.shape[:3] == (2, 2, 2)
    # the toggles change the training (not silently ignored)
    r = grid.returns
    assert not np.allclose(r[0, 0, 0], r[1, 0, 0]) and not np.allclose(r[0, 0, 0], r[0, 1, 0])
    # a point is the train call of that config (same keys)
    one = train(cfg.replace(gae_lambda=1.0, normalize_advantage=False, sigma_final=0.5),
                jax.random.key(0))
    np.testing.assert_allclose(grid.point(gae_lambda=1.0, normalize_advantage=False,
                                          sigma_final=0.5).returns, one.returns, rtol=1e-3)


def test_same_key_same_result_and_devices_do_not_matter():
    cfg = Config.a2c("lqr-4x2", "mvd", policy="linear", **SMALL)
    a = train(cfg, jax.random.key(3))
    again = train(cfg, jax.random.key(3))
    chex.assert_trees_all_equal(a.returns, again.returns)
    # A run's keys do not depend on the devices; float32 rounding does (XLA's order of operations
    # with the lanes per device), which learning amplifies: compared with nothing learned.
    still = cfg.replace(actor_lr=0.0, critic_lr=0.0)
    one, two = (train(still, jax.random.key(3), devices=d)
                for d in (jax.devices()[:1], jax.devices()))
    np.testing.assert_allclose(one.returns, two.returns, rtol=1e-5)
    assert a.grad_variance_per_action.shape == (2, 1, 3, 2) and a.sigma.shape == (2, 1, 3, 2)
    assert not a.diverged


@pytest.mark.parametrize("estimator", ["sf-nobaseline", "mvd-uncoupled", "pathwise"])
def test_every_estimator_trains(estimator):
    cfg = Config.a2c("pendulum", estimator, sigma_schedule="learn", **SMALL)
    res = train(cfg, jax.random.key(0))
    assert np.all(np.isfinite(res.returns)) and res.sigma_grad_variance is not None
    assert res.sigma[0, 0, -1] != res.sigma[0, 0, 0]    # the std is learned


def test_gymnax_reacher_trains_sf_and_mvd():
    pytest.importorskip("gymnax")
    for kind in ("sf", "mvd"):
        res = train(Config.a2c("gymnax:Reacher-misc", kind, **SMALL), jax.random.key(0))
        assert np.all(np.isfinite(res.returns)) and res.eval_returns.shape == (2, 1, 3)


@pytest.mark.parametrize("changes, message", [
    (dict(algorithm="ppo"), "algorithm='ppo' is unknown"),
    (dict(num_envs=0), "num_envs=0 must be an integer >= 1"),
    (dict(rollout_length=2.5), "rollout_length=2.5 must be an integer"),
    (dict(gae_lambda=1.5), "gae_lambda=1.5 must be <= 1"),
    (dict(normalize_advantage="yes"), "normalize_advantage='yes' must be True or False"),
    (dict(q_source="rollout", branch_horizon=3, estimator="sf"),
     "branch_horizon=3 needs MVD's branches"),
    (dict(branch_horizon=3), "branch_horizon=3 applies to q_source='rollout' only"),
    (dict(probe="mixed"), "probe='mixed' is algorithm 'ac''s"),
])
def test_bad_a2c_values_are_one_line_errors(changes, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        train(Config.a2c("pendulum", "mvd").replace(**changes), jax.random.key(0))


@pytest.mark.parametrize("field, value", [("num_envs", 4), ("rollout_length", 2),
                                          ("gae_lambda", 0.5)])
def test_a2c_fields_are_refused_with_algorithm_ac(field, value):
    with pytest.raises(ValueError, match=f"{field}=.* applies to algorithm='a2c' only"):
        Config.paper("pendulum", "mvd", **{field: value}).validate()


def test_cli_a2c_writes_env_step_plot(tmp_path, capsys):
    from jaxmvd import run
    out = tmp_path / "run"
    assert run.main(["--env", "lqr-1d", "--estimator", "sf,mvd", "--algorithm", "a2c",
                     "--num-envs", "4", "--rollout-length", "4", "--seeds", "2",
                     "--epochs", "2", "--hidden", "16", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["mvd"]["env_steps"] == 3 * summary["sf"]["env_steps"]
    assert (out / "returns_env_steps.png").stat().st_size > 0
    config = json.loads((out / "config.json").read_text())["configs"]["sf"]
    assert config["algorithm"] == "a2c" and config["policy"] == "mlp"    # --preset a2c implied
    capsys.readouterr()
    assert run.main(["--algorithm", "a2c", "--num-envs", "0", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "num_envs=0" in err[0]
