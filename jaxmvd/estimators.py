"""Unbiased one-sample estimators of the gradients d/dmu and d/dsigma of E_{a~N(mu, diag sigma^2)}
[Q(a)] for a diagonal Gaussian policy of any action dimension D.

These are the only place where AC-SF and AC-MVD differ (the paper's Sections 2.2, 4 and 5.2).
Each estimator is ONE `Estimator` value in `REGISTRY`; the trainer's step, its variance probe and
`gaussian_mean_grad` / `gaussian_std_grad` all read it, so the estimator that is tested in
isolation is the one that trains. Per coordinate i (a = mu + sigma eps, eps ~ N(0, I)):

- score function (Algorithm 1, Eq. 2):  (Q(a) - b) (a_i - mu_i) / sigma_i^2.
  With the baseline b = V(s) this is the TD-error form of Algorithm 1; b = 0 is "sf-nobaseline".
- measure-valued derivative (Algorithm 2, Section 5.2; per coordinate as in Mohamed et al. 2020,
  Section 6): c_i (Q(a^{i+}) - Q(a^{i-})), c_i = 1 / (sqrt(2 pi) sigma_i), where a^{i+-} is the
  sampled action a with its coordinate i replaced by mu_i + sigma_i W_i (resp. mu_i - sigma_i W'_i),
  W, W' ~ Weibull(shape 2, scale sqrt(2)): 2D branch actions. The "common random number"
  coupling takes W' = W ("mvd"); "mvd-uncoupled" draws them independently. For D = 1 the
  branches are the paper's a+- = mu +- sigma W.
- pathwise (reparameterisation): dQ/da_i at a, through a differentiable environment.

For the standard deviation (REFERENCE.md, "Measure-valued derivative of a Gaussian"; the density's
d/dsigma N(a; mu, sigma^2) = N(a) ((a - mu)^2 / sigma^3 - 1 / sigma)), per coordinate:

- score function: (Q(a) - b) ((a_i - mu_i)^2 - sigma_i^2) / sigma_i^3, the same a.
- measure-valued: (1/sigma_i) (Q(a with a_i = mu_i + sigma_i M_i) - Q(a with a_i = mu_i +
  sigma_i N_i)), M double-sided Maxwell (density x^2 phi(x)), N standard normal: 2D more branches.
  "mvd" couples them as N = U M with U ~ U(0, 1), which is exactly N(0, 1); "mvd-uncoupled" draws
  N independently. The constant 1/sigma is part of this triple (it is not the mean's c, and
  `Config.mvd_constant` does not remove it).
- pathwise: dQ/da_i (a_i - mu_i) / sigma_i = dQ/da_i eps_i, at the same a as the mean's.

Shapes: mu, sigma are scalars (D = 1, the paper's policy: shape ()) or vectors (D,); branch
actions are (K,) for scalars and (K, D) for vectors; a signal has mu's shape.

To add an estimator: define its `Estimator` (its noise, its branch actions, its two signals)
and `register` it below; `Config`, the trainer, the probe and the CLI take it by name.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Optional

import jax
import jax.numpy as jnp

from jaxmvd.fields import check_built_in, check_estimator


# ----------------------------------------------------------------------------------------------
# The pieces: noise, branch actions, signals
# ----------------------------------------------------------------------------------------------
def mvd_constant(sigma):
    """c = 1 / (sqrt(2 pi) sigma), the MVD triple's constant for the Gaussian mean."""
    return 1.0 / (math.sqrt(2.0 * math.pi) * sigma)


def normal_noise(key, shape=()):
    """eps ~ N(0, I) of `shape`: a = mu + sigma eps is a draw from the policy."""
    return jax.random.normal(key, shape)


def weibull_noise(key, coupled: bool = True, shape=()):
    """(W, W'), each of `shape`, W ~ Weibull(shape 2, scale sqrt(2)); W' = W (common random
    number) when coupled."""
    w = jax.random.weibull_min(key, scale=math.sqrt(2.0), concentration=2.0,
                               shape=((1,) if coupled else (2,)) + tuple(shape))
    return jnp.broadcast_to(w, (2,) + tuple(shape))


def maxwell_noise(key, coupled: bool = True, shape=()):
    """(M, N), each of `shape`: M double-sided Maxwell (density x^2 phi(x)), N ~ N(0, 1); N = U M
    with U ~ U(0, 1) when coupled (a product that is exactly standard normal), else independent."""
    k_m, k_n = jax.random.split(key)
    m = jax.random.double_sided_maxwell(k_m, 0.0, 1.0, tuple(shape))
    n = m * jax.random.uniform(k_n, tuple(shape)) if coupled else jax.random.normal(k_n,
                                                                                   tuple(shape))
    return jnp.stack([m, n])


def gaussian_action(mu, sigma, eps):
    """a = mu + sigma eps."""
    return mu + sigma * eps


def replace_coordinate(a, values):
    """The D actions "a with coordinate i replaced by values_i", i = 0..D-1, as (D, D)."""
    d = values.shape[-1]
    return jnp.where(jnp.eye(d, dtype=bool), values[None, :], jnp.asarray(a)[None, :])


def coordinate_branches(a, values):
    """For values (2,) + shape (two replacements per coordinate): [a with coordinate i replaced
    by values[0, i], for every i] then [... by values[1, i]]: (2,) for scalars (values itself),
    (2D, D) for vectors, whose other coordinates are the sampled action a's."""
    if jnp.ndim(values) == 1:
        return values
    return jnp.concatenate([replace_coordinate(a, values[0]), replace_coordinate(a, values[1])])


def mvd_actions(mu, sigma, w, a=None):
    """The mean MVD's 2D branch actions for w = (W, W') from `weibull_noise`: coordinate i
    replaced by mu_i + sigma_i W_i, then by mu_i - sigma_i W'_i (scalars: (a+, a-))."""
    return coordinate_branches(a, jnp.stack([mu + sigma * w[0], mu - sigma * w[1]]))


def std_mvd_actions(mu, sigma, mn, a=None):
    """The std MVD's 2D branch actions for mn = (M, N) from `maxwell_noise`: coordinate i
    replaced by mu_i + sigma_i M_i, then by mu_i + sigma_i N_i (scalars: (a_M, a_N))."""
    return coordinate_branches(a, mu + sigma * mn)


def _pair(q_branches, shape):
    """The 2D branch values as (2,) + shape: row 0 the first branch of each coordinate."""
    return jnp.reshape(q_branches, (2,) + tuple(shape))


def score_function(q, a, mu, sigma, baseline=0.0):
    """(Q(a) - b) (a - mu) / sigma^2: the SF estimate of Algorithm 1's actor update."""
    return (q - baseline) * (a - mu) / sigma**2


def measure_valued(q_plus, q_minus, sigma):
    """c (Q+ - Q-): the MVD estimate of Algorithm 2's actor update."""
    return mvd_constant(sigma) * (q_plus - q_minus)


def score_function_std(q, a, mu, sigma, baseline=0.0):
    """(Q(a) - b) ((a - mu)^2 - sigma^2) / sigma^3: the SF estimate of d/dsigma."""
    return (q - baseline) * ((a - mu) ** 2 - sigma**2) / sigma**3


def measure_valued_std(q_maxwell, q_normal, sigma):
    """(Q(a_M) - Q(a_N)) / sigma: the MVD estimate of d/dsigma."""
    return (q_maxwell - q_normal) / sigma


def pathwise_std(dq_da, a, mu, sigma):
    """dQ/da (a - mu) / sigma: the pathwise estimate of d/dsigma (a = mu + sigma eps)."""
    return dq_da * (a - mu) / sigma


# ----------------------------------------------------------------------------------------------
# One definition per estimator
# ----------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Part:
    """How an estimator estimates one gradient (the mean's or the std's).

    noise(key, shape): its own random numbers (None: it needs only the sampled action a).
    branches(mu, sigma, a, noise): its branch actions, (K,) + shape (None: no branches).
    signal(v, mu, sigma, a, noise): the estimate, of mu's shape, from `Values` v.
    """

    signal: Callable[..., Any]
    noise: Optional[Callable[..., Any]] = None
    branches: Optional[Callable[..., Any]] = None


class Values(tuple):
    """What a signal may read: q_a = Q(a), q_branches = Q at the branch actions (K,), dq_da =
    dQ/da at a (pathwise only), baseline (0 for an estimator that takes none)."""

    def __new__(cls, q_a=None, q_branches=None, dq_da=None, baseline=0.0):
        return super().__new__(cls, (q_a, q_branches, dq_da, baseline))

    q_a = property(lambda self: self[0])
    q_branches = property(lambda self: self[1])
    dq_da = property(lambda self: self[2])
    baseline = property(lambda self: self[3])


@dataclasses.dataclass(frozen=True)
class Estimator:
    """An estimator: its name, the mean's and the std's `Part`, and what else the trainer must
    know of it. uses_baseline: subtract the baseline b (sf). pathwise: its signals need dQ/da at
    a (a differentiable env). constant: the factor that `Config.mvd_constant=False` leaves out of
    the mean's signal (the authors' code omits MVD's c), or None."""

    name: str
    mean: Part
    std: Part
    uses_baseline: bool = False
    pathwise: bool = False
    constant: Optional[Callable[[Any], Any]] = None

    @property
    def has_branches(self) -> bool:
        """True when it values extra branch actions (MVD): `Config.mvd_branch_state` applies."""
        return self.mean.branches is not None

    @property
    def values_other_actions(self) -> bool:
        """True when it steps the env with actions other than the executed one (branches, or
        pathwise's differentiated step): `Config.mvd_branch_state` "next" applies."""
        return self.has_branches or self.pathwise

    def branch_actions(self, mu, sigma, a, noise, std_noise=None):
        """(mean branches, std branches): (K,) + shape each, or None."""
        mean = self.mean.branches(mu, sigma, a, noise) if self.mean.branches else None
        std = None
        if std_noise is not None and self.std.branches:
            std = self.std.branches(mu, sigma, a, std_noise)
        return mean, std

    def step_actions(self, mu, sigma, eps, noise, std_noise=None):
        """(a, actions, n_mean): the sampled action a = mu + sigma eps; the actions a step
        executes from the same state, [a, the mean's branches, the std's branches] stacked
        ((1 + K,) + shape; actions[0] is a); and how many of the branches are the mean's (the
        std's values follow them)."""
        a = gaussian_action(mu, sigma, eps)
        mean, std = self.branch_actions(mu, sigma, a, noise, std_noise)
        branches = [b for b in (mean, std) if b is not None]
        return a, jnp.concatenate([a[None], *branches]), 0 if mean is None else mean.shape[0]


REGISTRY: dict[str, Estimator] = {}


def register(estimator: Estimator) -> Estimator:
    REGISTRY[estimator.name] = estimator
    return estimator


def _sf(baseline: bool, name: str) -> Estimator:
    return Estimator(
        name,
        mean=Part(lambda v, mu, sigma, a, n: score_function(v.q_a, a, mu, sigma, v.baseline)),
        std=Part(lambda v, mu, sigma, a, n: score_function_std(v.q_a, a, mu, sigma, v.baseline)),
        uses_baseline=baseline)


def _mvd(coupled: bool, name: str) -> Estimator:
    def mean_signal(v, mu, sigma, a, n):
        q = _pair(v.q_branches, jnp.shape(mu))
        return measure_valued(q[0], q[1], sigma)

    def std_signal(v, mu, sigma, a, n):
        q = _pair(v.q_branches, jnp.shape(mu))
        return measure_valued_std(q[0], q[1], sigma)

    return Estimator(
        name,
        mean=Part(mean_signal, noise=lambda key, shape: weibull_noise(key, coupled, shape),
                  branches=lambda mu, sigma, a, w: mvd_actions(mu, sigma, w, a)),
        std=Part(std_signal, noise=lambda key, shape: maxwell_noise(key, coupled, shape),
                 branches=lambda mu, sigma, a, mn: std_mvd_actions(mu, sigma, mn, a)),
        constant=mvd_constant)


register(_sf(True, "sf"))
register(_sf(False, "sf-nobaseline"))
register(_mvd(True, "mvd"))
register(_mvd(False, "mvd-uncoupled"))
register(Estimator(
    "pathwise",
    mean=Part(lambda v, mu, sigma, a, n: v.dq_da),
    std=Part(lambda v, mu, sigma, a, n: pathwise_std(v.dq_da, a, mu, sigma)),
    pathwise=True))

ESTIMATORS = tuple(REGISTRY)
check_built_in("estimator", ESTIMATORS)
MVD_KINDS = tuple(k for k, e in REGISTRY.items() if e.has_branches)
SF_KINDS = tuple(k for k, e in REGISTRY.items() if not e.values_other_actions)


def names() -> tuple:
    """The estimators' names, in registration order (with any registered at run time)."""
    return tuple(REGISTRY)


def check_kind(kind: str) -> None:
    """A one-line ValueError unless `kind` is registered (`jaxmvd.fields.check_estimator`)."""
    check_estimator(kind)


def values_other_actions(kind) -> bool:
    """Whether estimator `kind` steps the env with other actions than the executed one (MVD's
    branches, pathwise's differentiated step; `Estimator.values_other_actions`), so
    `Config.mvd_branch_state` applies; False for an unknown name (`check_kind` names it)."""
    return kind in REGISTRY and REGISTRY[kind].values_other_actions


def get(kind: str) -> Estimator:
    """The registered estimator of that name (ValueError naming the allowed ones)."""
    check_kind(kind)
    return REGISTRY[kind]


# ----------------------------------------------------------------------------------------------
# gaussian_mean_grad / gaussian_std_grad
# ----------------------------------------------------------------------------------------------
def _estimate(part: Part, e: Estimator, f, mu, sigma, key, baseline):
    """One sample of `part`'s signal for f. The part's own noise is drawn from `key`; the sampled
    action a = mu + sigma eps takes eps from `key` where the part has no noise of its own (SF,
    pathwise), else from fold_in(key, 1) (the MVD's other coordinates; unused when D = 1)."""
    shape = jnp.broadcast_shapes(jnp.shape(mu), jnp.shape(sigma))
    noise = part.noise(key, shape) if part.noise else None
    eps = normal_noise(key if noise is None else jax.random.fold_in(key, 1), shape)
    a = gaussian_action(mu, sigma, eps)
    branches = part.branches(mu, sigma, a, noise) if part.branches else None
    values = Values(
        q_a=None if branches is not None or e.pathwise else f(a),
        q_branches=None if branches is None else jax.vmap(f)(branches),
        dq_da=jax.grad(f)(a) if e.pathwise else None,
        baseline=baseline if e.uses_baseline else 0.0)
    return part.signal(values, mu, sigma, a, noise)


def gaussian_mean_grad(kind: str, f, mu, sigma, key, baseline=0.0):
    """One unbiased sample of d/dmu E_{a ~ N(mu, diag sigma^2)}[f(a)], of mu's shape.

    mu, sigma: scalars (D = 1) or shape (D,); f: a jittable R^D -> R (scalar -> scalar for
    scalars). "mvd*" evaluate f at 2D branch actions. `baseline` is subtracted from f by "sf"
    only (any constant keeps it unbiased); "sf-nobaseline" ignores it, and the other kinds do not
    need one.
    """
    e = get(kind)
    return _estimate(e.mean, e, f, mu, sigma, key, baseline)


def gaussian_std_grad(kind: str, f, mu, sigma, key, baseline=0.0):
    """One unbiased sample of d/dsigma E_{a ~ N(mu, diag sigma^2)}[f(a)], of sigma's shape; the
    same kinds, shapes and baseline rule as `gaussian_mean_grad`.

    "sf*" and "pathwise" draw a = mu + sigma eps from `key` exactly as `gaussian_mean_grad`
    does (so both gradients of one key share the sampled action); "mvd*" draw (M, N) from it.
    """
    e = get(kind)
    return _estimate(e.std, e, f, mu, sigma, key, baseline)
