"""Linear functions of RBF features whose latest rank-one updates are kept as factors.

Every actor and critic update of Algorithms 1 and 2 is rank one, w <- w + c phi(s_t). Writing it
into the n^d-entry tensor at every step costs a full pass over memory; keeping the last K updates
as (c_j, factors of s_j) costs 2 + d*m numbers each, and a value is still exact:

    w . phi(x) = base . phi(x) + sum_j c_j phi(s_j) . phi(x),

where phi(s_j) . phi(x) is a product of d short dot products (`RBF.kernel_matrix`). Every K steps
the K updates are added to the base in one pass over it (`flush`).
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from jaxmvd.features import RBF


@dataclasses.dataclass(frozen=True)
class BufferedWeights:
    base: jax.Array    # the weight tensor, shape rbf.shape
    g: jax.Array       # factors of the states of the buffered updates, (K, d, m)
    coef: jax.Array    # their coefficients c_j, (K,); 0 for an empty slot

    @classmethod
    def start(cls, base, rbf: RBF, block: int) -> "BufferedWeights":
        return cls(base, jnp.zeros((block, rbf.dim, rbf.padded), base.dtype),
                   jnp.zeros((block,), base.dtype))

    def values(self, rbf: RBF, gs, kernels=None):
        """w . phi(x_q) for the factors gs (Q, d, m) of Q states, shape (Q,). kernels: the
        (K, Q) matrix phi(s_j) . phi(x_q) of the buffered states, when the caller has it."""
        if kernels is None:
            kernels = rbf.kernel_matrix(self.g, gs)
        return rbf.dot_many(self.base, gs) + self.coef @ kernels

    def add(self, slot, c, g) -> "BufferedWeights":
        """Record w <- w + c phi(s) in buffer slot `slot` (which must be empty)."""
        return dataclasses.replace(self, g=self.g.at[slot].set(g), coef=self.coef.at[slot].set(c))

    def flush(self, rbf: RBF):
        """The weight tensor with every buffered update applied."""
        return rbf.add_outer_sum(self.base, self.coef, self.g)


jax.tree_util.register_dataclass(BufferedWeights, data_fields=["base", "g", "coef"], meta_fields=[])
