"""Radial-basis features (the paper's Appendix A), factorised over state dimensions.

The observation is scaled to z in [-1, 1]^d by the observation bounds, the centres are the full
grid linspace(-1, 1, n)^d, and each feature is the normalised Gaussian kernel

    phi_i(s) = exp(-||z - c_i||^2 / (2 sigma_r^2)) / (sigma_r sqrt(2 pi)).

Because ||z - c||^2 is a sum over dimensions, phi(s) is a scaled Kronecker product of d vectors of
length n, the per-dimension factors g_k(z_k) = exp(-(z_k - linspace(-1, 1, n))^2 / (2 sigma_r^2)):

    phi(s) = kappa * g_1 (x) g_2 (x) ... (x) g_d,   kappa = 1 / (sigma_r sqrt(2 pi)).

A linear function w . phi(s) is then a contraction of the weight tensor (n entries per axis) with
the d factors, and the rank-one update w += alpha phi(s) an outer product: the n^d-vector phi is
never built by evaluating n^d exponentials. `dense` is the direct formula, for tests.

`lane` pads the last axis of the weight tensor (and the factors) with zeros up to a multiple of
`lane` entries, so that the innermost loops run on whole SIMD vectors (15 -> 16 halves the time of
a contraction on AVX-512 CPUs). The padded weights stay exactly zero: their factor entries are 0.
"""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

# Up to this many query states, `dot_many` and `kernel_columns` take them one at a time.
SPLIT_STATES = 4


@dataclasses.dataclass(frozen=True)
class RBF:
    low: np.ndarray          # observation lower bounds, shape (d,)
    high: np.ndarray         # observation upper bounds, shape (d,)
    per_dim: int             # n centres per dimension
    width: float             # sigma_r (may be a traced scalar inside the trainer)
    lane: int = 1            # pad the last axis to a multiple of this
    inline: bool = False     # values with no library call (`dot_many`, `_dot_inline`)

    @property
    def dim(self) -> int:
        return len(self.low)

    @property
    def num_features(self) -> int:
        return self.per_dim ** self.dim

    @property
    def padded(self) -> int:
        """m: the last axis' length, n rounded up to a multiple of `lane`."""
        return -(-self.per_dim // self.lane) * self.lane

    @property
    def shape(self) -> tuple[int, ...]:
        """The weight tensor's shape, (n,) * (d - 1) + (m,)."""
        return (self.per_dim,) * (self.dim - 1) + (self.padded,)

    def unpad(self, w):
        """Weights of shape (..., *self.shape) -> (..., n ** d), dropping the zero padding."""
        return w[..., : self.per_dim].reshape(w.shape[: w.ndim - self.dim] + (-1,))

    @property
    def kappa(self):
        return 1.0 / (self.width * math.sqrt(2.0 * math.pi))

    def scale(self, obs):
        low, high = jnp.asarray(self.low, jnp.float32), jnp.asarray(self.high, jnp.float32)
        return 2.0 * (obs - low) / (high - low) - 1.0

    def factors(self, obs):
        """The per-dimension Gaussian factors g_k, shape (..., d, m) for obs of shape (..., d)
        (zero beyond the n-th entry).

        Computed on one flat vector of all (state, dimension, centre) triples: XLA on the CPU
        vectorises the exponential of a rank-1 (rank 2 under a vmap) array, not of a rank-3 one
        with the centres broadcast into it (1.4 against 7.8 us for 15 runs x 3 states).
        """
        obs = jnp.asarray(obs)
        lead, d, m = obs.shape[:-1], self.dim, self.padded
        centres = np.zeros(m, np.float32)
        centres[: self.per_dim] = np.linspace(-1.0, 1.0, self.per_dim, dtype=np.float32)
        real = np.arange(m) < self.per_dim
        count = int(np.prod(lead, dtype=np.int64)) * d
        z = jnp.broadcast_to(self.scale(obs).reshape(count, 1), (count, m)).reshape(-1)
        g = jnp.exp(-((z - np.tile(centres, count)) ** 2) / (2.0 * self.width**2))
        g = jnp.where(np.tile(real, count), g, 0.0)
        return g.reshape(lead + (d, m))

    def _per_axis(self, g):
        """The factors as the weight tensor's axes see them: the first d - 1 cut to n entries,
        the last kept at its padded length m. g: (..., d, m) -> a list of d arrays."""
        return [g[..., k, :] if k == self.dim - 1 else g[..., k, : self.per_dim]
                for k in range(self.dim)]

    def dot(self, w, g):
        """w . phi(s) for phi given by its factors g (d, m)."""
        return self.dot_many(w, g[None])[0]

    def dot_many(self, w, gs):
        """(w . phi(s_1), ..., w . phi(s_k)) for factors gs of shape (k, d, m), in one pass over w.

        The first axis is contracted first: measured on the CPU, that is faster than starting
        from the last (see benchmarks/results/HISTORY.md).
        """
        if self.inline:
            return self._dot_inline(w, gs)
        if 1 < gs.shape[0] <= SPLIT_STATES:
            # A few states: one matrix-vector pass per state. XLA's CPU backend would hand
            # the batched product to a library kernel, which keeps the episode's loop out of
            # its one-kernel small loops (jaxmvd.backend.use_small_loop_kernels).
            return jnp.stack([self.dot_many(w, gs[j:j + 1])[0] for j in range(gs.shape[0])])
        first, *rest = self._per_axis(gs)
        if gs.shape[0] == 1 and self.dim >= 3:
            # One state and slabs w[a] of n^(d-2) m entries: an unrolled sum of the slabs is
            # faster on the CPU than a batched matrix-vector product for d >= 3 (Pendulum), slower
            # for d = 2 (MountainCar), as measured (see benchmarks/results/HISTORY.md).
            out = sum(w[a] * first[0, a] for a in range(self.per_dim))[None]
        else:
            out = jnp.einsum("a...,ka->k...", w, first)
        for g_k in rest:
            out = jnp.einsum("kb...,kb->k...", out, g_k)
        return self.kappa * out

    def _dot_inline(self, w, gs):
        """`dot_many` as products and sums over each axis in turn, which XLA emits in line:
        no dot it would hand to Eigen or YNN. XLA's CPU backend compiles a loop into one
        kernel only where nothing in it (nested loops included) calls a library, so with
        `inline` a lane's whole program can be one kernel
        (`jaxmvd.algorithms.fast_ac.FastAC.grouped_chunk`)."""
        *heads, last = self._per_axis(gs)
        out = w[None]                                      # (1 or k, n, ..., n, m)
        for g_k in heads:
            out = jnp.sum(out * g_k.reshape(g_k.shape + (1,) * (out.ndim - 2)), axis=1)
        return self.kappa * jnp.sum(out * last, axis=-1)

    def outer(self, g):
        """phi(s) as a tensor of self.shape, from its factors."""
        out, *rest = self._per_axis(g)
        for g_k in rest:
            out = out[..., None] * g_k
        return self.kappa * out

    def kernel(self, g1, g2):
        """phi(s1) . phi(s2) = kappa^2 prod_k g1_k . g2_k (n d multiply-adds, not n^d)."""
        return self.kappa**2 * jnp.prod(jnp.sum(g1 * g2, axis=-1))

    def kernel_matrix(self, g1, g2):
        """phi(s_i) . phi(s'_j) for factors g1 (k, d, m) and g2 (q, d, m): shape (k, q)."""
        return self.kernel_columns(jnp.moveaxis(g1, 0, -1), g2)

    def kernel_columns(self, gt, g2):
        """`kernel_matrix(g1, g2)` for g1 stored by column, gt = g1 moved to (d, m, k): the
        layout XLA's CPU dot takes it in, so that a buffer of factors kept this way is read in
        place (stored as (k, d, m), it was transposed into a copy at every step)."""
        if 1 < g2.shape[0] <= SPLIT_STATES:   # a few states: one at a time (`dot_many`)
            return jnp.concatenate([self.kernel_columns(gt, g2[j:j + 1])
                                    for j in range(g2.shape[0])], axis=1)
        return self.kappa**2 * jnp.prod(jnp.einsum("dmi,jdm->ijd", gt, g2), axis=-1)

    def add_outer_sum(self, w, coef, gs):
        """w + sum_j coef_j phi(s_j) for factors gs (K, d, m): a rank-K update of the tensor w.

        The outer products of the first d - 1 factors are formed for each j (K n^(d-1) numbers),
        then the K terms times the last factor are added in an unrolled sum that XLA fuses into
        one pass over w. Measured on the CPU (15 runs, Pendulum's 15 x 15 x 16 tensor, K = 8):
        8.5 us per update, against 69 us for one einsum and 92 us for an outer product followed
        by a batched matmul.
        """
        *lead, last = self._per_axis(gs)
        head = self.kappa * coef                          # (K,)
        for g_k in lead:                                  # (K, n, ..., n)
            head = head[..., None] * g_k.reshape(g_k.shape[:1] + (1,) * (head.ndim - 1)
                                                 + g_k.shape[1:])
        # Materialise head: fused into the loop below, it would be recomputed for every entry.
        # (XLA's CPU pipeline removes the barrier: none is left in its optimised HLO.)
        head = jax.lax.optimization_barrier(head)
        for j in range(coef.shape[0]):
            w = w + head[j][..., None] * last[j]
        return w

    def norm(self, g):
        """||phi(s)||, from the factors."""
        return jnp.sqrt(self.kernel(g, g))

    def dense(self, obs):
        """phi(s) by the direct formula, shape (n^d,): the reference the factorisation must match."""
        centres_1d = np.linspace(-1.0, 1.0, self.per_dim)
        grid = np.stack(np.meshgrid(*([centres_1d] * self.dim), indexing="ij"), -1)
        centres = jnp.asarray(grid.reshape(-1, self.dim), jnp.float32)
        sq = jnp.sum((self.scale(obs)[None, :] - centres) ** 2, axis=-1)
        return self.kappa * jnp.exp(-sq / (2.0 * self.width**2))
