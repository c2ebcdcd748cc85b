"""The general actor-critic step: any parametrisation of the policy's mean and of the critic
(`jaxmvd.parametrisations`), optax optimisers, any action dimension D.

The same online actor-critic as the paper's Algorithms 1 and 2 (`jaxmvd.algorithms.ac._Run`, whose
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

It runs through the trainer's executor (`_execute`) like `_Run`: the carry is (actor params,
critic params, actor optimiser state, critic optimiser state, log sigma (D,), log sigma's
optimiser state) and, under probe "mixed", the previous episode's last State.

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

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxmvd import diagnostics
from jaxmvd import estimators as est
from jaxmvd import parametrisations
from jaxmvd.algorithms.ac import _Run
from jaxmvd.trainer import _learns_sigma, _sigma, within_bound

# The parameters' initial key is fold_in(run key, INIT_STREAM), a stream no epoch uses.
INIT_STREAM = 2**32 - 1
# The truth probe's keys are fold_in(probe key, TRUTH_STREAM) (the std probe uses fold_in(., n)).
TRUTH_STREAM = 2**31 - 1
# optimiser state floats per parameter (the memory check)
STATE_PER_PARAM = {"sgd": 0, "adam": 2, "rmsprop": 1}


def transform(name: str, max_grad_norm) -> optax.GradientTransformation:
    """The optimiser `name` without its learning rate, after clipping where max_grad_norm is set."""
    base = {"sgd": optax.identity, "adam": optax.scale_by_adam,
            "rmsprop": optax.scale_by_rms}[name]()
    if max_grad_norm is None:
        return base
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), base)


def ascend(tx, lr, params, state, ascent):
    """One optimiser step up `ascent` (optax minimises, so it sees -ascent): params - lr * u."""
    updates, state = tx.update(jax.tree.map(jnp.negative, ascent), state, params)
    return jax.tree.map(lambda p, u: p - lr * u, params, updates), state


def has_exact_gradient(cfg, env, length) -> bool:
    """Whether the gradient-truth diagnostics run (decided at set-up): the "linear" policy
    mu(s) = K s + b on an env with `exact_gradient(K, b, sigma, gamma)` (envs.lqr.LQR), trained
    over the env's whole horizon (episode_length = its max_episode_steps)."""
    base = getattr(env, "unwrapped", env)
    return (cfg.policy == "linear" and callable(getattr(base, "exact_gradient", None))
            and length == getattr(base, "max_episode_steps", None))


class GeneralRun(_Run):
    """The per-run computation of the general path; `_Run`'s interface to the executor."""

    def __init__(self, cfg, env, spec):
        self.env = env
        self.low, self.high, self.length = spec
        self.obs_dim = int(env.observation_size)
        self.action_dim = int(env.action_size)
        self.truth = has_exact_gradient(cfg, env, self.length)

    def nets(self, cfg):
        make = parametrisations.make
        return (make(cfg.policy, cfg, self.obs_dim, self.action_dim, self.low, self.high),
                make(cfg.critic, cfg, self.obs_dim, 1, self.low, self.high))

    def feature_count(self, cfg):
        """The policy's parameters per run (the Result's env_info num_features)."""
        return self.nets(cfg)[0].num_params

    def shape_action(self, x):
        """(D,) -> the Result's shape: a scalar when D = 1 (as the fast path's), else (D,)."""
        return x[0] if self.action_dim == 1 else x

    def weights(self, cfg, params):
        """(N, P) NumPy: each lane's parameters flattened."""
        flat = jax.vmap(lambda p: jax.flatten_util.ravel_pytree(p)[0])(params)
        return np.asarray(flat)

    def initial_carry(self, cfg, log_sigma, run_keys):
        actor, critic = self.nets(cfg)
        a_tx = transform(cfg.actor_optimizer, cfg.max_grad_norm)
        c_tx = transform(cfg.critic_optimizer, cfg.max_grad_norm)
        keys = jax.vmap(lambda k: jax.random.split(jax.random.fold_in(k, INIT_STREAM)))(run_keys)
        theta = jax.vmap(actor.init)(keys[:, 0])
        eta = jax.vmap(critic.init)(keys[:, 1])
        log_sigma = jnp.broadcast_to(jnp.asarray(log_sigma)[:, None],
                                     (len(run_keys), self.action_dim))
        carry = (theta, eta, jax.vmap(a_tx.init)(theta), jax.vmap(c_tx.init)(eta), log_sigma,
                 jax.vmap(a_tx.init)(log_sigma))
        if cfg.probe == "mixed":
            carry += (jax.vmap(self.env.reset)(run_keys),)
        return carry

    def value_fn(self, critic, eta):
        return lambda obs: critic.apply(eta, obs)[0]

    def q_fn(self, cfg, value, state, t):
        """a -> Q(s, a) = r + gamma V(s'): one env step from `state` plus bootstrap."""
        def q(a):
            nxt = self.env.step(state, jnp.reshape(a, (self.action_dim,)))
            return nxt.reward + cfg.gamma * self.continuation(cfg, nxt.done, t) * value(nxt.obs)
        return q

    def step(self, cfg, nets, txs, carry, key, frozen=False):
        """One time step (see the module's docstring). The carry's last element sums the
        actor's ascent directions (None where nothing sums them); frozen: update nothing (the
        probe's whole-episode estimates)."""
        actor, critic = nets
        a_tx, c_tx = txs
        t, theta, eta, a_st, c_st, log_sigma, s_st, sigma, state, alive, ret, g_sum = carry
        e, learn = est.get(cfg.estimator), _learns_sigma(cfg)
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
        v_next = jax.vmap(self.value_fn(critic, eta))(nxt.obs)
        q = nxt.reward + cfg.gamma * keep * v_next          # Q(s_t, a) = r + gamma V(s')
        delta = q[0] - v                                    # TD error

        # Critic: eta <- eta + lr delta grad_eta V(s_t) (through the optimiser).
        new_eta, c_st = (eta, c_st) if frozen else ascend(c_tx, cfg.critic_lr, eta, c_st,
                                                          v_vjp(delta)[0])
        # Branch values (and pathwise's Q-hat) with the updated critic under critic_first.
        value = self.value_fn(critic, new_eta if cfg.critic_first else eta)
        q_branch = q[1:]
        if cfg.critic_first and branches:
            q_branch = nxt.reward[1:] + cfg.gamma * keep[1:] * jax.vmap(value)(nxt.obs[1:])
        dq_da = jax.grad(self.q_fn(cfg, value, state, t))(a) if e.pathwise else None
        baseline = v if e.uses_baseline else 0.0
        # Actor: the estimator's d/dmu signal, pulled back through mu(s; theta) by jax.vjp.
        signal = e.mean.signal(est.Values(q[0], q_branch[:n_mean], dq_da, baseline),
                               mu, sigma, a, noise) * self.actor_scale(cfg, sigma)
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
        return (t + 1, new_theta, new_eta, a_st, c_st, log_sigma, s_st, sigma, nxt,
                1.0 - nxt.done, ret + nxt.reward, g_sum)

    def episode(self, cfg, nets, txs, carry, state, sigma, key, frozen=False):
        """for t in episode length (a while_loop that stops at termination). Returns the
        params and states, sigma, the last State, the return and (where the gradient truth is
        measured) the sum of the actor's ascent directions over the steps."""
        zero = jnp.zeros((), jnp.float32)
        g_sum = jax.tree.map(jnp.zeros_like, carry[0]) if self.truth else None
        init = (0, *carry, sigma, state, zero + 1.0, zero, g_sum)
        out = jax.lax.while_loop(lambda c: (c[0] < self.length) & (c[9] > 0),
                                 lambda c: self.step(cfg, nets, txs, c, key, frozen), init)
        return out[1:7], out[7], out[8], out[10], out[11]

    def probe(self, cfg, nets, theta, eta, state, sigma, key, origin=None):
        """Per action coordinate, the variance (ddof=1) of grad_variance_samples estimates of
        dJ/dmu at `state` (and of dJ/dsigma when sigma is learned), nothing updated."""
        actor, critic = nets
        mu, v = actor.apply(theta, state.obs), critic.apply(eta, state.obs)[0]
        q = self.q_fn(cfg, self.value_fn(critic, eta), state if origin is None else origin, 0)
        n = cfg.grad_variance_samples
        keys = jax.random.split(key, n)
        draws = jax.vmap(lambda k: est.gaussian_mean_grad(cfg.estimator, q, mu, sigma, k,
                                                          baseline=v))(keys)  # (n, D), unbiased
        mean_var = jnp.var(draws * self.actor_scale(cfg, sigma), axis=0, ddof=1)
        # as the fast path's: the unbiased estimates' variance (summed over the coordinates)
        # and their SNR, ||mean|| / sqrt(tr Cov) (= |mean| / std for one action)
        extra = dict(unbiased_grad_variance=jnp.sum(jnp.var(draws, axis=0, ddof=1)),
                     grad_snr=diagnostics.snr_norm(draws))
        if not _learns_sigma(cfg):
            return mean_var, None, extra
        keys = jax.random.split(jax.random.fold_in(key, n), n)
        draws = jax.vmap(lambda k: est.gaussian_std_grad(cfg.estimator, q, mu, sigma, k,
                                                         baseline=v))(keys)
        return mean_var, jnp.var(draws, axis=0, ddof=1), extra

    def true_gradient(self, cfg, theta, sigma):
        """The exact (dJ/dK, dJ/db) of the linear policy theta = {w = K', b} at sigma
        (`env.exact_gradient`), in theta's layout."""
        base = getattr(self.env, "unwrapped", self.env)
        dK, db, _ = base.exact_gradient(theta["w"].T, theta["b"], sigma, cfg.gamma)
        return dict(w=dK.T, b=db)

    def truth_probe(self, cfg, nets, txs, carry, sigma, key):
        """The true (dJ/dK, dJ/db) at the epoch's starting theta and sigma
        (`env.exact_gradient`, as the linear policy's {w = K', b}) and grad_variance_samples
        whole-episode estimates of it with nothing updated: each from its own s_0 ~ reset, the
        sum over the episode's steps of the actor's ascent direction (the signal with the
        update's scale, pulled back through mu(s) = K s + b), at the starting theta, critic
        and sigma."""
        theta = carry[0]
        truth = self.true_gradient(cfg, theta, sigma)

        def one(k):
            k_reset, k_steps = jax.random.split(k)
            out = self.episode(cfg, nets, txs, carry, self.env.reset(k_reset), sigma, k_steps,
                               frozen=True)
            return out[4]
        draws = jax.vmap(one)(jax.random.split(key, cfg.grad_variance_samples))
        mean = jax.tree.map(lambda x: jnp.mean(x, axis=0), draws)
        return truth, dict(probe_cosine=diagnostics.cosine_similarity(mean, truth),
                           probe_rel_error=diagnostics.relative_error(mean, truth),
                           grad_snr_norm=diagnostics.snr_norm(draws))

    def evaluate_general(self, cfg, actor, theta, key):
        def body(c):
            t, state, alive, ret = c
            nxt = self.env.step(state, actor.apply(theta, state.obs))
            return t + 1, nxt, alive * (1.0 - nxt.done), ret + alive * nxt.reward
        zero = jnp.zeros((), jnp.float32)
        _, _, _, ret = jax.lax.while_loop(lambda c: (c[0] < self.length) & (c[2] > 0), body,
                                          (0, self.env.reset(key), zero + 1.0, zero))
        return ret

    def epoch(self, cfg, run_key, carry, i):
        """for i in epochs: initialise s_0; probe; run the episode; evaluate the policy."""
        theta, eta, a_st, c_st, log_sigma, s_st, *last = carry
        nets = self.nets(cfg)
        txs = (transform(cfg.actor_optimizer, cfg.max_grad_norm),
               transform(cfg.critic_optimizer, cfg.max_grad_norm))
        learn = _learns_sigma(cfg)
        sigma = jnp.exp(log_sigma) if learn else jnp.broadcast_to(
            jnp.asarray(_sigma(cfg, i), jnp.float32), log_sigma.shape)
        k_reset, k_probe, k_steps, k_eval = jax.random.split(jax.random.fold_in(run_key, i), 4)
        state = self.env.reset(k_reset)
        origin = None
        if cfg.probe == "mixed":
            origin = jax.tree.map(lambda s0, s: jnp.where(i == 0, s0, s), state, last[0])
        var, sigma_var, extra = self.probe(cfg, nets, theta, eta, state, sigma, k_probe,
                                           origin)
        start = (theta, eta, a_st, c_st, log_sigma, s_st)
        if self.truth:  # keys from a stream the variance probe's draws do not use
            truth, truth_out = self.truth_probe(cfg, nets, txs, start, sigma,
                                                jax.random.fold_in(k_probe, TRUTH_STREAM))
        params, sigma_end, final, ret, g_sum = self.episode(cfg, nets, txs, start, state,
                                                            sigma, k_steps)
        theta, eta, a_st, c_st, new_log_sigma, s_st = params
        eval_ret = self.evaluate_general(cfg, nets[0], theta, k_eval)
        out = dict(returns=ret, eval_returns=eval_ret, grad_variance=jnp.sum(var),
                   grad_variance_per_action=var, finite=within_bound(ret, theta, eta),
                   sigma=self.shape_action(sigma), **extra)
        if self.truth:  # the training episode's summed direction against the truth
            out.update(truth_out, grad_cosine=diagnostics.cosine_similarity(g_sum, truth),
                       grad_rel_error=diagnostics.relative_error(g_sum, truth))
        if learn:
            log_sigma = new_log_sigma
            out.update(finite=out["finite"] & within_bound(log_sigma),
                       sigma_grad_variance=jnp.sum(sigma_var))
        carry = (theta, eta, a_st, c_st, log_sigma, s_st)
        return carry + ((final,) if cfg.probe == "mixed" else ()), out
