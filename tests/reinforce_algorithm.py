"""A small algorithm defined outside jaxmvd/, to show (and test) that adding one is one module
and one registration: REINFORCE with a running-mean baseline and the estimator slot.

Per epoch: one episode of a Gaussian policy a = mu(s; theta) + sigma eps (mu any registered
parametrisation, `Config.policy`), then for every step t the estimator's d/dmu signal with
Q(s_t, a_t) taken as the return-to-go G_t (the score-function estimators only: they value the
executed action alone), pulled back through mu by `jax.vjp` and summed, and one SGD step up the
sum at actor_lr. The baseline b (sf: subtracted) moves to the episode's return at critic_lr.
`register()` makes it `Config(algorithm="reinforce")`.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.flatten_util  # noqa: F401  (jax.flatten_util.ravel_pytree)
import jax.numpy as jnp
import numpy as np

from jaxmvd import estimators as est
from jaxmvd import parametrisations
from jaxmvd.algorithms import Runner, register as register_runner
from jaxmvd.result import within_bound
from jaxmvd.schedule import sigma as scheduled_sigma

NAME = "reinforce"
# The episode's first state is reset from fold_in(episode key, RESET_STREAM).
RESET_STREAM = 2**31 - 1


class Carry(NamedTuple):
    theta: Any       # the policy's parameters
    baseline: Any    # (1,): the running mean of the episode's return


class Reinforce(Runner):
    """REINFORCE on any env with a vector observation."""

    @classmethod
    def validate(cls, cfg) -> None:
        if est.values_other_actions(cfg.estimator):
            raise ValueError(f"estimator={cfg.estimator!r} values other actions than the "
                             "executed one; algorithm='reinforce' takes 'sf' or 'sf-nobaseline'")
        if cfg.sigma_schedule == "learn":
            raise ValueError("sigma_schedule='learn' is not supported by algorithm='reinforce'")

    def __init__(self, cfg, env, spec):
        super().__init__(cfg, env, spec)
        self.obs_dim, self.action_dim = int(env.observation_size), int(env.action_size)

    def actor(self, cfg):
        return parametrisations.make(cfg.policy, cfg, self.obs_dim, self.action_dim, self.low,
                                     self.high)

    def feature_count(self, cfg):
        return self.actor(cfg).num_params

    def weights(self, cfg, params):
        return np.asarray(jax.vmap(lambda p: jax.flatten_util.ravel_pytree(p)[0])(params))

    def final_weights(self, carry):
        return carry.theta, carry.baseline

    def initial_carry(self, cfg, log_sigma, run_keys):
        theta = jax.vmap(self.actor(cfg).init)(run_keys)
        return Carry(theta, jnp.zeros((len(run_keys), 1), jnp.float32))

    def episode(self, cfg, actor, theta, sigma, key, sample=True):
        """The episode's (obs, a, eps, reward, alive) per step, a fixed-length scan whose steps
        after the end are masked."""
        def step(c, t):
            state, alive = c
            mu = actor.apply(theta, state.obs)
            eps = est.normal_noise(jax.random.fold_in(key, t), mu.shape) if sample \
                else jnp.zeros_like(mu)
            a = est.gaussian_action(mu, sigma, eps)
            nxt = self.env.step(state, a)
            return (nxt, alive * (1.0 - nxt.done)), (state.obs, a, alive * nxt.reward, alive)
        state = self.env.reset(jax.random.fold_in(key, RESET_STREAM))
        _, out = jax.lax.scan(step, (state, jnp.ones((), jnp.float32)),
                              jnp.arange(self.length))
        return out

    def epoch(self, cfg, run_key, carry, i):
        actor = self.actor(cfg)
        e = est.get(cfg.estimator)
        sigma = jnp.full((self.action_dim,), scheduled_sigma(cfg, i), jnp.float32)
        k_episode, k_probe, k_eval = jax.random.split(jax.random.fold_in(run_key, i), 3)
        obs, a, reward, alive = self.episode(cfg, actor, carry.theta, sigma, k_episode)

        def to_go(g, r):                        # G_t = r_t + gamma G_{t+1}
            g = r + cfg.gamma * g
            return g, g
        _, g = jax.lax.scan(to_go, jnp.zeros(()), reward, reverse=True)
        baseline = carry.baseline[0] if e.uses_baseline else 0.0

        def direction(o, aa, gt, live):
            mu, mu_vjp = jax.vjp(lambda p: actor.apply(p, o), carry.theta)
            signal = e.mean.signal(est.Values(gt, None, None, baseline), mu, sigma, aa, None)
            return mu_vjp(live * signal)[0]
        total = jax.tree.map(lambda x: jnp.sum(x, axis=0), jax.vmap(direction)(obs, a, g, alive))
        theta = jax.tree.map(lambda p, d: p + cfg.actor_lr * d, carry.theta, total)
        ret = jnp.sum(reward)
        new_baseline = carry.baseline + cfg.critic_lr * (ret - carry.baseline)

        # the probe: grad_variance_samples one-step estimates of dJ/dmu at the first state
        state = self.env.reset(jax.random.fold_in(k_episode, RESET_STREAM))
        mu = actor.apply(carry.theta, state.obs)
        q = lambda act: self.env.step(state, act).reward  # noqa: E731
        draws = jax.vmap(lambda k: est.gaussian_mean_grad(cfg.estimator, q, mu, sigma, k))(
            jax.random.split(k_probe, cfg.grad_variance_samples))
        eval_ret = jnp.sum(self.episode(cfg, actor, theta, sigma, k_eval, sample=False)[2])
        out = dict(returns=ret, eval_returns=eval_ret,
                   grad_variance=jnp.sum(jnp.var(draws, axis=0, ddof=1)),
                   sigma=sigma[0] if self.action_dim == 1 else sigma,
                   finite=within_bound(ret, theta, new_baseline))
        return Carry(theta, new_baseline), out


def register() -> None:
    """Make `Config(algorithm="reinforce")` run `Reinforce`."""
    register_runner(NAME, Reinforce)
