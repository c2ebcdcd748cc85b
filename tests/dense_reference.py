"""A plain, dense JAX implementation of Algorithms 1 and 2, the oracle for the fast trainer.

Nothing here is shared with the trainer's arithmetic: features are the direct Appendix-A formula
(`RBF.dense`, itself tested against NumPy), every update materialises the n^d-vector gradient and
goes through optax (`clip_by_global_norm` + `sgd`), every value is a full dot product, and the
estimators are written out. Only the random numbers are drawn the same way as the trainer's (the
documented key derivation), so that the two can be compared run for run.

A learned sigma (sigma_schedule="learn") is a log-sigma parameter stepped through optax like the
weights, with the std estimators written out, then floored at log(sigma_final); a switch of
estimator is two scans over the epochs, one per estimator.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax

# XLA's default optimisation level on CPU (the suite's XLA_FLAGS lower it: tests/conftest.py)
OPTIMIZED = {"xla_backend_optimization_level": 3}

from jaxmvd.features import RBF
from jaxmvd.trainer import run_keys


def train_dense(cfg, key, env):
    """returns (returns, eval_returns, theta, eta, sigma): arrays over the flattened runs; sigma
    is the policy's std at the start of each epoch."""
    base = env.unwrapped if hasattr(env, "unwrapped") else env
    low, high = np.asarray(base.observation_low), np.asarray(base.observation_high)
    T = cfg.episode_length or base.max_episode_steps
    rbf = RBF(low, high, cfg.rbf_per_dim, cfg.rbf_width)
    F = rbf.num_features
    parts = [] if cfg.max_grad_norm is None else [optax.clip_by_global_norm(cfg.max_grad_norm)]

    def ascend(w, grad, lr):
        opt = optax.chain(*parts, optax.sgd(lr))
        upd, _ = opt.update(-grad, opt.init(w), w)
        return optax.apply_updates(w, upd)

    def sigma_at(i):
        frac = i / max(cfg.epochs - 1, 1)
        if cfg.sigma_schedule == "std":
            return cfg.sigma_init + (cfg.sigma_final - cfg.sigma_init) * frac
        return jnp.sqrt(cfg.sigma_init**2 + (cfg.sigma_final**2 - cfg.sigma_init**2) * frac)

    def keep(done, t):
        k = 1.0 - done
        return k if cfg.bootstrap_on_truncation else k * (t < T - 1)

    learn = cfg.sigma_schedule == "learn"

    def epoch(kind, carry, i):
        theta, eta, log_sigma, run_key = carry
        sigma0 = jnp.exp(log_sigma) if learn else sigma_at(i)
        k_reset, _, k_steps, k_eval = jax.random.split(jax.random.fold_in(run_key, i), 4)

        def step(c, t):
            theta, eta, log_sigma, state, alive, ret = c
            sigma = jnp.exp(log_sigma) if learn else sigma0
            k_act, k_mvd = jax.random.split(jax.random.fold_in(k_steps, t))
            phi = rbf.dense(state.obs)
            mu, v = theta @ phi, eta @ phi
            a = mu + sigma * jax.random.normal(k_act, ())
            nxt = env.step(state, jnp.reshape(a, (1,)))
            q = nxt.reward + cfg.gamma * keep(nxt.done, t) * (eta @ rbf.dense(nxt.obs))
            delta = q - v
            eta_new = ascend(eta, alive * delta * phi, cfg.critic_lr)
            critic = eta_new if cfg.critic_first else eta

            # Branches from s_t (Algorithm 2), or from s_{t+1} with a continuation that only a
            # true termination of the branch step ends (mvd_branch_state "next", the authors' code).
            from_next = cfg.mvd_branch_state == "next"

            def q_of(x):
                s = env.step(nxt if from_next else state, jnp.reshape(x, (1,)))
                cont = (1.0 - s.done) if from_next else keep(s.done, t)
                return s.reward + cfg.gamma * cont * (critic @ rbf.dense(s.obs))

            if kind == "sf":
                signal = delta * (a - mu) / sigma**2
            elif kind == "sf-nobaseline":
                signal = q * (a - mu) / sigma**2
            elif kind in ("mvd", "mvd-uncoupled"):
                coupled = kind == "mvd"
                w = jax.random.weibull_min(k_mvd, scale=math.sqrt(2.0), concentration=2.0,
                                           shape=(1,) if coupled else (2,))
                w = jnp.broadcast_to(w, (2,))
                diff = q_of(mu + sigma * w[0]) - q_of(mu - sigma * w[1])
                c = 1.0 / (math.sqrt(2 * math.pi) * sigma)
                signal = diff * (c if cfg.mvd_constant else 1.0)
            else:
                signal = jax.grad(q_of)(a)
            theta_new = ascend(theta, alive * signal * phi, cfg.actor_lr)

            if learn:  # d/dsigma E[Q(a)], the same Q-hat; the step is on log sigma
                if kind in ("sf", "sf-nobaseline"):
                    b_q = delta if kind == "sf" else q   # Q - V(s), or Q
                    s_signal = b_q * ((a - mu) ** 2 - sigma**2) / sigma**3
                elif kind in ("mvd", "mvd-uncoupled"):
                    k_m, k_n = jax.random.split(jax.random.fold_in(jax.random.fold_in(k_steps, t), 2))
                    m = jax.random.double_sided_maxwell(k_m, 0.0, 1.0, ())
                    n = m * jax.random.uniform(k_n, ()) if kind == "mvd" else jax.random.normal(k_n, ())
                    s_signal = (q_of(mu + sigma * m) - q_of(mu + sigma * n)) / sigma
                else:
                    s_signal = jax.grad(q_of)(a) * (a - mu) / sigma
                log_sigma = ascend(log_sigma, alive * sigma * s_signal, cfg.sigma_lr)
                log_sigma = jnp.maximum(log_sigma, jnp.log(cfg.sigma_final))
            return (theta_new, eta_new, log_sigma, nxt, alive * (1.0 - nxt.done),
                    ret + alive * nxt.reward), None

        zero = jnp.zeros((), jnp.float32)
        (theta, eta, log_sigma, _, _, ret), _ = jax.lax.scan(
            step, (theta, eta, log_sigma, env.reset(k_reset), zero + 1.0, zero), jnp.arange(T))

        def eval_step(c, _):
            state, alive, total = c
            nxt = env.step(state, jnp.reshape(theta @ rbf.dense(state.obs), (1,)))
            return (nxt, alive * (1.0 - nxt.done), total + alive * nxt.reward), None

        (_, _, eval_ret), _ = jax.lax.scan(eval_step, (env.reset(k_eval), zero + 1.0, zero),
                                           None, length=T)
        return (theta, eta, log_sigma, run_key), (ret, eval_ret, sigma0)

    switch = cfg.switch_epoch if cfg.switch_estimator is not None else cfg.epochs
    phases = [(cfg.estimator, jnp.arange(switch))]
    if cfg.switch_estimator is not None:
        phases.append((cfg.switch_estimator, jnp.arange(switch, cfg.epochs)))

    def one(run_key):
        zeros = jnp.zeros((F,), jnp.float32)
        carry, outs = (zeros, zeros, jnp.log(jnp.float32(cfg.sigma_init)), run_key), []
        for kind, epochs in phases:
            carry, out = jax.lax.scan(lambda c, i, kind=kind: epoch(kind, c, i), carry, epochs)
            outs.append(out)
        ret, eval_ret, sigma = (jnp.concatenate(x) for x in zip(*outs))
        return ret, eval_ret, carry[0], carry[1], sigma

    keys = run_keys(key, cfg.num_seeds, cfg.num_repeats)
    # compiled as XLA's default does (tests/conftest.py lowers it for the suite): it runs long
    return [np.asarray(x) for x in jax.jit(jax.vmap(one), compiler_options=OPTIMIZED)(keys)]
