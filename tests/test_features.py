"""The factorised RBF features against the direct formula and an independent NumPy Appendix A.

Appendix A of the paper: n evenly spaced centres per dimension, the full grid of n^d centres c_i,
phi_i(s) = exp(-||c_i - s||^2 / (2 sigma_r^2)) / sqrt(2 pi sigma_r^2), with s scaled to [-1, 1]^d by
the observation bounds (the authors' code; REFERENCE.md).
"""
from __future__ import annotations

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmvd.features import RBF

PENDULUM_LOW = np.array([-1.0, -1.0, -8.0], np.float32)
PENDULUM_HIGH = np.array([1.0, 1.0, 8.0], np.float32)


def appendix_a(obs, low, high, n, width):
    """phi(s) in float64, centres in itertools.product (C / row-major) order."""
    obs, low, high = (np.asarray(x, np.float64) for x in (obs, low, high))
    z = 2.0 * (obs - low) / (high - low) - 1.0
    grid = np.linspace(-1.0, 1.0, n)
    out = []
    for c in itertools.product(grid, repeat=len(low)):
        sq = float(np.sum((z - np.array(c)) ** 2))
        out.append(math.exp(-sq / (2 * width**2)) / math.sqrt(2 * math.pi * width**2))
    return np.array(out)


CASES = [
    # (low, high, n, width)
    (np.array([-1.0, -2.0], np.float32), np.array([1.0, 3.0], np.float32), 5, 0.3),
    (np.array([-1.2, -0.07], np.float32), np.array([0.6, 0.07], np.float32), 9, 0.1),
    (np.array([-1.2, -0.07], np.float32), np.array([0.6, 0.07], np.float32), 4, 0.7),
    (PENDULUM_LOW, PENDULUM_HIGH, 5, 0.25),
    (PENDULUM_LOW, PENDULUM_HIGH, 7, 0.1),
    (np.array([0.0, -5.0, 2.0], np.float32), np.array([1.0, 5.0, 4.0], np.float32), 3, 0.5),
]
IDS = [f"d{len(c[0])}-n{c[2]}-w{c[3]}" for c in CASES]


def observations(low, high, seed, count=12):
    """Points inside the box and outside it (up to 1.5 half-widths beyond each bound)."""
    rng = np.random.default_rng(seed)
    mid, half = (low + high) / 2, (high - low) / 2
    inside = mid + half * rng.uniform(-1, 1, (count, len(low)))
    outside = mid + half * rng.uniform(-2.5, 2.5, (count, len(low)))
    corners = np.array([low, high, mid])
    return np.concatenate([inside, outside, corners]).astype(np.float32)


def scale_of(x):
    return float(np.max(np.abs(x))) + 1e-30


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_dense_matches_appendix_a(case):
    low, high, n, width = case
    rbf = RBF(low, high, n, width)
    assert rbf.num_features == n ** len(low)
    assert rbf.shape == (n,) * len(low)
    for obs in observations(low, high, 0):
        ref = appendix_a(obs, low, high, n, width)
        got = np.asarray(rbf.dense(jnp.asarray(obs)), np.float64)
        assert got.shape == (n ** len(low),)
        np.testing.assert_allclose(got, ref, rtol=2e-4, atol=1e-6 * scale_of(ref) + 1e-30)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_outer_matches_dense_and_appendix_a(case):
    low, high, n, width = case
    rbf = RBF(low, high, n, width)
    for obs in observations(low, high, 1):
        g = rbf.factors(jnp.asarray(obs))
        assert g.shape == (len(low), n)
        phi = np.asarray(rbf.outer(g))
        assert phi.shape == rbf.shape
        dense = np.asarray(rbf.dense(jnp.asarray(obs)))
        ref = appendix_a(obs, low, high, n, width)
        np.testing.assert_allclose(phi.ravel(), dense, rtol=2e-4, atol=1e-6 * scale_of(dense))
        np.testing.assert_allclose(phi.ravel(), ref, rtol=2e-4, atol=1e-6 * scale_of(ref))


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_dot_matches_dense(case):
    low, high, n, width = case
    rbf = RBF(low, high, n, width)
    rng = np.random.default_rng(2)
    for i, obs in enumerate(observations(low, high, 2)):
        w = rng.normal(size=rbf.shape).astype(np.float32)
        g = rbf.factors(jnp.asarray(obs))
        got = float(rbf.dot(jnp.asarray(w), g))
        ref = appendix_a(obs, low, high, n, width)
        expect = float(w.ravel().astype(np.float64) @ ref)
        dense = float(w.ravel() @ np.asarray(rbf.dense(jnp.asarray(obs)), np.float64))
        # float32 summation error is relative to sum |w_i phi_i|, not to the (cancelling) result
        tol = 1e-5 * float(np.abs(w.ravel()) @ ref) + 1e-30
        assert abs(got - expect) <= tol, (i, got, expect)
        assert abs(got - dense) <= tol, (i, got, dense)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_kernel_matches_dense_dot(case):
    low, high, n, width = case
    rbf = RBF(low, high, n, width)
    obs = observations(low, high, 3)
    for o1, o2 in zip(obs, obs[::-1]):
        g1, g2 = rbf.factors(jnp.asarray(o1)), rbf.factors(jnp.asarray(o2))
        got = float(rbf.kernel(g1, g2))
        r1 = appendix_a(o1, low, high, n, width)
        r2 = appendix_a(o2, low, high, n, width)
        expect = float(r1 @ r2)
        np.testing.assert_allclose(got, expect, rtol=1e-4, atol=1e-6 * float(np.abs(r1) @ np.abs(r2))
                                   + 1e-30)
        d1, d2 = np.asarray(rbf.dense(jnp.asarray(o1))), np.asarray(rbf.dense(jnp.asarray(o2)))
        np.testing.assert_allclose(got, float(d1.astype(np.float64) @ d2), rtol=1e-4,
                                   atol=1e-6 * float(np.abs(r1) @ np.abs(r2)) + 1e-30)


def test_dot_is_linear_and_matches_outer_contraction():
    rbf = RBF(PENDULUM_LOW, PENDULUM_HIGH, 6, 0.2)
    g = rbf.factors(jnp.array([0.3, -0.9, 2.0]))
    rng = np.random.default_rng(4)
    w1 = jnp.asarray(rng.normal(size=rbf.shape), jnp.float32)
    w2 = jnp.asarray(rng.normal(size=rbf.shape), jnp.float32)
    lhs = float(rbf.dot(2.0 * w1 - w2, g))
    rhs = 2.0 * float(rbf.dot(w1, g)) - float(rbf.dot(w2, g))
    np.testing.assert_allclose(lhs, rhs, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(float(rbf.dot(w1, g)), float(jnp.sum(w1 * rbf.outer(g))),
                               rtol=1e-4, atol=1e-4)
    # dot(phi(s), g) = phi(s).phi(s) = kernel(g, g)
    np.testing.assert_allclose(float(rbf.dot(rbf.outer(g), g)), float(rbf.kernel(g, g)), rtol=1e-4)


def test_pendulum_reference_numbers():
    """REFERENCE.md: 15 centres per dimension over [-1,1]x[-1,1]x[-8,8]: 3375 features, width 0.1,
    peak 1/(0.1 sqrt(2 pi)) = 3.989 attained at a state exactly on a centre."""
    rbf = RBF(PENDULUM_LOW, PENDULUM_HIGH, 15, 0.1)
    assert rbf.num_features == 3375
    assert rbf.shape == (15, 15, 15)
    peak = 1.0 / (0.1 * math.sqrt(2 * math.pi))
    np.testing.assert_allclose(peak, 3.98942, rtol=1e-5)
    grid = np.linspace(-1.0, 1.0, 15)
    # A few centres, as observations: z -> obs = low + (z + 1)/2 (high - low)
    for idx in [(0, 0, 0), (7, 7, 7), (14, 3, 9), (2, 11, 14)]:
        z = grid[list(idx)]
        obs = PENDULUM_LOW + (z + 1) / 2 * (PENDULUM_HIGH - PENDULUM_LOW)
        phi = np.asarray(rbf.outer(rbf.factors(jnp.asarray(obs, jnp.float32))))
        dense = np.asarray(rbf.dense(jnp.asarray(obs, jnp.float32))).reshape(rbf.shape)
        for arr in (phi, dense):
            np.testing.assert_allclose(arr.max(), peak, rtol=1e-4)
            assert np.unravel_index(np.argmax(arr), arr.shape) == idx
            np.testing.assert_allclose(arr[idx], peak, rtol=1e-4)
        # the neighbouring centre along one axis is 2/14 away in z: exp(-(1/7)^2 / 0.02) * peak
        nb = list(idx)
        nb[0] = idx[0] + 1 if idx[0] < 14 else idx[0] - 1
        np.testing.assert_allclose(phi[tuple(nb)], peak * math.exp(-(1 / 7) ** 2 / 0.02), rtol=1e-3)


def test_all_features_bounded_by_peak():
    rbf = RBF(PENDULUM_LOW, PENDULUM_HIGH, 15, 0.1)
    peak = 1.0 / (0.1 * math.sqrt(2 * math.pi))
    for obs in observations(PENDULUM_LOW, PENDULUM_HIGH, 5):
        phi = np.asarray(rbf.outer(rbf.factors(jnp.asarray(obs))))
        assert np.all(phi >= 0) and np.all(phi <= peak * (1 + 1e-5))


def test_scaling_is_affine_to_unit_box():
    """Bounds map to the outermost centres: obs = low hits centre 0, obs = high centre n-1."""
    low, high = np.array([-1.2, -0.07], np.float32), np.array([0.6, 0.07], np.float32)
    rbf = RBF(low, high, 5, 0.2)
    peak = 1.0 / (0.2 * math.sqrt(2 * math.pi))
    phi_low = np.asarray(rbf.outer(rbf.factors(jnp.asarray(low))))
    phi_high = np.asarray(rbf.outer(rbf.factors(jnp.asarray(high))))
    np.testing.assert_allclose(phi_low[0, 0], peak, rtol=1e-5)
    np.testing.assert_allclose(phi_high[4, 4], peak, rtol=1e-5)
    np.testing.assert_allclose(phi_low[4, 4], peak * math.exp(-8.0 / 0.08), rtol=1e-3,
                               atol=1e-30)


def test_factors_jit_and_vmap():
    rbf = RBF(PENDULUM_LOW, PENDULUM_HIGH, 5, 0.3)
    obs = jnp.asarray(observations(PENDULUM_LOW, PENDULUM_HIGH, 6))
    w = jnp.asarray(np.random.default_rng(7).normal(size=rbf.shape), jnp.float32)
    batched = jax.jit(jax.vmap(lambda o: rbf.dot(w, rbf.factors(o))))(obs)
    for o, b in zip(obs, np.asarray(batched)):
        np.testing.assert_allclose(b, float(w.ravel() @ rbf.dense(o)), rtol=1e-4, atol=1e-5)


def test_traced_width():
    """The trainer may pass the width as a traced scalar (a pytree leaf of Config)."""
    low, high = PENDULUM_LOW, PENDULUM_HIGH
    obs = np.array([0.2, -0.5, 3.0], np.float32)

    @jax.jit
    def phi(width):
        rbf = RBF(low, high, 4, width)
        return rbf.outer(rbf.factors(jnp.asarray(obs)))

    for width in (0.15, 0.6):
        np.testing.assert_allclose(np.asarray(phi(width)).ravel(),
                                   appendix_a(obs, low, high, 4, width), rtol=2e-4, atol=1e-8)


@pytest.mark.parametrize("lane", [8, 16])
@pytest.mark.parametrize("case", [CASES[0], CASES[3], (PENDULUM_LOW, PENDULUM_HIGH, 15, 0.1)],
                         ids=["d2-n5", "d3-n5", "d3-n15"])
def test_lane_padding_changes_nothing(case, lane):
    """The trainer pads the last weight axis to a multiple of `lane`; the padded entries must not
    contribute (their factor entries are 0), and `unpad` must give back the n^d dense layout."""
    low, high, n, width = case
    rbf = RBF(low, high, n, width, lane=lane)
    d = len(low)
    m = -(-n // lane) * lane
    assert rbf.shape == (n,) * (d - 1) + (m,)
    assert rbf.num_features == n**d
    rng = np.random.default_rng(8)
    obs = observations(low, high, 8, count=4)
    w = jnp.asarray(rng.normal(size=rbf.shape), jnp.float32)  # padding entries are NOT zero here
    w_dense = np.asarray(rbf.unpad(w), np.float64)
    assert w_dense.shape == (n**d,)
    gs = []
    for o in obs:
        ref = appendix_a(o, low, high, n, width)
        g = rbf.factors(jnp.asarray(o))
        gs.append(g)
        phi = rbf.outer(g)
        assert phi.shape == rbf.shape
        assert np.all(np.asarray(phi)[..., n:] == 0.0)
        np.testing.assert_allclose(np.asarray(rbf.unpad(phi)), ref, rtol=2e-4,
                                   atol=1e-6 * scale_of(ref))
        tol = 1e-5 * float(np.abs(w_dense) @ ref) + 1e-30
        assert abs(float(rbf.dot(w, g)) - float(w_dense @ ref)) <= tol
        # (atol: far outside the box ||phi||^2 underflows float32, harmlessly)
        np.testing.assert_allclose(float(rbf.norm(g)), math.sqrt(float(ref @ ref)), rtol=1e-4,
                                   atol=1e-6)
    many = np.asarray(rbf.dot_many(w, jnp.stack(gs)))
    single = np.array([float(rbf.dot(w, g)) for g in gs])
    np.testing.assert_allclose(many, single, rtol=1e-4, atol=1e-5 * float(np.abs(single).max()))


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_add_outer_sum_is_the_rank_k_update(case):
    """add_outer_sum(w, c, gs) = w + sum_j c_j phi(s_j), checked in the dense n^d layout against
    Appendix A (the buffered weights flush with it), with padding entries left untouched."""
    low, high, n, width = case
    rbf = RBF(low, high, n, width, lane=8)
    rng = np.random.default_rng(11)
    obs = observations(low, high, 11, count=3)[:5]
    coef = rng.normal(size=len(obs)).astype(np.float32)
    w = jnp.asarray(rng.normal(size=rbf.shape), jnp.float32)
    gs = jnp.stack([rbf.factors(jnp.asarray(o)) for o in obs])
    got = np.asarray(rbf.add_outer_sum(w, jnp.asarray(coef), gs))
    want = np.asarray(rbf.unpad(w), np.float64) + sum(
        c * appendix_a(o, low, high, n, width) for c, o in zip(coef, obs))
    np.testing.assert_allclose(np.asarray(rbf.unpad(jnp.asarray(got))), want, rtol=1e-4,
                               atol=1e-5 * scale_of(want))
    np.testing.assert_array_equal(got[..., n:], np.asarray(w)[..., n:])


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("queries", [1, 3, 6])
def test_kernel_columns_is_the_kernel_matrix_of_states_stored_by_column(case, queries):
    """kernel_columns(gt, g2)[i, j] = phi(s_i) . phi(s'_j) for the factors of s_i stored by
    column (d, m, k), the layout the trainer's buffer keeps, against Appendix A; one query state,
    a few (taken one at a time) and more."""
    low, high, n, width = case
    rbf = RBF(low, high, n, width, lane=8)
    obs = observations(low, high, 5, count=6)
    buffered, queried = obs[:8], obs[8:8 + queries]
    gt = jnp.moveaxis(jnp.stack([rbf.factors(jnp.asarray(o)) for o in buffered]), 0, -1)
    g2 = jnp.stack([rbf.factors(jnp.asarray(o)) for o in queried])
    got = np.asarray(rbf.kernel_columns(gt, g2))
    ref = [appendix_a(o, low, high, n, width) for o in buffered], \
        [appendix_a(o, low, high, n, width) for o in queried]
    want = np.array([[a @ b for b in ref[1]] for a in ref[0]])
    scale = np.array([[np.abs(a) @ np.abs(b) for b in ref[1]] for a in ref[0]])
    assert got.shape == (len(buffered), queries)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=float(1e-6 * scale.max()) + 1e-30)
    np.testing.assert_allclose(got, np.asarray(rbf.kernel_matrix(jnp.moveaxis(gt, -1, 0), g2)),
                               rtol=1e-5, atol=float(1e-6 * scale.max()) + 1e-30)


@pytest.mark.parametrize("states", [1, 3, 10])
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_inline_values_match_the_library_ones_and_hold_no_dot(case, states):
    """`RBF(inline=True)` (a MountainCar lane alone on the CPU, `FastAC.grouped_chunk`): the
    same w . phi(s) as the default formulation and as Appendix A, to float32 rounding, from
    products and sums only (no dot_general, which XLA's CPU backend may hand to a library)."""
    low, high, n, width = case
    plain, inline = RBF(low, high, n, width, lane=16), RBF(low, high, n, width, lane=16,
                                                         inline=True)
    rng = np.random.default_rng(11)
    w = jnp.asarray(rng.normal(size=plain.shape), jnp.float32)
    obs = observations(low, high, 11, count=states)[:states]
    gs = plain.factors(jnp.asarray(obs))
    got = np.asarray(inline.dot_many(w, gs))
    ref = np.array([float(np.asarray(plain.unpad(w), np.float64)
                          @ appendix_a(o, low, high, n, width)) for o in obs])
    scale = np.array([float(np.abs(np.asarray(plain.unpad(w), np.float64))
                            @ appendix_a(o, low, high, n, width)) for o in obs])
    assert got.shape == (states,)
    assert np.all(np.abs(got - ref) <= 1e-5 * scale + 1e-30), (got, ref)
    np.testing.assert_allclose(got, np.asarray(plain.dot_many(w, gs)), rtol=0,
                               atol=1e-5 * float(scale.max()))
    jaxpr = str(jax.make_jaxpr(inline.dot_many)(w, gs))
    assert "dot_general" not in jaxpr
    assert "dot_general" in str(jax.make_jaxpr(plain.dot_many)(w, gs))
