"""The benchmark's Numba loop (`benchmarks/reference_numba.py`) against the trainer.

Its times compare with `train`'s only if it does the same work with the same numbers: checked
piece by piece (env step, RBF factors, kernel, values and the fused update-and-value passes
against envs/ and jaxmvd.features) and as a whole (a Welch test over runs of the last-100-epoch
mean return against `train(Config.paper(env, est))`). Skipped when numba is not installed (it is
the `bench` extra).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

numba = pytest.importorskip("numba")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from scipy import stats  # noqa: E402

import envs  # noqa: E402
import reference_numba as rn  # noqa: E402
from jaxmvd import Config, train  # noqa: E402
from jaxmvd.features import RBF  # noqa: E402

ENV_NAMES = {"pendulum": "pendulum-v0", "mountaincar": "mountaincar"}


@numba.njit
def _step_many(env, q, a):
    out = np.empty((q.shape[0], 4), np.float32)
    for i in range(q.shape[0]):
        out[i] = rn.env_step(env, q[i, 0], q[i, 1], a[i])
    return out


@numba.njit
def _features_many(obs, low, high):
    g = np.empty((obs.shape[0], 3, rn.PAD), np.float32)
    for i in range(obs.shape[0]):
        rn.features(obs[i], low, high, g[i])
    return g


@numba.njit
def _values(w, coef, gu, gs):
    """value, update_and_value and update_and_values3 on copies of w."""
    plain = np.empty(3, np.float32)
    for j in range(3):
        plain[j] = rn.value(w, gs[j])
    w1 = w.copy()
    one = rn.update_and_value(w1, coef, gu, gs[0])
    w3 = w.copy()
    three = np.empty(3, np.float32)
    rn.update_and_values3(w3, coef, gu, gs, three)
    w0 = w.copy()
    rn.add_outer(w0, coef, gu)
    return plain, one, w1, three, w3, w0, rn.kernel(gs[0], gs[1])


def _states(name, n, rng):
    if name == "pendulum":
        q = np.stack([rng.uniform(-7, 7, n), rng.uniform(-8, 8, n)], 1)
    else:
        q = np.stack([rng.uniform(-1.2, 0.6, n), rng.uniform(-0.07, 0.07, n)], 1)
        q[:5, 0] = -1.2                           # at the left wall
        q[5:10] = [0.449, 0.05]                   # about to reach the goal
    return q.astype(np.float32)


@pytest.mark.parametrize("name", ["pendulum", "mountaincar"])
def test_env_step_matches_envs(name):
    """The Numba step gives envs/'s next state, reward and done (Pendulum-v0, MountainCar)."""
    rng = np.random.default_rng(0)
    q = _states(name, 200, rng)
    a = rng.uniform(-3, 3, 200).astype(np.float32)
    got = _step_many(rn.ENVS[name][0], q, a)
    env = envs.make(ENV_NAMES[name])
    nxt = jax.vmap(lambda q, a: env.step(env.reset_to(q), a[None]))(jnp.asarray(q),
                                                                    jnp.asarray(a))
    np.testing.assert_allclose(got[:, :2], np.asarray(nxt.pipeline_state), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(got[:, 2], np.asarray(nxt.reward), rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(got[:, 3], np.asarray(nxt.done))
    if name == "mountaincar":
        assert got[:, 3].sum() > 0                # the goal was reached somewhere


@pytest.mark.parametrize("name", ["pendulum", "mountaincar"])
def test_features_match_rbf_factors(name):
    """The factors are jaxmvd.features.RBF's (padded to 16); MountainCar's leading axis is [1]."""
    _, low, high, _ = rn.ENVS[name]
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    rng = np.random.default_rng(1)
    obs = rng.uniform(low, high, (50, len(low))).astype(np.float32)
    got = _features_many(obs, low, high)
    rbf = RBF(low, high, rn.RBF_PER_DIM, rn.RBF_WIDTH, lane=8)
    want = np.asarray(rbf.factors(jnp.asarray(obs)))
    np.testing.assert_allclose(got[:, 3 - len(low):], want, rtol=2e-5, atol=1e-7)
    if len(low) == 2:
        np.testing.assert_array_equal(got[:, 0], np.eye(1, rn.PAD)[[0] * 50])
    assert np.float32(rn._KAPPA) == np.float32(rbf.kappa)


@pytest.mark.parametrize("name", ["pendulum", "mountaincar"])
def test_values_and_fused_updates_match_rbf(name):
    """value, the fused update-and-value passes, the rank-one update and the kernel against
    RBF.dot, RBF.outer and RBF.kernel."""
    _, low, high, _ = rn.ENVS[name]
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    rng = np.random.default_rng(2)
    obs = rng.uniform(low, high, (4, len(low))).astype(np.float32)
    g = _features_many(obs, low, high)
    rbf = RBF(low, high, rn.RBF_PER_DIM, rn.RBF_WIDTH, lane=8)
    w = rng.normal(size=rbf.shape).astype(np.float32)
    w = np.where(np.arange(rbf.padded) < rbf.per_dim, w, 0).astype(np.float32)
    coef = np.float32(0.7)
    plain, one, w1, three, w3, w0, k = _values(w.reshape(rn.weight_shape(name)), coef, g[3],
                                               g[:3])
    jg = jnp.asarray(g[:, 3 - len(low):])
    want = np.asarray([rbf.dot(jnp.asarray(w), jg[j]) for j in range(3)])
    updated = w + coef * np.asarray(rbf.outer(jg[3]))
    want_up = np.asarray([rbf.dot(jnp.asarray(updated), jg[j]) for j in range(3)])
    np.testing.assert_allclose(plain, want, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(three, want_up, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(one, want_up[0], rtol=1e-4, atol=1e-4)
    for got in (w1, w3, w0):
        np.testing.assert_allclose(got.reshape(rbf.shape), updated, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(k, float(rbf.kernel(jg[0], jg[1])), rtol=1e-4, atol=1e-7)


def test_results_do_not_depend_on_threads():
    """Each run has its own random stream: 1 and 2 threads give the same numbers."""
    a = rn.run("pendulum", "mvd", runs=4, epochs=3, seed=7, threads=1)
    b = rn.run("pendulum", "mvd", runs=4, epochs=3, seed=7, threads=2)
    for name in ("returns", "eval_returns", "grad_variance", "theta", "eta"):
        np.testing.assert_array_equal(a[name], b[name])
    # (epoch 0: theta = eta = 0 and a+- = +-sigma W have equal rewards, so Q+ = Q-)
    assert np.all(a["grad_variance"][:, 0] == 0) and np.all(a["grad_variance"][:, 1:] > 0)
    assert np.any(a["theta"] != 0) and np.any(a["eta"] != 0)


@pytest.mark.parametrize("name,est", [("pendulum", "mvd"), ("pendulum", "sf"),
                                      ("mountaincar", "mvd"), ("mountaincar", "sf")])
def test_same_returns_as_the_trainer(name, est):
    """Welch test over 30 runs of the last-100-epoch mean return (and of the evaluation
    return): the Numba loop and train(Config.paper(...)) learn alike (200 epochs, so that the
    test stays short; sigma anneals over them on both sides)."""
    epochs = 200
    ours = rn.run(name, est, runs=30, epochs=epochs, seed=0)
    result = train(Config.paper(name, est, epochs=epochs), 0)
    for key, theirs in (("returns", result.returns), ("eval_returns", result.eval_returns)):
        a = ours[key][:, -100:].mean(axis=1)
        b = theirs.reshape(30, epochs)[:, -100:].mean(axis=1)
        p = stats.ttest_ind(a, b, equal_var=False).pvalue
        assert p > 1e-3, (key, a.mean(), b.mean(), p)
    # and the learning happened (the first epochs are worse than the last)
    assert ours["returns"][:, -100:].mean() > ours["returns"][:, :10].mean()


def test_bad_arguments():
    with pytest.raises(ValueError, match="env_name"):
        rn.run("cartpole", "mvd")
    with pytest.raises(ValueError, match="runs"):
        rn.run("pendulum", "mvd", runs=0)
