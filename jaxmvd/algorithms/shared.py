"""What the algorithms on parametrised nets share (`general_ac.GeneralAC`, `a2c.A2C`): their
base class (`ParamsRunner`: the weights they report), the nets, their parameters and optimiser
states, Q-hat, the gradient-variance probe, the evaluation episode and the exact gradient of the
gradient-truth diagnostics.

The functions take the runner `run` (a `jaxmvd.algorithms.Runner` with `obs_dim` and
`action_dim` set, see `dims`) for its env, its episode length and its `continuation`.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.flatten_util  # noqa: F401  (jax.flatten_util.ravel_pytree)
import jax.numpy as jnp
import numpy as np

from jaxmvd import diagnostics
from jaxmvd import estimators as est
from jaxmvd import optim, parametrisations
from jaxmvd.algorithms.base import Runner
from jaxmvd.schedule import learns_sigma
from jaxmvd.spec import bare_env

# The parameters' initial key is fold_in(run key, INIT_STREAM), a stream no epoch uses.
INIT_STREAM = 2**32 - 1
# A variance-probe draw's Q function takes its own random numbers from fold_in(key, Q_DRAW_STREAM).
Q_DRAW_STREAM = 2**31 - 2


class Params(NamedTuple):
    """One run's learned parameters and their optimiser states: the actor's theta, the critic's
    eta, log sigma (D,) (the learned parameter; unused when sigma follows a schedule)."""
    theta: Any
    eta: Any
    actor_state: Any
    critic_state: Any
    log_sigma: Any
    sigma_state: Any


class ParamsRunner(Runner):
    """A runner on parametrised nets whose carry holds its `Params` as `carry.params`
    (`GeneralAC`, `A2C`): the weights it reports and its feature count, written once."""

    def feature_count(self, cfg):
        return feature_count(self, cfg)

    def weights(self, cfg, params):
        return flat_weights(params)

    def final_weights(self, carry):
        return carry.params.theta, carry.params.eta


def dims(env) -> tuple:
    """(observation size, action size) of env."""
    return int(env.observation_size), int(env.action_size)


def has_exact_gradient(cfg, env, length) -> bool:
    """Whether the gradient-truth diagnostics run (decided at set-up): the "linear" policy
    mu(s) = K s + b on an env with `exact_gradient(K, b, sigma, gamma)` (envs.lqr.LQR), trained
    over the env's whole horizon (episode_length = its max_episode_steps)."""
    base = bare_env(env)
    return (cfg.policy == "linear" and callable(getattr(base, "exact_gradient", None))
            and length == getattr(base, "max_episode_steps", None))


def nets(run, cfg) -> tuple:
    """(actor, critic): the policy's mean (D outputs) and the critic (1 output; its input is
    the observation, with the time left appended under critic_time: `critic_input`)."""
    make = parametrisations.make
    return (make(cfg.policy, cfg, run.obs_dim, run.action_dim, run.low, run.high),
            make(cfg.critic, cfg, run.obs_dim + int(cfg.critic_time), 1, run.low, run.high))


def critic_input(cfg, obs, t, length):
    """The critic's input at step t (t steps taken of `length`): the observation, with
    (length - t) / length appended under critic_time (1 at the start, 0 at the time limit)."""
    if not cfg.critic_time:
        return obs
    left = (length - jnp.asarray(t, jnp.float32)) / length
    return jnp.concatenate([obs, jnp.reshape(left, (1,)).astype(obs.dtype)])


def timed_value_fn(run, cfg, critic, eta):
    """(obs, t) -> V(s) at step t (`critic_input`; t is ignored without critic_time)."""
    return lambda obs, t: critic.apply(eta, critic_input(cfg, obs, t, run.length))[0]


def optimisers(cfg) -> tuple:
    """(actor's, critic's) optax transformations without their learning rate."""
    return (optim.transform(cfg.actor_optimizer, cfg.max_grad_norm),
            optim.transform(cfg.critic_optimizer, cfg.max_grad_norm))


def feature_count(run, cfg) -> int:
    """The policy's parameters per run (the Result's env_info num_features)."""
    return nets(run, cfg)[0].num_params


def flat_weights(params) -> np.ndarray:
    """(N, P) NumPy: each lane's parameters flattened."""
    flat = jax.vmap(lambda p: jax.flatten_util.ravel_pytree(p)[0])(params)
    return np.asarray(flat)


def initial_params(run, cfg, log_sigma, run_keys) -> Params:
    """Every lane's parameters from fold_in(run key, INIT_STREAM), their optimiser states, and
    log sigma (N,) broadcast to (N, D)."""
    actor, critic = nets(run, cfg)
    a_tx, c_tx = optimisers(cfg)
    keys = jax.vmap(lambda k: jax.random.split(jax.random.fold_in(k, INIT_STREAM)))(run_keys)
    theta = jax.vmap(actor.init)(keys[:, 0])
    eta = jax.vmap(critic.init)(keys[:, 1])
    log_sigma = jnp.broadcast_to(jnp.asarray(log_sigma)[:, None],
                                 (len(run_keys), run.action_dim))
    return Params(theta, eta, jax.vmap(a_tx.init)(theta), jax.vmap(c_tx.init)(eta), log_sigma,
                  jax.vmap(a_tx.init)(log_sigma))


def shape_action(run, x):
    """(D,) -> the Result's shape: a scalar when D = 1 (as the fast path's), else (D,)."""
    return x[0] if run.action_dim == 1 else x


def actor_scale(cfg, sigma):
    """1, or 1/c for MVD when mvd_constant=False (the authors' code omits c)."""
    constant = est.get(cfg.estimator).constant
    if constant is not None and not cfg.mvd_constant:
        return 1.0 / constant(sigma)
    return 1.0


def value_fn(critic, eta):
    return lambda obs: critic.apply(eta, obs)[0]


def q_fn(run, cfg, value, state, t):
    """a -> Q(s, a) = r + gamma V(s'): one env step from `state` plus bootstrap."""
    def q(a):
        nxt = run.env.step(state, jnp.reshape(a, (run.action_dim,)))
        return nxt.reward + cfg.gamma * run.continuation(cfg, nxt.done, t) * value(nxt.obs)
    return q


# The Result arrays of the variance probe: absent (None in the Result) where it is off.
VARIANCE_OUTPUTS = ("grad_variance", "grad_variance_per_action", "unbiased_grad_variance",
                    "grad_snr", "sigma_grad_variance")


def probes_variance(cfg) -> bool:
    """Whether the per-epoch variance probe runs: grad_variance_samples >= 2 (0 turns it off,
    e.g. for throughput runs; the truth probe, truth_samples, is another)."""
    return cfg.grad_variance_samples > 0


def probe(run, cfg, nets, theta, eta, state, sigma, key, origin=None, v=None, q_draw=None):
    """Per action coordinate, the variance (ddof=1) of grad_variance_samples estimates of
    dJ/dmu at `state` (and of dJ/dsigma when sigma is learned), nothing updated.

    v: the baseline (default the critic's V(s) of the observation); q_draw: key -> the
    function a -> Q(s, a) of one draw (default the critic's one-step Q-hat, the same for every
    draw; a rollout's Q takes its continuation's random numbers from the key)."""
    actor, critic = nets
    mu = actor.apply(theta, state.obs)
    v = critic.apply(eta, state.obs)[0] if v is None else v
    if q_draw is None:
        q = q_fn(run, cfg, value_fn(critic, eta), state if origin is None else origin, 0)
        q_draw = lambda k: q  # noqa: E731
    n = cfg.grad_variance_samples
    keys = jax.random.split(key, n)
    draws = jax.vmap(lambda k: est.gaussian_mean_grad(
        cfg.estimator, q_draw(jax.random.fold_in(k, Q_DRAW_STREAM)), mu, sigma, k,
        baseline=v))(keys)  # (n, D), unbiased
    mean_var = jnp.var(draws * actor_scale(cfg, sigma), axis=0, ddof=1)
    # as the fast path's: the unbiased estimates' variance (summed over the coordinates)
    # and their SNR, ||mean|| / sqrt(tr Cov) (= |mean| / std for one action)
    extra = dict(unbiased_grad_variance=jnp.sum(jnp.var(draws, axis=0, ddof=1)),
                 grad_snr=diagnostics.snr_norm(draws))
    if not learns_sigma(cfg):
        return mean_var, None, extra
    keys = jax.random.split(jax.random.fold_in(key, n), n)
    draws = jax.vmap(lambda k: est.gaussian_std_grad(
        cfg.estimator, q_draw(jax.random.fold_in(k, Q_DRAW_STREAM)), mu, sigma, k,
        baseline=v))(keys)
    return mean_var, jnp.var(draws, axis=0, ddof=1), extra


def linear_gain(theta):
    """(K, b) of the linear policy theta = {w = K', b}."""
    return theta["w"].T, theta["b"]


def true_gradient(run, cfg, theta, sigma):
    """The exact (dJ/dK, dJ/db) of the linear policy theta = {w = K', b} at sigma
    (`env.exact_gradient`), in theta's layout."""
    base = run.base
    dK, db, _ = base.exact_gradient(theta["w"].T, theta["b"], sigma, cfg.gamma)
    return dict(w=dK.T, b=db)


def true_returns(run, cfg, theta, sigma) -> dict:
    """{true_return: exact J of the linear policy theta at sigma = 0, true_return_sigma: at
    sigma} (`env.exact_return`), or {} on an env without it."""
    base = run.base
    if not callable(getattr(base, "exact_return", None)):
        return {}
    K, b = linear_gain(theta)
    return dict(true_return=base.exact_return(K, b, jnp.zeros_like(sigma), cfg.gamma),
                true_return_sigma=base.exact_return(K, b, sigma, cfg.gamma))


def evaluate(run, mean, theta, key):
    """One episode with the mean action mu(s) = mean(theta, s) ("Evaluate policy"): its return
    and steps (every algorithm's; `mean` is the actor's apply, or the fast path's RBF dot)."""
    def body(c):
        t, state, alive, ret = c
        nxt = run.env.step(state, mean(theta, state.obs))
        return t + 1, nxt, alive * (1.0 - nxt.done), ret + alive * nxt.reward
    zero = jnp.zeros((), jnp.float32)
    steps, _, _, ret = jax.lax.while_loop(lambda c: (c[0] < run.length) & (c[2] > 0), body,
                                          (0, run.env.reset(key), zero + 1.0, zero))
    return ret, jnp.asarray(steps, jnp.int32)


__all__ = ["Params", "ParamsRunner", "INIT_STREAM", "Q_DRAW_STREAM", "dims", "critic_input", "timed_value_fn",
           "has_exact_gradient", "true_returns", "nets", "optimisers",
           "feature_count", "flat_weights", "initial_params", "shape_action", "actor_scale",
           "value_fn", "q_fn", "VARIANCE_OUTPUTS", "probes_variance", "probe", "linear_gain", "true_gradient", "evaluate"]
