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

# these tests train long enough for the optimised code to pay (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("optimized")


@numba.njit
def _step_many(env, q, a):
    out = np.empty((q.shape[0], 4), np.float32)
    for i in range(q.shape[0]):
        out[i] = rn.env_step(env, q[i, 0], q[i, 1], a[i])
    return out


@numba.njit
def _features_many(obs, low, high, R):
    g = np.empty((obs.shape[0], 3, rn.PAD), np.float32)
    h = np.empty((obs.shape[0], R), np.float32)
    for i in range(obs.shape[0]):
        rn.features(obs[i], low, high, g[i], h[i])
    return g, h


@numba.njit
def _values(w, c_theta, c_eta, hu, gu2, hs, gs):
    """value, add_outer and the two step passes (on copies of w) in the loop's layout."""
    plain = np.empty(3, np.float32)
    for j in range(3):
        plain[j] = rn.value(w, hs[j], gs[j, 2])
    t3, e3, out3 = w.copy(), w.copy(), np.empty(4, np.float32)
    rn.step_pass_mvd(t3, e3, c_theta, c_eta, hu, gu2, hs, gs, out3)
    t1, e1, out1 = w.copy(), w.copy(), np.empty(4, np.float32)
    rn.step_pass_sf(t1, e1, c_theta, c_eta, hu, gu2, hs[0], gs[0, 2], out1)
    w0 = w.copy()
    rn.add_outer(w0, c_eta, hu, gu2)
    return plain, out3, t3, e3, out1, t1, e1, w0, rn.kernel(gs[0], gs[1])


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
    """The factors are jaxmvd.features.RBF's (padded to 16); MountainCar's leading axis is [1];
    the pair products are the first two factors' outer product in the loop's layout."""
    _, low, high, _ = rn.ENVS[name]
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    rng = np.random.default_rng(1)
    obs = rng.uniform(low, high, (50, len(low))).astype(np.float32)
    obs[:3] = [low, high, (low + high) / 2]       # the box's corners and middle
    R = rn.stored_shape(name)[1]
    got, h = _features_many(obs, low, high, R)
    rbf = RBF(low, high, rn.RBF_PER_DIM, rn.RBF_WIDTH, lane=8)
    want = np.asarray(rbf.factors(jnp.asarray(obs)))
    np.testing.assert_allclose(got[:, 3 - len(low):], want, rtol=2e-5, atol=1e-7)
    if len(low) == 2:
        np.testing.assert_array_equal(got[:, 0], np.eye(1, rn.PAD)[[0] * 50])
    pairs = np.einsum("na,nb->nba", got[:, 0, :R // rn.PAD], got[:, 1]).reshape(50, R)
    np.testing.assert_allclose(h, pairs, rtol=1e-6, atol=0)
    assert np.float32(rn._KAPPA) == np.float32(rbf.kappa)


@pytest.mark.parametrize("name", ["pendulum", "mountaincar"])
def test_values_and_fused_updates_match_rbf(name):
    """value, the step passes (both tensors' rank-one updates and the values under them in one
    pass), the rank-one update and the kernel against RBF.dot, RBF.outer and RBF.kernel, with
    the weights converted to and from the loop's layout."""
    _, low, high, _ = rn.ENVS[name]
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    rng = np.random.default_rng(2)
    obs = rng.uniform(low, high, (4, len(low))).astype(np.float32)
    g, h = _features_many(obs, low, high, rn.stored_shape(name)[1])
    rbf = RBF(low, high, rn.RBF_PER_DIM, rn.RBF_WIDTH, lane=8)
    w = rng.normal(size=rbf.shape).astype(np.float32)
    w = np.where(np.arange(rbf.padded) < rbf.per_dim, w, 0).astype(np.float32)
    ws = rn.to_stored(w.reshape(rn.weight_shape(name)))
    assert ws.shape == rn.stored_shape(name)
    np.testing.assert_array_equal(rn.from_stored(ws).reshape(rbf.shape), w)
    c_theta, c_eta = np.float32(0.7), np.float32(-1.3)
    plain, out3, t3, e3, out1, t1, e1, w0, k = _values(ws, c_theta, c_eta, h[3], g[3, 2],
                                                       h[:3], g[:3])
    jg = jnp.asarray(g[:, 3 - len(low):])
    want = np.asarray([rbf.dot(jnp.asarray(w), jg[j]) for j in range(3)])
    up_t = w + c_theta * np.asarray(rbf.outer(jg[3]))
    up_e = w + c_eta * np.asarray(rbf.outer(jg[3]))
    want_t = float(rbf.dot(jnp.asarray(up_t), jg[0]))
    want_e = np.asarray([rbf.dot(jnp.asarray(up_e), jg[j]) for j in range(3)])
    np.testing.assert_allclose(plain, want, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(out3, [want_t, *want_e], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(out1[:2], [want_t, want_e[0]], rtol=1e-4, atol=1e-4)
    back = lambda x: rn.from_stored(x).reshape(rbf.shape)  # noqa: E731
    for got_t, got_e in ((t3, e3), (t1, e1)):
        np.testing.assert_allclose(back(got_t), up_t, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(back(got_e), up_e, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(back(w0), up_e, rtol=1e-5, atol=1e-6)
    # the padding stays zero (the loop's weights beyond the 15 x 15 x 15 box)
    for x in (t3, e3, t1, e1, w0):
        assert np.all(rn.to_stored(rn.from_stored(x)) == x)
    np.testing.assert_allclose(k, float(rbf.kernel(jg[0], jg[1])), rtol=1e-4, atol=1e-7)


def test_exp_neg_matches_numpy():
    """The vectorisable exp of the RBF factors: within 2 ulp of float64's exp on [-87, 0], 0
    below (where float32's exp is a denormal, flushed)."""
    x = np.concatenate([-np.geomspace(1e-8, 87.0, 20000), [0.0, -87.2, -88.0, -200.0, -1e30]])
    got = _exp_many(x.astype(np.float32))
    want = np.exp(x.astype(np.float32).astype(np.float64))
    ok = x > -87.0
    np.testing.assert_allclose(got[ok], want[ok], rtol=2.5e-7, atol=0)
    assert np.all(got[x < -87.3] == 0) and got[-5] == 1


@numba.njit
def _exp_many(x):
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = rn._exp_neg(x[i])
    return out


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
