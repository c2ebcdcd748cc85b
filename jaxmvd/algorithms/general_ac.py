"""The general actor-critic step: any parametrisation of the policy's mean and of the critic
(`jaxmvd.parametrisations`), optax optimisers, any action dimension D.

The same online actor-critic as the paper's Algorithms 1 and 2 (`jaxmvd.algorithms.fast_ac.FastAC`, whose
factorised RBF path is the fast special case of this one), written for any `(init, apply)`:

    a_t = mu(s_t) + sigma eps; the estimator's branch actions from (mu, sigma, a_t, noise)
    Q(s_t, a) = r + gamma V(s') for a_t and every branch: one vmapped env.step from s_t
    critic: eta <- optimiser step of delta grad_eta V(s_t), delta = Q(s_t, a_t) - V(s_t)
    actor:  the estimator turns the Q values into action-space signals d/dmu (and d/dsigma);
            the parameter step is their vector-Jacobian product through mu(s; theta)
            (`jax.vjp`), then the optimiser
    learned sigma: log sigma (one per action dimension) steps with the actor's optimiser at
            sigma_lr along sigma * [d/dsigma signal], then sigma >= sigma_final

The optimisers are optax's transformations without their learning rate (`optax.identity` for
sgd, `scale_by_adam`, `scale_by_rms`), after `clip_by_global_norm(max_grad_norm)` where it is
set; the learning rate (a Config leaf, one per lane in a sweep) scales their output, so sgd is
exactly w <- w + lr * gradient. The random numbers are drawn per step as the fast path draws
them (fold_in(key, t), split into the action's and the estimator's keys).

It runs through the trainer's executor (`jaxmvd.trainer.execute`) like `FastAC`: the carry is
a `Carry`, the run's `shared.Params` (actor and critic parameters, their optimiser states, log
sigma (D,) and its optimiser state) and, under probe "mixed", the previous episode's last State.

Gradient truth (`has_exact_gradient`: the "linear" policy on an env with `exact_gradient`, the
LQRs): each epoch compares, with the true g* = (dJ/dK, dJ/db) at the epoch's starting theta and
sigma, (a) the training episode's sum over its steps of the actor's ascent direction (grad_cosine,
grad_rel_error) and (b) grad_variance_samples whole-episode sums of the same directions with
nothing updated, each from its own s_0 (probe_cosine and probe_rel_error of their mean,
grad_snr_norm = ||mean|| / sqrt(tr Cov) over them). Neither is an unbiased estimate of g*:
exact_return weights step t by gamma^t, the per-step direction does not (the usual actor-critic
practice); Q-hat = r + gamma V(s') uses the learned critic, which biases it; and (a)'s theta
moves during the episode. The cosine measures the direction, the relative error also the scale.
The probe's one-state draws (grad_variance) estimate dJ/dmu at one state only, i.e. one term of
the sum, so they are not compared with g*.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxmvd import diagnostics
from jaxmvd import estimators as est
from jaxmvd import parametrisations
from jaxmvd.algorithms import shared
from jaxmvd.algorithms.base import MemoryPart, Runner
from jaxmvd.algorithms.fast_ac import FastAC
from jaxmvd.algorithms.shared import Params
from jaxmvd.optim import ascend
from jaxmvd.result import within_bound
from jaxmvd.schedule import learns_sigma, sigma as scheduled_sigma
from jaxmvd.spec import episode_length, uses_fast_path

# The truth probe's keys are fold_in(probe key, TRUTH_STREAM) (the std probe uses fold_in(., n)).
TRUTH_STREAM = 2**31 - 1


class Carry(NamedTuple):
    """What an epoch carries: the run's parameters and, under probe "mixed", the previous
    episode's last State (else None)."""
    params: Params
    last: Any = None


class StepCarry(NamedTuple):
    """What a step carries: the step index t, the parameters, sigma, the State s_t, alive (1
    until the episode ends), the return so far and the sum of the actor's ascent directions
    (None where nothing sums them)."""
    t: Any
    params: Params
    sigma: Any
    state: Any
    alive: Any
    ret: Any
    g_sum: Any


class GeneralAC(Runner):
    """The paper's actor-critic for any parametrisation, optimiser and action dimension."""

    @classmethod
    def validate(cls, cfg) -> None:
        if cfg.q_source != "critic" or cfg.critic_time:
            raise ValueError(f"q_source={cfg.q_source!r} / critic_time={cfg.critic_time!r} are "
                             "not implemented for algorithm='ac' yet; use q_source='critic'")

    @classmethod
    def variant(cls, cfg, env) -> type:
        """`FastAC` where cfg on env takes the fast path (`jaxmvd.spec.uses_fast_path`)."""
        return FastAC if uses_fast_path(cfg, env) else cls

    def __init__(self, cfg, env, spec):
        super().__init__(cfg, env, spec)
        self.obs_dim, self.action_dim = shared.dims(env)
        self.truth = shared.has_exact_gradient(cfg, env, self.length)

    @classmethod
    def memory_per_run(cls, cfg, env) -> list:
        """The weights, the probe's grad_variance_samples draws (D + 2 obs + 2 floats each) and,
        where the gradient truth runs, the truth probe's episodes (each its own State and
        summed direction, 2 P + 2 obs + 4 floats; P the policy's parameters)."""
        obs, d = shared.dims(env)
        g = cfg.grad_variance_samples
        parts = super().memory_per_run(cfg, env) + [
            MemoryPart(f"the probe's grad_variance_samples={g} draws", 4 * g * (d + 2 * obs + 2),
                       ("grad_variance_samples",))]
        if shared.has_exact_gradient(cfg, env, episode_length(env, cfg)):
            name, n = (("truth_samples", cfg.truth_samples) if cfg.truth_samples is not None
                       else ("grad_variance_samples", g))
            p = parametrisations.num_params(cfg.policy, cfg, obs, d)
            parts.append(MemoryPart(f"the truth probe's {name}={n} episodes",
                                    4 * n * (2 * p + 2 * obs + 4), (name,)))
        return parts

    def feature_count(self, cfg):
        return shared.feature_count(self, cfg)

    def weights(self, cfg, params):
        return shared.flat_weights(params)

    def final_weights(self, carry: Carry):
        return carry.params.theta, carry.params.eta

    def initial_carry(self, cfg, log_sigma, run_keys) -> Carry:
        params = shared.initial_params(self, cfg, log_sigma, run_keys)
        if cfg.probe == "mixed":
            return Carry(params, jax.vmap(self.env.reset)(run_keys))
        return Carry(params)

    def step(self, cfg, nets, txs, carry: StepCarry, key, frozen=False) -> StepCarry:
        """One time step (see the module's docstring); frozen: update nothing (the probe's
        whole-episode estimates)."""
        actor, critic = nets
        a_tx, c_tx = txs
        t, (theta, eta, a_st, c_st, log_sigma, s_st), sigma, state, alive, ret, g_sum = carry
        e, learn = est.get(cfg.estimator), learns_sigma(cfg)
        k_act, k_mvd = jax.random.split(jax.random.fold_in(key, t))
        shape = (self.action_dim,)
        eps = est.normal_noise(k_act, shape)
        noise = e.mean.noise(k_mvd, shape) if e.mean.noise else None
        std_noise = None
        if learn and e.std.noise:
            std_noise = e.std.noise(jax.random.fold_in(jax.random.fold_in(key, t), 2), shape)

        mu, mu_vjp = jax.vjp(lambda p: actor.apply(p, state.obs), theta)  # mu(s_t), (D,)
        v, v_vjp = jax.vjp(lambda p: critic.apply(p, state.obs)[0], eta)   # V(s_t)
        # Sample a_t from pi and the estimator's branch actions; execute them all from s_t.
        a, actions, n_mean = e.step_actions(mu, sigma, eps, noise, std_noise)
        branches = actions.shape[0] > 1                     # static
        nxt = jax.vmap(self.env.step, in_axes=(None, 0))(state, actions)
        keep = self.continuation(cfg, nxt.done, t)
        v_next = jax.vmap(shared.value_fn(critic, eta))(nxt.obs)
        q = nxt.reward + cfg.gamma * keep * v_next          # Q(s_t, a) = r + gamma V(s')
        delta = q[0] - v                                    # TD error

        # Critic: eta <- eta + lr delta grad_eta V(s_t) (through the optimiser).
        new_eta, c_st = (eta, c_st) if frozen else ascend(c_tx, cfg.critic_lr, eta, c_st,
                                                          v_vjp(delta)[0])
        # Branch values (and pathwise's Q-hat) with the updated critic under critic_first.
        value = shared.value_fn(critic, new_eta if cfg.critic_first else eta)
        q_branch = q[1:]
        if cfg.critic_first and branches:
            q_branch = nxt.reward[1:] + cfg.gamma * keep[1:] * jax.vmap(value)(nxt.obs[1:])
        dq_da = jax.grad(shared.q_fn(self, cfg, value, state, t))(a) if e.pathwise else None
        baseline = v if e.uses_baseline else 0.0
        # Actor: the estimator's d/dmu signal, pulled back through mu(s; theta) by jax.vjp.
        signal = e.mean.signal(est.Values(q[0], q_branch[:n_mean], dq_da, baseline),
                               mu, sigma, a, noise) * shared.actor_scale(cfg, sigma)
        direction = mu_vjp(signal)[0]                       # the ascent direction at theta
        if g_sum is not None:
            g_sum = jax.tree.map(jnp.add, g_sum, direction)
        new_theta, a_st = (theta, a_st) if frozen else ascend(a_tx, cfg.actor_lr, theta, a_st,
                                                              direction)
        if learn and not frozen:  # log sigma along sigma * d/dsigma, floored at log sigma_final
            signal_sigma = e.std.signal(est.Values(q[0], q_branch[n_mean:], dq_da, baseline),
                                        mu, sigma, a, std_noise)
            log_sigma, s_st = ascend(a_tx, cfg.sigma_lr, log_sigma, s_st, sigma * signal_sigma)
            log_sigma = jnp.maximum(log_sigma, jnp.log(cfg.sigma_final))
            sigma = jnp.exp(log_sigma)
        nxt = jax.tree.map(lambda x: x[0], nxt)
        return StepCarry(t + 1, Params(new_theta, new_eta, a_st, c_st, log_sigma, s_st), sigma,
                         nxt, 1.0 - nxt.done, ret + nxt.reward, g_sum)

    def episode(self, cfg, nets, txs, params: Params, state, sigma, key,
                frozen=False) -> StepCarry:
        """for t in episode length (a while_loop that stops at termination). Returns the last
        step's carry: the params and states, sigma, the last State, the return and (where the
        gradient truth is measured) the sum of the actor's ascent directions over the steps."""
        zero = jnp.zeros((), jnp.float32)
        g_sum = jax.tree.map(jnp.zeros_like, params.theta) if self.truth else None
        init = StepCarry(0, params, sigma, state, zero + 1.0, zero, g_sum)
        return jax.lax.while_loop(lambda c: (c.t < self.length) & (c.alive > 0),
                                  lambda c: self.step(cfg, nets, txs, c, key, frozen), init)

    def truth_probe(self, cfg, nets, txs, params: Params, sigma, key):
        """The true (dJ/dK, dJ/db) at the epoch's starting theta and sigma
        (`env.exact_gradient`, as the linear policy's {w = K', b}) and grad_variance_samples
        whole-episode estimates of it with nothing updated: each from its own s_0 ~ reset, the
        sum over the episode's steps of the actor's ascent direction (the signal with the
        update's scale, pulled back through mu(s) = K s + b), at the starting theta, critic
        and sigma."""
        truth = shared.true_gradient(self, cfg, params.theta, sigma)

        def one(k):
            k_reset, k_steps = jax.random.split(k)
            return self.episode(cfg, nets, txs, params, self.env.reset(k_reset), sigma, k_steps,
                                frozen=True).g_sum
        draws = jax.vmap(one)(jax.random.split(key, cfg.grad_variance_samples))
        mean = jax.tree.map(lambda x: jnp.mean(x, axis=0), draws)
        return truth, dict(probe_cosine=diagnostics.cosine_similarity(mean, truth),
                           probe_rel_error=diagnostics.relative_error(mean, truth),
                           grad_snr_norm=diagnostics.snr_norm(draws))

    def epoch(self, cfg, run_key, carry: Carry, i):
        """for i in epochs: initialise s_0; probe; run the episode; evaluate the policy."""
        start = carry.params
        theta, eta, log_sigma = start.theta, start.eta, start.log_sigma
        nets = shared.nets(self, cfg)
        txs = shared.optimisers(cfg)
        learn = learns_sigma(cfg)
        sigma = jnp.exp(log_sigma) if learn else jnp.broadcast_to(
            jnp.asarray(scheduled_sigma(cfg, i), jnp.float32), log_sigma.shape)
        k_reset, k_probe, k_steps, k_eval = jax.random.split(jax.random.fold_in(run_key, i), 4)
        state = self.env.reset(k_reset)
        origin = None
        if cfg.probe == "mixed":
            origin = jax.tree.map(lambda s0, s: jnp.where(i == 0, s0, s), state, carry.last)
        var, sigma_var, extra = shared.probe(self, cfg, nets, theta, eta, state, sigma, k_probe,
                                             origin)
        if self.truth:  # keys from a stream the variance probe's draws do not use
            truth, truth_out = self.truth_probe(cfg, nets, txs, start, sigma,
                                                jax.random.fold_in(k_probe, TRUTH_STREAM))
        end = self.episode(cfg, nets, txs, start, state, sigma, k_steps)
        params, ret, g_sum = end.params, end.ret, end.g_sum
        theta, eta = params.theta, params.eta
        eval_ret = shared.evaluate(self, nets[0], theta, k_eval)
        out = dict(returns=ret, eval_returns=eval_ret, grad_variance=jnp.sum(var),
                   grad_variance_per_action=var, finite=within_bound(ret, theta, eta),
                   sigma=shared.shape_action(self, sigma), **extra)
        if self.truth:  # the training episode's summed direction against the truth
            out.update(truth_out, grad_cosine=diagnostics.cosine_similarity(g_sum, truth),
                       grad_rel_error=diagnostics.relative_error(g_sum, truth))
        if learn:
            log_sigma = params.log_sigma
            out.update(finite=out["finite"] & within_bound(log_sigma),
                       sigma_grad_variance=jnp.sum(sigma_var))
        params = params._replace(log_sigma=log_sigma)
        return Carry(params, end.state if cfg.probe == "mixed" else None), out


__all__ = ["GeneralAC", "Carry", "TRUTH_STREAM"]
