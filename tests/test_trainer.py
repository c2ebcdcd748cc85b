"""The trainer: Result contract, determinism, chunking, validation, divergence, learning, custom envs.

Every `train` call compiles (about 5 s on 2 CPU cores), so the runs are small and shared through a
cache where a test only reads them.
"""
from __future__ import annotations

import math
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats as scipy_stats

import envs  # first: it silences the line mujoco prints when brax is imported
from jaxmvd import ESTIMATORS, Config, Result, train
from brax.envs.base import Env  # noqa: E402,I001  (brax's own Env class, not ours)

# A small run: 3 seeds x 2 repeats x 5 epochs of 30 steps, 4^3 = 64 features.
SMALL = Config(env="pendulum", estimator="mvd", num_seeds=3, num_repeats=2, epochs=5,
               episode_length=30, rbf_per_dim=4, rbf_width=0.3)
# A config that learns Pendulum within 100 epochs (found empirically; the paper's settings first
# get worse for ~250 epochs): fewer, wider features, a fast critic and a short horizon.
LEARN = Config(env="pendulum", estimator="mvd", num_seeds=6, num_repeats=1, epochs=100,
               episode_length=200, rbf_per_dim=7, rbf_width=0.3, gamma=0.9, critic_lr=0.1,
               actor_lr=1e-3)
# MountainCar with the registered 999-step limit: MVD reaches the flag within 20 epochs.
MOUNTAIN = Config(env="mountaincar", estimator="mvd", num_seeds=5, num_repeats=1, epochs=20,
                  rbf_per_dim=7, rbf_width=0.3, critic_lr=0.1, actor_lr=1e-2)

_CACHE: dict = {}


def run(cfg: Config, seed: int = 0) -> Result:
    """train(cfg, key(seed)), cached: tests that share a run must not mutate it."""
    if (cfg, seed) not in _CACHE:
        _CACHE[(cfg, seed)] = train(cfg, jax.random.key(seed))
    return _CACHE[(cfg, seed)]


def assert_same_result(a: Result, b: Result, exact=True):
    for name in ("returns", "eval_returns", "grad_variance", "actor_weights", "critic_weights",
                 "diverged_epoch"):
        x, y = getattr(a, name), getattr(b, name)
        if exact:
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-5, err_msg=name)


# ------------------------------------------------------------------------------------------------
# The Result contract
# ------------------------------------------------------------------------------------------------
def test_result_shapes_and_types():
    r = run(SMALL)
    s, p, e, f = 3, 2, 5, 4**3
    assert r.config == SMALL
    for name in ("returns", "eval_returns", "grad_variance"):
        arr = getattr(r, name)
        assert isinstance(arr, np.ndarray), name
        assert arr.shape == (s, p, e), (name, arr.shape)
        assert np.all(np.isfinite(arr)), name
    for name in ("actor_weights", "critic_weights"):
        arr = getattr(r, name)
        assert isinstance(arr, np.ndarray), name
        assert arr.shape == (s, p, f), (name, arr.shape)
        assert np.any(arr != 0), f"{name} never moved"
    assert r.diverged_epoch.shape == (s, p)
    np.testing.assert_array_equal(r.diverged_epoch, -1)
    assert not r.diverged and r.diverged_runs() == []
    assert np.all(r.grad_variance >= 0)
    # Pendulum rewards are -cost with cost in [0, pi^2 + 0.1 * 64 + 0.001 * 4]
    worst = -(math.pi**2 + 6.4 + 0.004) * SMALL.episode_length
    assert np.all(r.returns <= 0) and np.all(r.returns >= worst)
    assert np.all(r.eval_returns <= 0) and np.all(r.eval_returns >= worst)
    for k in ("compile_seconds", "run_seconds", "cpu_seconds"):
        assert r.timings[k] >= 0
    assert r.env_info["episode_length"] == 30
    assert r.env_info["num_features"] == f


def test_summary_fields():
    r = run(SMALL)
    summ = r.summary(last=3)
    assert summ["env"] == "pendulum" and summ["estimator"] == "mvd"
    assert summ["num_runs"] == 6 and summ["last_epochs"] == 3 and summ["ci_units"] == "seeds"
    assert summ["diverged_runs"] == []
    units = r.returns[..., -3:].mean(axis=-1).mean(axis=1)  # per seed, repeats averaged
    np.testing.assert_allclose(summ["reward_mean"], units.mean(), rtol=1e-6)
    half = scipy_stats.t.ppf(0.975, 2) * units.std(ddof=1) / math.sqrt(3)
    np.testing.assert_allclose(summ["reward_ci95"], half, rtol=1e-6)
    assert summ["last_epochs"] == 3
    assert r.summary(last=1000)["last_epochs"] == 5


# ------------------------------------------------------------------------------------------------
# Keys, determinism, chunks
# ------------------------------------------------------------------------------------------------
def test_same_key_is_bit_identical():
    assert_same_result(run(SMALL), train(SMALL, jax.random.key(0)))


def test_runs_differ_between_seeds_repeats_and_keys():
    r = run(SMALL)
    flat = r.returns.reshape(6, -1)
    for i in range(6):
        for j in range(i):
            assert not np.array_equal(flat[i], flat[j]), (i, j)
    other = run(SMALL, seed=1)
    assert not np.any(other.returns == r.returns)


def test_legacy_prng_key_gives_the_typed_key_result():
    """jax.random.key(0) and PRNGKey(0) hold the same key data, so they must train identically."""
    legacy = train(SMALL, jax.random.PRNGKey(0))
    assert_same_result(run(SMALL), legacy)


def test_run_key_scheme_is_independent_of_the_number_of_runs():
    """Run (seed, repeat) uses fold_in(fold_in(key, seed), repeat): a 1 x 1 config reproduces
    run (0, 0) of the 3 x 2 one (to float tolerance: the vmap width may change XLA's code)."""
    one = train(SMALL.replace(num_seeds=1, num_repeats=1), jax.random.key(0))
    full = run(SMALL)
    np.testing.assert_allclose(one.returns[0, 0], full.returns[0, 0], rtol=1e-5)
    np.testing.assert_allclose(one.actor_weights[0, 0], full.actor_weights[0, 0],
                               rtol=1e-4, atol=1e-6)


def test_chunked_training_matches_one_chunk_and_calls_back():
    progress = []
    chunked = train(SMALL, jax.random.key(0), chunk_epochs=2, callback=progress.append)
    assert_same_result(run(SMALL), chunked)
    assert [p["epochs_done"] for p in progress] == [2, 4, 5]
    assert all(p["epochs"] == 5 for p in progress)
    for p in progress:
        np.testing.assert_allclose(p["mean_return"],
                                   chunked.returns[..., p["epochs_done"] - 1].mean(), rtol=1e-5)
    elapsed = [p["elapsed"] for p in progress]
    assert all(b >= a for a, b in zip(elapsed, elapsed[1:]))


def test_chunk_epochs_must_be_positive():
    with pytest.raises(ValueError, match="chunk_epochs"):
        train(SMALL, jax.random.key(0), chunk_epochs=0)


# ------------------------------------------------------------------------------------------------
# Validation: ValueError naming the value, before anything compiles
# ------------------------------------------------------------------------------------------------
BAD = [
    (dict(env="cartpole"), "cartpole"),
    (dict(estimator="reinforce"), "reinforce"),
    (dict(epochs=0), "epochs=0"),
    (dict(num_seeds=0), "num_seeds=0"),
    (dict(num_repeats=-1), "num_repeats=-1"),
    (dict(num_seeds=2.0), "num_seeds=2.0"),
    (dict(episode_length=0), "episode_length=0"),
    (dict(actor_lr=-1e-3), "actor_lr=-0.001"),
    (dict(critic_lr=float("nan")), "critic_lr=nan"),
    (dict(sigma_final=0.0), "sigma_final=0.0"),
    (dict(sigma_final=-0.1), "sigma_final=-0.1"),
    (dict(sigma_init=0.0), "sigma_init=0.0"),
    (dict(gamma=1.5), "gamma=1.5"),
    (dict(gamma=-0.1), "gamma=-0.1"),
    (dict(sigma_schedule="linear"), "linear"),
    (dict(rbf_width=0.0), "rbf_width=0.0"),
    (dict(rbf_per_dim=0), "rbf_per_dim=0"),
    (dict(max_grad_norm=0.0), "max_grad_norm=0.0"),
    (dict(grad_variance_samples=1), "grad_variance_samples=1"),
    (dict(mvd_constant="yes"), "mvd_constant='yes'"),
    # 400^3 = 6.4e7 features, x 2 weight vectors x 4 bytes x 30 runs = 15 GiB: the memory check
    (dict(rbf_per_dim=400, num_seeds=10, num_repeats=3), "rbf_per_dim=400"),
]


@pytest.mark.parametrize("overrides,named", BAD, ids=[b[1] for b in BAD])
def test_bad_config_raises_fast_naming_the_value(overrides, named):
    cfg = SMALL.replace(**overrides)
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as info:
        train(cfg, jax.random.key(0))
    assert time.perf_counter() - t0 < 2.0, "validation must run before compiling"
    assert named in str(info.value), str(info.value)


def test_validate_accepts_edge_values():
    SMALL.replace(gamma=1.0, actor_lr=0.0, critic_lr=0.0).validate()
    SMALL.replace(gamma=0.0, max_grad_norm=1e-9, sigma_schedule="variance").validate()
    Config().validate()
    for est in ESTIMATORS:
        Config.paper("pendulum", est).validate()
        Config.paper("mountaincar", est).validate()


def test_paper_config_follows_the_authors_code():
    cfg = Config.paper("pendulum", "sf", epochs=7)
    assert cfg.env == "pendulum-v0" and cfg.estimator == "sf" and cfg.epochs == 7
    assert cfg.max_grad_norm is None and cfg.sigma_schedule == "std"
    # c as Algorithm 2 writes it (Table 2 fits code with c); the public code's slips left out
    assert cfg.mvd_constant is True and cfg.bootstrap_on_truncation is False
    assert (cfg.mvd_branch_state, cfg.probe) == ("current", "frozen")
    assert cfg.critic_first is True
    assert (cfg.actor_lr, cfg.critic_lr, cfg.gamma) == (1e-4, 5e-3, 0.99)
    assert (cfg.sigma_init, cfg.sigma_final, cfg.rbf_per_dim, cfg.rbf_width) == (0.5, 0.1, 15, 0.1)
    assert (cfg.num_seeds, cfg.num_repeats, cfg.epochs) == (10, 3, 7)


# ------------------------------------------------------------------------------------------------
# Divergence
# ------------------------------------------------------------------------------------------------
class Delegating(Env):
    """A brax Env that is not one of ours: it only delegates to an inner env."""

    def __init__(self, inner, bounds=True, limit=True):
        self._inner = inner
        if bounds:
            self.observation_low = np.array(inner.observation_low)
            self.observation_high = np.array(inner.observation_high)
        if limit:
            self.max_episode_steps = inner.max_episode_steps

    def reset(self, rng):
        return self._inner.reset(rng)

    def step(self, state, action):
        return self._inner.step(state, action)

    @property
    def observation_size(self):
        return self._inner.observation_size

    @property
    def action_size(self):
        return self._inner.action_size

    @property
    def backend(self):
        return "jax"


class Poisoned(Delegating):
    """Pendulum whose episode yields NaN rewards when it starts with theta > 2.6 (p ~ 8.6%)."""

    def reset(self, rng):
        s = self._inner.reset(rng)
        theta = jnp.arctan2(s.obs[1], s.obs[0])
        return s.replace(info={**s.info, "poison": (theta > 2.6).astype(jnp.float32)})

    def step(self, state, action):
        nxt = self._inner.step(state, action)
        return nxt.replace(reward=jnp.where(state.info["poison"] > 0, jnp.nan, nxt.reward))


def test_all_runs_diverge_reported_and_summary_is_nan():
    cfg = SMALL.replace(critic_lr=1e6)
    r = train(cfg, jax.random.key(0))
    assert r.diverged
    assert np.all(r.diverged_epoch >= 0) and np.all(r.diverged_epoch < cfg.epochs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy's "mean of empty slice"
        summ = r.summary(last=3)
    assert math.isnan(summ["reward_mean"])
    assert math.isnan(summ["grad_variance_median"])
    assert len(summ["diverged_runs"]) == cfg.num_runs
    assert {(d["seed"], d["repeat"]) for d in summ["diverged_runs"]} == {
        (s, p) for s in range(3) for p in range(2)}


def test_partial_divergence_is_excluded_and_listed():
    cfg = SMALL.replace(num_seeds=4, num_repeats=2, epochs=10)
    r = train(cfg, jax.random.key(0), env=Poisoned(envs.make("pendulum")))
    d = r.diverged_epoch
    assert d.shape == (4, 2)
    ok = d < 0
    assert ok.any() and (~ok).any(), f"want a mix of diverged and healthy runs, got {d}"
    # diverged_epoch is the first epoch with a non-finite return (the poisoned episode)
    for s in range(4):
        for p in range(2):
            finite = np.isfinite(r.returns[s, p])
            if ok[s, p]:
                assert finite.all()
                assert np.isfinite(r.actor_weights[s, p]).all()
            else:
                assert finite[: d[s, p]].all() and not finite[d[s, p]], (s, p, d[s, p])
    listed = {(x["seed"], x["repeat"]): x["epoch"] for x in r.diverged_runs()}
    assert listed == {(s, p): int(d[s, p]) for s in range(4) for p in range(2) if not ok[s, p]}

    last = 4
    summ = r.summary(last=last)
    assert summ["diverged_runs"] == r.diverged_runs()
    # Independent: per seed, the mean over its healthy repeats; seeds without one drop out.
    window = r.returns[..., -last:].mean(axis=-1)
    units = np.array([window[s][ok[s]].mean() for s in range(4) if ok[s].any()])
    assert np.all(np.isfinite(units))
    assert math.isfinite(summ["reward_mean"])
    np.testing.assert_allclose(summ["reward_mean"], units.mean(), rtol=1e-6)
    if len(units) >= 2:
        half = scipy_stats.t.ppf(0.975, len(units) - 1) * units.std(ddof=1) / math.sqrt(len(units))
        np.testing.assert_allclose(summ["reward_ci95"], half, rtol=1e-6)


def _result_with(returns, diverged, num_seeds, num_repeats):
    e = returns.shape[-1]
    cfg = SMALL.replace(num_seeds=num_seeds, num_repeats=num_repeats, epochs=e)
    z = np.zeros((num_seeds, num_repeats, 2))
    return Result(config=cfg, returns=returns, eval_returns=returns, grad_variance=np.ones_like(returns),
                  actor_weights=z, critic_weights=z, diverged_epoch=np.asarray(diverged),
                  timings=dict(compile_seconds=1.0, run_seconds=1.0, cpu_seconds=1.0), env_info={})


def test_summary_units_on_synthetic_results():
    """Result.summary on hand-made arrays: seeds are the CI units, each the mean of its healthy
    repeats; with one seed the repeats are; diverged runs never enter."""
    ret = np.arange(3 * 2 * 4, dtype=np.float64).reshape(3, 2, 4)
    ret[1, 0, 2:] = np.nan
    r = _result_with(ret, [[-1, -1], [2, -1], [-1, -1]], 3, 2)
    summ = r.summary(last=2)
    w = ret[..., -2:].mean(-1)
    units = np.array([w[0].mean(), w[1, 1], w[2].mean()])
    np.testing.assert_allclose(summ["reward_mean"], units.mean())
    np.testing.assert_allclose(summ["reward_ci95"],
                               scipy_stats.t.ppf(0.975, 2) * units.std(ddof=1) / math.sqrt(3))
    assert summ["diverged_runs"] == [dict(seed=1, repeat=0, epoch=2)]

    # A diverged run whose returns are still finite (its weights blew up) is excluded too.
    ret2 = ret.copy()
    ret2[1, 0] = 1e9
    summ2 = _result_with(ret2, [[-1, -1], [2, -1], [-1, -1]], 3, 2).summary(last=2)
    np.testing.assert_allclose(summ2["reward_mean"], units.mean())

    # One seed: the repeats are the units.
    one = ret[:1].reshape(1, 2, 4).copy()
    s1 = _result_with(one, [[-1, -1]], 1, 2).summary(last=2)
    assert s1["ci_units"] == "repeats"
    w1 = one[0, :, -2:].mean(-1)
    np.testing.assert_allclose(s1["reward_mean"], w1.mean())
    np.testing.assert_allclose(s1["reward_ci95"],
                               scipy_stats.t.ppf(0.975, 1) * w1.std(ddof=1) / math.sqrt(2))


# ------------------------------------------------------------------------------------------------
# Learning
# ------------------------------------------------------------------------------------------------
def improvement(x, k=10):
    """Per-seed mean of the last k epochs minus the first k, runs flattened."""
    x = x.reshape(-1, x.shape[-1])
    return x[:, -k:].mean(axis=1) - x[:, :k].mean(axis=1)


@pytest.mark.parametrize("estimator", ["sf", "mvd", "pathwise"])
def test_learns_pendulum(estimator):
    r = run(LEARN.replace(estimator=estimator))
    assert not r.diverged
    for name in ("returns", "eval_returns"):
        d = improvement(getattr(r, name))
        se = d.std(ddof=1) / math.sqrt(len(d))
        assert d.mean() > 400 and d.mean() > 5 * se, (name, d)
        assert np.all(d > 0), (name, d)
    # a zero policy scores about -1200 on Pendulum; a learned one swings up
    assert r.eval_returns[..., -10:].mean() > -700


def test_tiny_max_grad_norm_slows_learning():
    free = run(LEARN)
    clipped = run(LEARN.replace(max_grad_norm=1e-3))
    assert not np.array_equal(free.returns, clipped.returns)
    d_free, d_clip = improvement(free.eval_returns).mean(), improvement(clipped.eval_returns).mean()
    assert d_clip < 0.25 * d_free, (d_clip, d_free)


def test_learns_mountaincar():
    r = run(MOUNTAIN)
    assert not r.diverged
    # Reaching the flag pays 100; without it the return is <= 0.
    per_seed = r.eval_returns[:, 0, -5:].mean(axis=-1)
    assert np.all(per_seed > 50), per_seed
    # Control: no actor learning means the mean action stays 0, which never reaches the flag.
    frozen = run(MOUNTAIN.replace(actor_lr=0.0))   # a leaf value: the program above, reused
    np.testing.assert_array_equal(frozen.eval_returns, 0.0)


# ------------------------------------------------------------------------------------------------
# Clipping
# ------------------------------------------------------------------------------------------------
def test_max_grad_norm_bounds_every_update():
    """Weights start at 0; each of the T steps adds lr * (an update of norm <= max_grad_norm).
    With one step the update's norm is exactly max_grad_norm (the raw one is far larger)."""
    # (SF, since the coupled MVD's first step is exactly 0 on Pendulum: see the critic_lr=0 test)
    one = SMALL.replace(estimator="sf", epochs=1, episode_length=1, actor_lr=0.5, critic_lr=0.25,
                        max_grad_norm=1e-3)
    r = train(one, jax.random.key(0))
    for w, lr in ((r.actor_weights, 0.5), (r.critic_weights, 0.25)):
        norms = np.linalg.norm(w.reshape(6, -1).astype(np.float64), axis=-1)
        np.testing.assert_allclose(norms, lr * 1e-3, rtol=1e-4)
    free = train(one.replace(max_grad_norm=None), jax.random.key(0))
    for w, lr in ((free.actor_weights, 0.5), (free.critic_weights, 0.25)):
        assert np.all(np.linalg.norm(w.reshape(6, -1), axis=-1) > 10 * lr * 1e-3)


def test_huge_max_grad_norm_is_no_clipping():
    assert_same_result(run(SMALL), train(SMALL.replace(max_grad_norm=1e30), jax.random.key(0)),
                       exact=False)


# ------------------------------------------------------------------------------------------------
# Custom environments
# ------------------------------------------------------------------------------------------------
def test_custom_brax_env_trains_like_ours():
    env = Delegating(envs.make("pendulum"))
    assert not isinstance(env, envs.ClassicControlEnv)
    r = train(SMALL, jax.random.key(0), env=env)
    assert_same_result(run(SMALL), r)
    assert r.env_info["name"] == "Delegating"


def test_custom_env_episode_length_from_env():
    inner = envs.make("pendulum")
    env = Delegating(inner)
    env.max_episode_steps = 7
    cfg = SMALL.replace(episode_length=None, epochs=2, num_seeds=1)
    r = train(cfg, jax.random.key(0), env=env)
    assert r.env_info["episode_length"] == 7
    assert r.returns.shape == (1, 2, 2)


def test_brax_episode_wrapper_env():
    """brax's own EpisodeWrapper (done at its limit) matches the plain env when the time limit is
    treated as terminal anyway (bootstrap_on_truncation=False)."""
    from brax.envs.wrappers.training import EpisodeWrapper

    cfg = SMALL.replace(bootstrap_on_truncation=False)
    wrapped = train(cfg, jax.random.key(0), env=EpisodeWrapper(envs.make("pendulum"), 30, 1))
    plain = train(cfg, jax.random.key(0))
    assert_same_result(plain, wrapped, exact=False)


def test_env_without_bounds_or_limit_raises():
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="observation_low"):
        train(SMALL, jax.random.key(0), env=Delegating(envs.make("pendulum"), bounds=False))
    with pytest.raises(ValueError, match="max_episode_steps"):
        train(SMALL.replace(episode_length=None), jax.random.key(0),
              env=Delegating(envs.make("pendulum"), limit=False))
    assert time.perf_counter() - t0 < 2.0


def test_env_with_two_actions_takes_the_general_path_and_zero_actions_raise():
    """D > 1 actions train on the general path (tests/test_general.py trains a 2-D point mass);
    an env with no action is a one-line error."""
    from jaxmvd.algorithms import GeneralAC, make_runner

    class Actions(Delegating):
        size = 2

        @property
        def action_size(self):
            return self.size

    env = Actions(envs.make("pendulum"))
    assert type(make_runner(SMALL, env)) is GeneralAC
    env.size = 0
    with pytest.raises(ValueError, match="action_size=0"):
        train(SMALL, jax.random.key(0), env=env)


# ------------------------------------------------------------------------------------------------
# Consistency between estimators and learning rates
# ------------------------------------------------------------------------------------------------
def test_sf_and_sf_nobaseline_differ():
    # the programs test_zero_actor_lr_keeps_actor_zero compiles (actor_lr is a leaf value)
    a = run(SMALL.replace(estimator="sf", epochs=3))
    b = run(SMALL.replace(estimator="sf-nobaseline", epochs=3))
    assert not np.array_equal(a.actor_weights, b.actor_weights)
    assert not np.array_equal(a.returns, b.returns)


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_zero_actor_lr_keeps_actor_zero(estimator):
    r = run(SMALL.replace(estimator=estimator, actor_lr=0.0, epochs=3))
    np.testing.assert_array_equal(r.actor_weights, 0.0)
    assert np.any(r.critic_weights != 0)


@pytest.mark.parametrize("estimator,actor_moves", [
    ("sf", True), ("pathwise", True), ("mvd", False), ("mvd-uncoupled", True)])
def test_zero_critic_lr_keeps_critic_zero(estimator, actor_moves):
    """With V = 0 the MVD branch values are the rewards r+-. Pendulum's reward depends on the
    action only through -0.001 u^2, so at mu = 0 the coupled branches u = +-sigma W give r+ = r-
    exactly: the coupled MVD actor never leaves 0, the uncoupled one (W != W') does."""
    r = run(SMALL.replace(estimator=estimator, critic_lr=0.0, epochs=3))
    np.testing.assert_array_equal(r.critic_weights, 0.0)
    if actor_moves:
        assert np.any(r.actor_weights != 0)
    else:
        np.testing.assert_array_equal(r.actor_weights, 0.0)


def test_mvd_constant_false_scales_the_actor_signal_by_one_over_c():
    """mvd_constant=False (the authors' code) multiplies the MVD signal by 1/c = sqrt(2 pi) sigma.
    At epoch 0 both runs probe the same state with zero weights and the same keys, so the logged
    variance differs exactly by (sqrt(2 pi) sigma_init)^2 = pi/2 for sigma_init = 0.5.
    (Uncoupled: with zero weights the coupled probe is exactly 0 on Pendulum, r+ = r-.)"""
    np.testing.assert_array_equal(run(SMALL).grad_variance[..., 0], 0.0)
    cfg = SMALL.replace(estimator="mvd-uncoupled")
    with_c = run(cfg)
    without = run(cfg.replace(mvd_constant=False))
    assert np.all(with_c.grad_variance[..., 0] > 0)
    np.testing.assert_allclose(without.grad_variance[..., 0] / with_c.grad_variance[..., 0],
                               2 * math.pi * SMALL.sigma_init**2, rtol=1e-4)
    assert not np.array_equal(without.actor_weights, with_c.actor_weights)
