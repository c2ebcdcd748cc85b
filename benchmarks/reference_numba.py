"""A hand-written Numba loop of the trainer's per-epoch work: the strong CPU baseline.

What a performance-minded researcher would write instead of `jaxmvd.train` for the paper's
preset (`Config.paper(env, estimator)`: Pendulum-v0 or MountainCarContinuous, SF or MVD; sigma
annealed 0.5 -> 0.1 per epoch, critic first, MVD with its constant c = 1/(sqrt(2 pi) sigma), no
clipping, V(s') = 0 at the time limit), compiled by Numba, parallel over runs (`numba.prange`),
float32 weights and arithmetic. It needs numba (the `bench` extra: `pip install -e .[bench]`);
it is a benchmark baseline, not part of the library, and does not use JAX.

Each epoch does what an epoch of `train` does:
- the variance probe: `PROBE_SAMPLES` (10) estimates of dJ/dmu at the episode's first state,
  nothing updated, each branch one env step from that state; their variance (ddof 1);
- the training episode (Algorithm 1 for SF, Algorithm 2 for MVD, one step at a time);
- the evaluation episode: the mean action from a fresh initial state.

The weights are the trainer's factorised RBF tensors: phi(s) = kappa g_1 (x) g_2 (x) g_3 (see
`jaxmvd/features.py`), a (15, 15, 16) float32 tensor for Pendulum (the last axis padded to 16
with zero factors) and (1, 15, 16) for MountainCar (its leading factor is [1]), stored
transposed as W[c, b * A' + a] (zero-padded: 16 rows of 256 floats for Pendulum, A' = 16;
16 rows of 16 for MountainCar, A' = 1), so that each value is per row one contiguous dot product
and each rank-one update one contiguous axpy. Every value is a factorised contraction, never a dense phi. Each step's
rank-one updates theta += c phi(s_t), eta += c' phi(s_t) are applied lazily: they are held as
(c, factors of s_t) and written inside the next step's single pass over both tensors, the same
pass that computes that step's contractions (theta . phi(s'), and V(s'), V(s'+), V(s'-) under
MVD), so each entry of each tensor is read and written once per step, in a register in
between. The values the step needs under the just-updated weights come in closed form from the
kernel phi(s_t) . phi(s'), as in the trainer.

What makes it fast (each measured: README's speed section, "1. The Numba loop, made careful"):
- no allocation inside an episode: every buffer is allocated once per run;
- one pass over both tensors per step (not one per tensor), rows of a whole number of vectors;
- the RBF factors' exps vectorised: `_exp_neg` is a polynomial exp (Cephes' expf) that LLVM
  vectorises over a factor's 16 lanes, where `math.exp` is a scalar libm call per entry;
- float32 throughout, fastmath's reassoc/contract on the passes (their sums vectorise);
- `prange` over runs outside the epoch loop (a thread trains whole runs), handed out one run at
  a time, and each run's random state on its own cache line (no false sharing).

Random numbers: each run has its own splitmix64 stream seeded from (seed, run), so the results
do not depend on the number of threads; they are not the trainer's JAX streams (the two are
compared statistically, tests/test_reference_numba.py).

Usage::

    python benchmarks/reference_numba.py --env pendulum --estimator mvd --runs 30 --epochs 50
"""
from __future__ import annotations

import argparse
import math
import time

try:
    import numba
    from numba import njit, prange
except ImportError as e:  # pragma: no cover - exercised where numba is missing
    raise ImportError("benchmarks/reference_numba.py needs numba: pip install -e '.[bench]' "
                      "(the bench extra)") from e
import numpy as np

GAMMA = 0.99
ACTOR_LR = 1e-4
CRITIC_LR = 5e-3
SIGMA_START = 0.5
SIGMA_END = 0.1
RBF_PER_DIM = 15
RBF_WIDTH = 0.1
PROBE_SAMPLES = 10
PAD = 16  # the last axis of the weight tensors, 15 padded to 16 (as the trainer's LANE)

# name -> (env id for the kernels, observation low, high, episode length); the paper's envs
ENVS = {
    "pendulum": (0, [-1.0, -1.0, -8.0], [1.0, 1.0, 8.0], 200),     # gym's Pendulum-v0
    "mountaincar": (1, [-1.2, -0.07], [0.6, 0.07], 999),          # MountainCarContinuous-v0
}
ESTIMATORS = ("sf", "mvd")

from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

F32 = numba.float32
U64 = numba.uint64
_PI = np.float32(math.pi)
_KAPPA = np.float32(1.0 / (RBF_WIDTH * math.sqrt(2.0 * math.pi)))


# ----------------------------------------------------------------------------------------------
# Denormals flushed to zero, as XLA's CPU runtime does
# ----------------------------------------------------------------------------------------------
# The RBF factors of far centres underflow (exp(-200) is below float32's smallest normal), and
# without flush-to-zero every product with them takes the CPU's slow microcode path: 40 ms per
# Pendulum MVD epoch instead of about 0.3. XLA sets FTZ and DAZ around its computations, so the
# trainer's arithmetic is the flushed one; `_flush_denormals` sets the same two bits of this
# thread's MXCSR (x86; elsewhere it does nothing) and returns the old register.
_X86 = __import__("platform").machine().lower() in ("x86_64", "amd64", "i386", "i686")


@intrinsic
def _mxcsr_swap(typingctx, bits):
    """MXCSR |= bits (uint32); the old value."""
    def codegen(context, builder, signature, args):
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [ir.IntType(8).as_pointer()])
        st = cgutils.get_or_insert_function(builder.module, fnty, "llvm.x86.sse.stmxcsr")
        ld = cgutils.get_or_insert_function(builder.module, fnty, "llvm.x86.sse.ldmxcsr")
        old = cgutils.alloca_once(builder, i32)
        builder.call(st, [builder.bitcast(old, ir.IntType(8).as_pointer())])
        value = builder.load(old)
        new = cgutils.alloca_once(builder, i32)
        builder.store(builder.or_(value, builder.trunc(args[0], i32)), new)
        builder.call(ld, [builder.bitcast(new, ir.IntType(8).as_pointer())])
        return builder.zext(value, ir.IntType(64))
    return types.int64(bits), codegen


@intrinsic
def _mxcsr_set(typingctx, value):
    """MXCSR = value."""
    def codegen(context, builder, signature, args):
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [ir.IntType(8).as_pointer()])
        ld = cgutils.get_or_insert_function(builder.module, fnty, "llvm.x86.sse.ldmxcsr")
        new = cgutils.alloca_once(builder, i32)
        builder.store(builder.trunc(args[0], i32), new)
        builder.call(ld, [builder.bitcast(new, ir.IntType(8).as_pointer())])
        return context.get_dummy_value()
    return types.void(value), codegen


if _X86:
    @njit(cache=True)
    def _flush_denormals():
        return _mxcsr_swap(np.int64(0x8040))  # FTZ (bit 15) and DAZ (bit 6)

    @njit(cache=True)
    def _restore_mxcsr(old):
        _mxcsr_set(old)
else:  # pragma: no cover
    @njit(cache=True)
    def _flush_denormals():
        return np.int64(-1)

    @njit(cache=True)
    def _restore_mxcsr(old):
        pass


# ----------------------------------------------------------------------------------------------
# Random numbers: splitmix64, one stream per run
# ----------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _next(state):
    """Advance the run's uint64 state (state is a 1-element uint64 array); a uniform in (0, 1)."""
    state[0] += U64(0x9E3779B97F4A7C15)
    z = state[0]
    z = (z ^ (z >> U64(30))) * U64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> U64(27))) * U64(0x94D049BB133111EB)
    z = z ^ (z >> U64(31))
    return ((z >> U64(11)) + 0.5) * (1.0 / 9007199254740992.0)  # float64 in (0, 1)


@njit(cache=True, inline="always")
def _normal(state):
    u1, u2 = _next(state), _next(state)
    return F32(math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2))


@njit(cache=True, inline="always")
def _weibull(state):
    """Weibull(shape 2, scale sqrt 2): sqrt(2) sqrt(-log U) = sqrt(-2 log U)."""
    return F32(math.sqrt(-2.0 * math.log(_next(state))))


@njit(cache=True, inline="always")
def _uniform(state, lo, hi):
    return F32(lo + (hi - lo) * _next(state))


# ----------------------------------------------------------------------------------------------
# The environments (float32, as envs/pendulum.py's PendulumV0 and envs/mountain_car.py)
# ----------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def env_reset(env, rng, q):
    if env == 0:  # th ~ U[-pi, pi], thdot ~ U[-1, 1]
        q[0] = _uniform(rng, -math.pi, math.pi)
        q[1] = _uniform(rng, -1.0, 1.0)
    else:         # position ~ U[-0.6, -0.4], velocity 0
        q[0] = _uniform(rng, -0.6, -0.4)
        q[1] = F32(0.0)


@njit(cache=True, inline="always")
def env_step(env, q0, q1, a):
    """(q0', q1', reward, done) of one step from the physical state (q0, q1) with action a."""
    if env == 0:  # Pendulum-v0: the angle integrates the unclipped velocity
        u = min(max(a, F32(-2.0)), F32(2.0))
        th_n = q0 - F32(2.0) * _PI * np.floor((q0 + _PI) / (F32(2.0) * _PI))
        cost = th_n * th_n + F32(0.1) * q1 * q1 + F32(0.001) * u * u
        thdot = q1 + (F32(-15.0) * F32(math.sin(q0 + _PI)) + F32(3.0) * u) * F32(0.05)
        th = q0 + thdot * F32(0.05)
        thdot = min(max(thdot, F32(-8.0)), F32(8.0))
        return F32(th), F32(thdot), F32(-cost), F32(0.0)
    force = min(max(a, F32(-1.0)), F32(1.0))
    vel = q1 + force * F32(0.0015) - F32(0.0025) * F32(math.cos(F32(3.0) * q0))
    vel = min(max(vel, F32(-0.07)), F32(0.07))
    pos = min(max(q0 + vel, F32(-1.2)), F32(0.6))
    if pos == F32(-1.2) and vel < F32(0.0):
        vel = F32(0.0)
    done = pos >= F32(0.45) and vel >= F32(0.0)
    reward = (F32(100.0) if done else F32(0.0)) - F32(0.1) * a * a
    return F32(pos), F32(vel), F32(reward), F32(1.0 if done else 0.0)


@njit(cache=True, inline="always")
def env_obs(env, q0, q1, obs):
    if env == 0:
        obs[0], obs[1], obs[2] = F32(math.cos(q0)), F32(math.sin(q0)), q1
    else:
        obs[0], obs[1] = q0, q1


# ----------------------------------------------------------------------------------------------
# Factorised RBF features and values
# ----------------------------------------------------------------------------------------------
# A state x is held as its three factors g (3, PAD), g_k(x_k) = exp(-(z_k - centre)^2 / (2 0.1^2))
# on the tensor's axes (zero beyond 15; MountainCar's leading factor is [1, 0, ...]), and the
# products of its first two, h[b * A' + a] = g[0, a] g[1, b] (A' * PAD floats, A' = 16 or 1).
# The weights are stored transposed from the trainer's (A, B, C) tensor, as W[c, b * A' + a]
# (PAD rows, row c = 15 always zero): then every value is, per row c, one contiguous dot product
# of A * PAD floats, and every rank-one update one contiguous axpy, with the vector accumulators
# in registers (LLVM vectorises the row loops; fastmath's reassoc lets it split the sums).
CENTRES = np.array([-1.0 + 2.0 * c / (RBF_PER_DIM - 1) for c in range(PAD)], np.float32)

# The passes' sums may be reassociated (that is what lets LLVM vectorise them); no nnan / ninf:
# divergence must stay visible.
FAST = {"reassoc", "contract", "nsz", "arcp"}


@intrinsic
def _as_float32(typingctx, bits):
    """The float32 with the bits of the int32 `bits` (a bitcast, which LLVM vectorises)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.FloatType())
    return types.float32(types.int32), codegen


@njit(cache=True, inline="always", fastmath=FAST)
def _exp_neg(x):
    """exp(x) for x <= 0 in float32, written so that a loop over it vectorises (no libm call):
    Cephes' expf (Cody-Waite reduction to [-ln2/2, ln2/2], degree-6 polynomial, about 1 ulp),
    then the power of two from its exponent bits; 0 below -87.3, where exp(x) is a denormal that
    the flushed arithmetic (as XLA's) makes 0 anyway."""
    xc = max(x, F32(-87.3))
    n = np.floor(xc * F32(1.44269504) + F32(0.5))
    r = xc - n * F32(0.693359375) - n * F32(-2.12194440e-4)
    p = F32(1.9875691500e-4)
    p = p * r + F32(1.3981999507e-3)
    p = p * r + F32(8.3334519073e-3)
    p = p * r + F32(4.1665795894e-2)
    p = p * r + F32(1.6666665459e-1)
    p = p * r + F32(5.0000001201e-1)
    p = p * r * r + r + F32(1.0)
    two_n = _as_float32((np.int32(n) + np.int32(127)) << np.int32(23))
    return p * two_n if x >= F32(-87.3) else F32(0.0)


@njit(cache=True, inline="always")
def features(obs, low, high, g, h):
    """The factors g (3, PAD) of phi(obs) and their pair products h (A * PAD): for Pendulum
    g_k(z_k) = exp(-(z_k - linspace(-1, 1, 15))^2 / (2 0.1^2)), zero beyond 15; for MountainCar
    (2 dims) g[0] = [1, 0, ...] and the two dims are g[1], g[2]."""
    d = low.shape[0]
    off = 3 - d
    if off:
        for c in range(PAD):
            g[0, c] = F32(0.0)
        g[0, 0] = F32(1.0)
    inv = F32(-1.0 / (2.0 * RBF_WIDTH * RBF_WIDTH))
    for k in range(d):
        z = F32(2.0) * (obs[k] - low[k]) / (high[k] - low[k]) - F32(1.0)
        row = g[off + k]
        for c in range(PAD):                  # 16 lanes, one vector
            x = z - CENTRES[c]
            row[c] = _exp_neg(inv * x * x)
        row[PAD - 1] = F32(0.0)
    pairs(g, h.shape[0] // PAD, h)


@njit(cache=True, inline="always")
def pairs(g, A, h):
    """h[b * A + a] = g[0, a] g[1, b] for a < A: a row of A products per b (written so that
    the loop over a vectorises: g[1, b] is read before the row's stores; with the loop over b
    inside, LLVM could not prove the stores leave g alone and kept it scalar: 84 against 48 ns
    for Pendulum's 256 products in a micro-benchmark at load 2.5)."""
    g0 = g[0]
    for b in range(PAD):
        gb = g[1, b]
        hb = h[b * A:(b + 1) * A]
        for a in range(A):
            hb[a] = g0[a] * gb


@njit(cache=True, inline="always")
def kernel(g1, g2):
    """phi(s1) . phi(s2) from the factors: kappa^2 prod_k g1_k . g2_k."""
    out = _KAPPA * _KAPPA
    for k in range(3):
        s = F32(0.0)
        for c in range(PAD):
            s += g1[k, c] * g2[k, c]
        out *= s
    return out


@njit(cache=True, fastmath=FAST)
def value(w, h, g2):
    """w . phi(x) for x given by its pair products h and last factor g2 (one pass over w)."""
    R = h.shape[0]
    out = F32(0.0)
    for c in range(RBF_PER_DIM):
        row = w[c]
        s = F32(0.0)
        for r in range(R):
            s += h[r] * row[r]
        out += g2[c] * s
    return out * _KAPPA


@njit(cache=True, fastmath=FAST)
def values(w, hs, gs, n, out):
    """out[j] = w . phi(x_j) for the first n states (pair products hs[j], factors gs[j])."""
    for j in range(n):
        out[j] = value(w, hs[j], gs[j, 2])


@njit(cache=True, fastmath=FAST)
def add_outer(w, coef, hu, gu2):
    """w += coef phi(u): a rank-one update (the lazy update's last flush)."""
    R = hu.shape[0]
    ck = coef * _KAPPA
    for c in range(RBF_PER_DIM):
        uc = ck * gu2[c]
        row = w[c]
        for r in range(R):
            row[r] += uc * hu[r]


@njit(cache=True, fastmath=FAST)
def step_pass_mvd(theta, eta, c_theta, c_eta, hu, gu2, hs, gs, out):
    """One MVD step's pass over both tensors: theta += c_theta phi(u), eta += c_eta phi(u) (the
    last step's updates, u = s_t given by its pair products hu and last factor gu2), and, under
    the updated weights, out = theta . phi(s'), V(s'), V(s'+), V(s'-) for the three states
    hs[j], gs[j]. Each entry of each tensor is read once, updated and contracted while it is in
    a register, and written once."""
    R = hu.shape[0]
    ct, ce = c_theta * _KAPPA, c_eta * _KAPPA
    h0, h1, h2 = hs[0], hs[1], hs[2]
    ot, o0, o1, o2 = F32(0.0), F32(0.0), F32(0.0), F32(0.0)
    for c in range(RBF_PER_DIM):
        ut, ue = ct * gu2[c], ce * gu2[c]
        trow, erow = theta[c], eta[c]
        st, s0, s1, s2 = F32(0.0), F32(0.0), F32(0.0), F32(0.0)
        for r in range(R):
            p = hu[r]
            y = trow[r] + ut * p
            trow[r] = y
            x = erow[r] + ue * p
            erow[r] = x
            st += h0[r] * y
            s0 += h0[r] * x
            s1 += h1[r] * x
            s2 += h2[r] * x
        ot += gs[0, 2, c] * st
        o0 += gs[0, 2, c] * s0
        o1 += gs[1, 2, c] * s1
        o2 += gs[2, 2, c] * s2
    out[0], out[1], out[2], out[3] = ot * _KAPPA, o0 * _KAPPA, o1 * _KAPPA, o2 * _KAPPA


@njit(cache=True, fastmath=FAST)
def step_pass_sf(theta, eta, c_theta, c_eta, hu, gu2, h, g2, out):
    """One SF step's pass over both tensors: the last step's updates, then theta . phi(s') and
    V(s') under the updated weights (out[0], out[1]); one read and one write of each entry."""
    R = hu.shape[0]
    ct, ce = c_theta * _KAPPA, c_eta * _KAPPA
    ot, o0 = F32(0.0), F32(0.0)
    for c in range(RBF_PER_DIM):
        ut, ue = ct * gu2[c], ce * gu2[c]
        trow, erow = theta[c], eta[c]
        st, s0 = F32(0.0), F32(0.0)
        for r in range(R):
            p = hu[r]
            y = trow[r] + ut * p
            trow[r] = y
            x = erow[r] + ue * p
            erow[r] = x
            st += h[r] * y
            s0 += h[r] * x
        ot += g2[c] * st
        o0 += g2[c] * s0
    out[0], out[1] = ot * _KAPPA, o0 * _KAPPA


# ----------------------------------------------------------------------------------------------
# One run: every epoch
# ----------------------------------------------------------------------------------------------
@njit(cache=True)
def probe(env, mvd, q0, q1, mu, v, sigma, eta, rng, low, high, gp, hp, acts, vals, rew, dn,
          draws, obs):
    """Variance (ddof 1) of PROBE_SAMPLES estimates of dJ/dmu at the state (q0, q1), nothing
    updated: SF (Q(a) - V(s)) (a - mu) / sigma^2, MVD c (Q(a+) - Q(a-)); every Q one env step
    from the state plus gamma V(s') (V(s') = 0 if that step terminates)."""
    per = 2 if mvd else 1
    ns = per * PROBE_SAMPLES
    for i in range(PROBE_SAMPLES):
        if mvd:
            wdraw = sigma * _weibull(rng)
            acts[2 * i], acts[2 * i + 1] = mu + wdraw, mu - wdraw
        else:
            acts[i] = mu + sigma * _normal(rng)
    for j in range(ns):
        n0, n1, r, d = env_step(env, q0, q1, acts[j])
        rew[j], dn[j] = r, d
        env_obs(env, n0, n1, obs)
        features(obs, low, high, gp[j], hp[j])
    values(eta, hp, gp, ns, vals)
    gamma = F32(GAMMA)
    for i in range(PROBE_SAMPLES):
        if mvd:
            qp = rew[2 * i] + gamma * (F32(1.0) - dn[2 * i]) * vals[2 * i]
            qm = rew[2 * i + 1] + gamma * (F32(1.0) - dn[2 * i + 1]) * vals[2 * i + 1]
            draws[i] = F32(1.0 / (math.sqrt(2.0 * math.pi) * sigma)) * (qp - qm)
        else:
            qa = rew[i] + gamma * (F32(1.0) - dn[i]) * vals[i]
            draws[i] = (qa - v) * (acts[i] - mu) / (sigma * sigma)
    mean = F32(0.0)
    for i in range(PROBE_SAMPLES):
        mean += draws[i]
    mean /= F32(PROBE_SAMPLES)
    var = F32(0.0)
    for i in range(PROBE_SAMPLES):
        var += (draws[i] - mean) * (draws[i] - mean)
    return var / F32(PROBE_SAMPLES - 1)


@njit(cache=True)
def run_one(env, mvd, epochs, length, low, high, rng, theta, eta, returns, eval_returns,
            grad_variance):
    """Every epoch of one run (probe, training episode, evaluation) on its weights theta, eta
    (PAD, A * PAD), updated in place, its rng state (1 uint64) and its rows of the outputs.
    Every buffer is allocated here, once per run; the steps allocate nothing."""
    R = theta.shape[1]
    obs = np.zeros(3, np.float32)
    q = np.zeros(2, np.float32)
    g = np.zeros((3, PAD), np.float32)            # s_t: factors, pair products
    h = np.zeros(R, np.float32)
    gu = np.zeros((3, PAD), np.float32)           # the pending update's state (s_{t-1})
    hu = np.zeros(R, np.float32)
    gs = np.zeros((3, 3, PAD), np.float32)        # s', s'+, s'-
    hs = np.zeros((3, R), np.float32)
    gp = np.zeros((2 * PROBE_SAMPLES, 3, PAD), np.float32)
    hp = np.zeros((2 * PROBE_SAMPLES, R), np.float32)
    vals = np.zeros(2 * PROBE_SAMPLES, np.float32)
    rew = np.zeros(2 * PROBE_SAMPLES, np.float32)
    dn = np.zeros(2 * PROBE_SAMPLES, np.float32)
    pacts = np.zeros(2 * PROBE_SAMPLES, np.float32)
    draws = np.zeros(PROBE_SAMPLES, np.float32)
    acts = np.zeros(3, np.float32)
    nq0 = np.zeros(3, np.float32)
    nq1 = np.zeros(3, np.float32)
    qv = np.zeros(3, np.float32)
    sv = np.zeros(4, np.float32)                  # a step pass's values
    nb = 3 if mvd else 1                          # env steps (and critic values) per step
    gamma, alr, clr = F32(GAMMA), F32(ACTOR_LR), F32(CRITIC_LR)
    for ep in range(epochs):
        sigma = F32(SIGMA_START + (SIGMA_END - SIGMA_START) * ep / max(epochs - 1, 1))
        c_mvd = F32(1.0 / (math.sqrt(2.0 * math.pi) * sigma))
        env_reset(env, rng, q)
        q0, q1 = q[0], q[1]
        env_obs(env, q0, q1, obs)
        features(obs, low, high, g, h)
        mu, v = value(theta, h, g[2]), value(eta, h, g[2])
        grad_variance[ep] = probe(env, mvd, q0, q1, mu, v, sigma, eta, rng, low, high, gp, hp,
                                  pacts, vals, rew, dn, draws, obs)
        # --- the training episode; each step's updates applied inside the next step's pass --
        pend_theta, pend_eta = F32(0.0), F32(0.0)
        alive, ret = F32(1.0), F32(0.0)
        for t in range(length):
            a = mu + sigma * _normal(rng)         # a_t ~ pi(.|s_t)
            acts[0] = a
            if mvd:                               # a+-: mu +- sigma W, one W for both
                wdraw = sigma * _weibull(rng)
                acts[1], acts[2] = mu + wdraw, mu - wdraw
            for k in range(nb):
                nq0[k], nq1[k], rew[k], dn[k] = env_step(env, q0, q1, acts[k])
                env_obs(env, nq0[k], nq1[k], obs)
                features(obs, low, high, gs[k], hs[k])
            # one pass over theta and eta: last step's updates, then theta . phi(s'), V(s') (and
            # V(s'+), V(s'-)) under them
            if mvd:
                step_pass_mvd(theta, eta, pend_theta, pend_eta, hu, gu[2], hs, gs, sv)
            else:
                step_pass_sf(theta, eta, pend_theta, pend_eta, hu, gu[2], hs[0], gs[0, 2], sv)
            mu_old = sv[0]
            for k in range(nb):
                vals[k] = sv[1 + k]
            last = F32(1.0) if t < length - 1 else F32(0.0)  # V(s') = 0 at the time limit
            for k in range(nb):
                qv[k] = rew[k] + gamma * (F32(1.0) - dn[k]) * last * vals[k]
            delta = qv[0] - v                     # TD error
            c_eta = clr * alive * delta           # eta += c_eta phi(s_t)
            if mvd:  # critic first: V(s'+-) under the just-updated critic, in closed form
                qp = qv[1] + gamma * (F32(1.0) - dn[1]) * last * c_eta * kernel(g, gs[1])
                qm = qv[2] + gamma * (F32(1.0) - dn[2]) * last * c_eta * kernel(g, gs[2])
                signal = c_mvd * (qp - qm)
            else:
                signal = delta * (a - mu) / (sigma * sigma)
            c_theta = alr * alive * signal        # theta += c_theta phi(s_t)
            k_next = kernel(g, gs[0])
            mu = mu_old + c_theta * k_next        # theta . phi(s_{t+1}), updated theta
            v = vals[0] + c_eta * k_next          # V(s_{t+1}), updated eta
            pend_theta, pend_eta = c_theta, c_eta
            gu[:, :] = g                          # s_t becomes the pending update's state
            hu[:] = h
            g[:, :] = gs[0]                       # s_{t+1} becomes s_t
            h[:] = hs[0]
            q0, q1 = nq0[0], nq1[0]
            ret += alive * rew[0]
            alive *= F32(1.0) - dn[0]
            if alive == F32(0.0):
                break
        add_outer(theta, pend_theta, hu, gu[2])
        add_outer(eta, pend_eta, hu, gu[2])
        returns[ep] = ret
        # --- the evaluation episode: the mean action from a fresh state ---------------------
        env_reset(env, rng, q)
        q0, q1 = q[0], q[1]
        total = F32(0.0)
        for t in range(length):
            env_obs(env, q0, q1, obs)
            features(obs, low, high, g, h)
            q0, q1, r, d = env_step(env, q0, q1, value(theta, h, g[2]))
            total += r
            if d > F32(0.0):
                break
        eval_returns[ep] = total


@njit(cache=True, parallel=True)
def run_all(env, mvd, epochs, length, low, high, rngs, theta, eta, returns, eval_returns,
            grad_variance):
    """Every run, parallel over runs: each thread trains whole runs, every epoch of each."""
    for i in prange(rngs.shape[0]):
        old = _flush_denormals()               # this worker thread's MXCSR, restored below
        run_one(env, mvd, epochs, length, low, high, rngs[i], theta[i], eta[i], returns[i],
                eval_returns[i], grad_variance[i])
        _restore_mxcsr(old)


def seeds(seed: int, runs: int) -> np.ndarray:
    """(runs, 8) uint64: column 0 is each run's splitmix64 state, one stream per run, from (seed,
    run); the other 7 pad each state to its own 64-byte cache line, so that two threads'
    runs never write to one line (false sharing)."""
    ss = np.random.SeedSequence([int(seed)])
    out = np.zeros((runs, 8), np.uint64)
    out[:, 0] = ss.generate_state(runs, np.uint64)
    return out


def weight_shape(env_name: str) -> tuple:
    """The trainer's shape of a weight tensor, (A, B, C): (15, 15, 16) for Pendulum, (1, 15, 16)
    for MountainCar (the last axis padded to 16)."""
    d = len(ENVS[env_name][1])
    return (RBF_PER_DIM,) * (d - 2) + (1,) * (3 - d) + (RBF_PER_DIM, PAD)


def stored_shape(env_name: str) -> tuple:
    """The loop's own layout of a weight tensor: (PAD, PAD * A'), W[c, b * A' + a], with A
    padded to A' = PAD (Pendulum: rows of 256 floats, a whole number of vectors) or 1
    (MountainCar)."""
    return (PAD, (PAD if weight_shape(env_name)[0] > 1 else 1) * PAD)


def to_stored(w: np.ndarray) -> np.ndarray:
    """(..., A, B, C) in the trainer's layout -> (..., PAD, A' * PAD), a and b padded."""
    *lead, A, B, C = w.shape
    A2 = PAD if A > 1 else 1
    out = np.zeros(tuple(lead) + (C, PAD, A2), np.float32)
    out[..., :B, :A] = np.swapaxes(w, -1, -3)
    return out.reshape(tuple(lead) + (C, PAD * A2))


def from_stored(w: np.ndarray) -> np.ndarray:
    """The inverse of to_stored: (..., PAD, A' * PAD) -> (..., A, 15, PAD)."""
    *lead, C, R = w.shape
    w = w.reshape(tuple(lead) + (C, PAD, R // PAD))
    A = RBF_PER_DIM if R > PAD else 1
    return np.ascontiguousarray(np.swapaxes(w, -1, -3)[..., :A, :RBF_PER_DIM, :])


def run(env_name: str, estimator: str, runs: int = 30, epochs: int = 500, seed: int = 0,
        threads: int | None = None) -> dict:
    """Train `runs` independent runs for `epochs` epochs in parallel and time it.

    Returns returns, eval_returns, grad_variance (runs, epochs), theta and eta (runs, 15, 15,
    16) or (runs, 1, 15, 16), wall_s and cpu_s of the whole call, compile_s (the first call in
    this process compiles, or loads numba's on-disk cache; 0 after), threads, and the settings.
    """
    if env_name not in ENVS:
        raise ValueError(f"env_name must be one of {sorted(ENVS)}, got {env_name!r}")
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {list(ESTIMATORS)}, got {estimator!r}")
    for name, value in (("runs", runs), ("epochs", epochs)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be a positive integer, got {value!r}")
    compile_s = compile()
    env, low, high, length = ENVS[env_name]
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    if threads is not None:
        numba.set_num_threads(int(threads))
    shape = stored_shape(env_name)
    theta = np.zeros((runs,) + shape, np.float32)
    eta = np.zeros((runs,) + shape, np.float32)
    out = {k: np.zeros((runs, epochs), np.float32)
           for k in ("returns", "eval_returns", "grad_variance")}
    rngs = seeds(seed, runs)
    t0, c0 = time.perf_counter(), time.process_time()
    # runs handed out one at a time (dynamic scheduling): a thread whose core is busy with
    # something else, or whose runs end early (MountainCar's goal), does not hold the rest up
    with numba.parallel_chunksize(1):
        run_all(env, estimator == "mvd", epochs, length, low, high, rngs, theta, eta,
                out["returns"], out["eval_returns"], out["grad_variance"])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return dict(out, theta=from_stored(theta), eta=from_stored(eta), wall_s=wall, cpu_s=cpu, compile_s=compile_s,
                wall_s_per_run_epoch=wall / (runs * epochs), threads=numba.get_num_threads(),
                env=env_name, estimator=estimator, runs=runs, epochs=epochs, seed=seed)


_COMPILED = []


def compile() -> float:
    """Compile the kernels (or load them from numba's cache) with a one-epoch call; the
    seconds it took the first time in this process, 0 after."""
    if _COMPILED:
        return 0.0
    t0 = time.perf_counter()
    low, high = np.asarray(ENVS["pendulum"][1], np.float32), np.asarray(ENVS["pendulum"][2],
                                                                         np.float32)
    z = lambda: np.zeros((1,) + stored_shape("pendulum"), np.float32)  # noqa: E731
    o = lambda: np.zeros((1, 1), np.float32)  # noqa: E731
    run_all(0, True, 1, 1, low, high, seeds(0, 1), z(), z(), o(), o(), o())
    _COMPILED.append(time.perf_counter() - t0)
    return _COMPILED[0]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Numba AC-SF / AC-MVD loop, parallel over runs")
    p.add_argument("--env", choices=sorted(ENVS), default="pendulum")
    p.add_argument("--estimator", choices=ESTIMATORS, default="mvd")
    p.add_argument("--runs", type=int, default=30)
    p.add_argument("--epochs", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    args = p.parse_args(argv)
    try:
        out = run(args.env, args.estimator, args.runs, args.epochs, args.seed, args.threads)
    except ValueError as e:
        p.error(str(e))
    print(f"{out['env']} {out['estimator']}: {out['runs']} runs x {out['epochs']} epochs, "
          f"{out['threads']} threads: compile {out['compile_s']:.2f} s, run {out['wall_s']:.2f} s "
          f"({out['wall_s_per_run_epoch'] * 1e3:.3f} ms per run-epoch)")
    print(f"last-100-epoch mean return: {out['returns'][:, -100:].mean():.2f}")


if __name__ == "__main__":
    main()
