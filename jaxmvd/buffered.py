"""Linear functions of RBF features whose latest rank-one updates are kept as factors.

Every actor and critic update of Algorithms 1 and 2 is rank one, w <- w + c phi(s_t). Writing it
into the n^d-entry tensor at every step costs a full pass over memory; keeping the last K updates
as (c_j, factors of s_j) costs 1 + d*m numbers each, and a value is still exact:

    w . phi(x) = base . phi(x) + sum_j c_j phi(s_j) . phi(x),

where phi(s_j) . phi(x) is a product of d short dot products (`RBF.kernel_columns`). Every K steps
the K updates are added to the base in one pass over it (`flush`).

The actor and the critic are updated at the same states s_t, so one buffer of factors serves
several weight tensors (`bases`), each with its own column of coefficients. The factors are
stored by column, (d, m, K), the layout the kernel's dot reads (`RBF.kernel_columns`).
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jaxmvd.features import RBF


@dataclasses.dataclass(frozen=True)
class BufferedWeights:
    bases: tuple       # P weight tensors, each of shape rbf.shape
    gt: jax.Array      # factors of the states of the buffered updates, by column: (d, m, K)
    coef: jax.Array    # their coefficients c_j for each tensor, (K, P); 0 for an empty slot

    @classmethod
    def start(cls, bases, rbf: RBF, block: int) -> "BufferedWeights":
        bases = tuple(bases)
        dtype = bases[0].dtype
        return cls(bases, jnp.zeros((rbf.dim, rbf.padded, block), dtype),
                   jnp.zeros((block, len(bases)), dtype))

    def values(self, rbf: RBF, i: int, gs, kernels=None):
        """bases[i] . phi(x_q) for the factors gs (Q, d, m) of Q states, shape (Q,). kernels:
        the (K, Q) matrix `rbf.kernel_columns(self.gt, gs)`, when the caller has it."""
        if kernels is None:
            kernels = rbf.kernel_columns(self.gt, gs)
        return rbf.dot_many(self.bases[i], gs) + self.coef[:, i] @ kernels

    def add(self, slot, coefs, g) -> "BufferedWeights":
        """Record bases[i] <- bases[i] + coefs[i] phi(s) in buffer slot `slot` (which must be
        empty), for every i."""
        hit = jnp.arange(self.gt.shape[-1]) == slot
        return dataclasses.replace(
            self, gt=jnp.where(hit, g[..., None], self.gt),
            coef=jnp.where(hit[:, None], jnp.stack(coefs)[None], self.coef))

    def flush(self, rbf: RBF) -> tuple:
        """The weight tensors with every buffered update applied."""
        g = jnp.moveaxis(self.gt, -1, 0)
        return tuple(rbf.add_outer_sum(b, self.coef[:, i], g)
                     for i, b in enumerate(self.bases))


jax.tree_util.register_dataclass(BufferedWeights, data_fields=["bases", "gt", "coef"],
                                 meta_fields=[])
