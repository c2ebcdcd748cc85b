"""The general actor-critic step: any parametrisation of the policy's mean and of the critic
(`jaxmvd.parametrisations`), optax optimisers, any action dimension D, and a choice of where the
actor's Q-values come from (`Config.q_source`).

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
them (fold_in(key, t), split into the action's and the estimator's keys). With critic_time the
critic's input is the observation with (T - t)/T appended (T the episode length, t the steps
taken: `shared.critic_input`), for any critic but rbf.

Where Q comes from (`q_source`; anything but "critic" trains here, never on the fast path):

- "critic": the above, the paper's.
- "oracle" (the LQRs, the linear policy, episode_length = the env's horizon): Q(s_t, a) =
  `env.exact_q(K, b, sigma, gamma, t, s_t, a)` of the current theta's K, b, sigma and the time
  t, for a_t (SF, whose baseline is then the exact V^pi_t(s_t) = `env.exact_value`; none for
  sf-nobaseline), for every branch (MVD) and differentiated in a (pathwise). The update stays
  per step. The actor never reads the critic, which still trains by its TD steps (harmless:
  it is reported, not used).
- "rollout": simulated returns. The paper's per-step update needs Q at once, so the episode is
  first played to its end with theta (and sigma) frozen; each step's signal is computed from
  the simulated returns and the episode's signals, summed over its steps (as the per-step
  updates would sum them), are applied at the episode's end as ONE optimiser step (one for a
  learned log sigma too). The critic then takes its TD(0) steps, one per step of the episode
  in order, as under "critic" (it is used as SF's baseline and for the branches' bootstrap, at
  its value from the episode's start). SF's Q(s_t, a_t) is the discounted reward-to-go
  G_t = sum_k gamma^k r_{t+k} of the episode, no bootstrap at its end, minus the critic's
  V(s_t) where the estimator has a baseline. MVD: each branch action from s_t continues
  under the policy (frozen theta) for branch_horizon steps, the branch action's included
  (None: to the episode's end, no bootstrap), then bootstraps with gamma^H V(s_{t+H}) where the
  branch is still alive and t + H < T; the + and - branch of a coordinate use the same keys
  (the same policy noise, and an env's noise, which the LQRs keep in the State, is then the
  same too): common random numbers. A branch to the episode's end from every step costs
  about 2 D T^2 env steps per episode (lqr-4x2: 3 600; lqr-1d: 800); `jaxmvd.spec` refuses
  branch_horizon None above MAX_ROLLOUT_STEPS per episode. Pathwise is refused (its dQ/da
  would need the differentiated rollout).

The variance probe (grad_variance) reads the same Q as the actor: the exact Q under "oracle",
a rollout from the epoch's first state under "rollout" (its own continuation per draw).

It runs through the trainer's executor (`jaxmvd.trainer.execute`) like `FastAC`: the carry is
a `Carry`, the run's `shared.Params` (actor and critic parameters, their optimiser states, log
sigma (D,) and its optimiser state) and, under probe "mixed", the previous episode's last State.

Gradient truth (`has_exact_gradient`: the "linear" policy on an env with `exact_gradient`, the
LQRs): each epoch compares, with the true g* = (dJ/dK, dJ/db) at the epoch's starting theta and
sigma, (a) the training episode's sum over its steps of the actor's ascent direction (grad_cosine,
grad_rel_error) and (b) truth_samples (None: TRUTH_SAMPLES) whole-episode estimates with nothing
updated, each from its own s_0 (probe_cosine, probe_rel_error, probe_bias, probe_noise_floor of
their mean; grad_snr_norm, grad_snr_unbiased over them). Under "rollout" and "oracle" a draw is
sum_t gamma^t [step t's ascent direction]: with exact or simulated Q (and mvd_constant True, a
branch horizon None) an unbiased estimate of g* (exact_return weights step t by gamma^t). Under
"critic" a draw is the plain sum over the steps, as before (the usual actor-critic practice; not
unbiased: Q-hat = r + gamma V(s') uses the learned critic), and critic_value_error is the
relative RMS error of the critic's V against exact_value over the draws' states. (a)'s theta
moves during the episode under "critic" and "oracle". The epoch's true_return is exact_return
of its starting policy at sigma = 0, true_return_sigma at its sigma. The probe's one-state draws
(grad_variance) estimate dJ/dmu at one state only, so they are not compared with g*.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxmvd import diagnostics
from jaxmvd import estimators as est
from jaxmvd import parametrisations
from jaxmvd.algorithms import shared
from jaxmvd.algorithms.base import MemoryPart
from jaxmvd.algorithms.fast_ac import FastAC
from jaxmvd.algorithms.shared import Params
from jaxmvd.optim import ascend
from jaxmvd.result import within_bound
from jaxmvd.schedule import learns_sigma, sigma as scheduled_sigma
from jaxmvd.spec import episode_length, uses_fast_path

# The truth probe's keys are fold_in(probe key, TRUTH_STREAM) (the std probe uses fold_in(., n)).
TRUTH_STREAM = 2**31 - 1
# Draws of the truth probe per epoch where truth_samples is None.
TRUTH_SAMPLES = 100
# A rollout branch's continuation keys: fold_in(fold_in(fold_in(key, t), BRANCH_STREAM), i),
# i its action coordinate (the + and - branch of a coordinate share them).
BRANCH_STREAM = 3


class Carry(NamedTuple):
    """What an epoch carries: the run's parameters and, under probe "mixed", the previous
    episode's last State (else None)."""
    params: Params
    last: Any = None


class StepCarry(NamedTuple):
    """What a step carries: the step index t (returned by `episode`: its steps), the
    parameters, sigma, the State s_t, alive (1 until the episode ends), the return so far, the
    sum of the actor's ascent directions (None where nothing sums them) and, in the truth probe
    under "critic", the sums of (V(s_t) - V^pi_t(s_t))^2 and V^pi_t(s_t)^2 over the steps (else
    None)."""
    t: Any
    params: Params
    sigma: Any
    state: Any
    alive: Any
    ret: Any
    g_sum: Any
    sq: Any = None


class GeneralAC(shared.ParamsRunner):
    """The paper's actor-critic for any parametrisation, optimiser and action dimension."""

    @classmethod
    def validate(cls, cfg) -> None:
        """The config-only checks of q_source and critic_time (the env's, e.g. oracle on an
        env without exact_q, are `jaxmvd.spec`'s)."""
        src = cfg.q_source
        if cfg.critic_time and cfg.critic == "rbf":
            raise ValueError("critic_time=True with critic='rbf': the RBF grid has no bounds "
                             "for the time input; use critic 'quadratic', 'linear' or 'mlp'")
        if src == "critic":
            return
        if src == "oracle" and cfg.policy != "linear":
            raise ValueError(f"q_source='oracle' needs policy='linear' (the exact Q is that of "
                             f"a linear Gaussian policy), got policy={cfg.policy!r}")
        if src == "rollout" and est.get(cfg.estimator).pathwise:
            raise ValueError("q_source='rollout' with estimator='pathwise' is not supported "
                             "(dQ/da would need the differentiated rollout); use 'oracle' or "
                             "'critic'")
        if cfg.critic_first:
            raise ValueError(f"critic_first=True applies to q_source='critic' only; with "
                             f"q_source={src!r} leave it at False")
        if cfg.probe != "frozen":
            raise ValueError(f"probe={cfg.probe!r} applies to q_source='critic' only; with "
                             f"q_source={src!r} use 'frozen'")

    @classmethod
    def variant(cls, cfg, env) -> type:
        """`FastAC` where cfg on env takes the fast path (`jaxmvd.spec.uses_fast_path`)."""
        return FastAC if uses_fast_path(cfg, env) else cls

    def __init__(self, cfg, env, spec):
        super().__init__(cfg, env, spec)
        self.obs_dim, self.action_dim = shared.dims(env)
        self.truth = shared.has_exact_gradient(cfg, env, self.length)
        # the critic's error against the exact value (the truth probe under "critic")
        self.track_value = (self.truth and cfg.q_source == "critic"
                            and callable(getattr(self.base, "exact_value", None)))

    @classmethod
    def memory_per_run(cls, cfg, env) -> list:
        """The weights, the probe's grad_variance_samples draws (D + 2 obs + 2 floats each) and,
        where the gradient truth runs, the truth probe's episodes (each its own State and
        summed direction, 2 P + 2 obs + 4 floats; P the policy's parameters)."""
        obs, d = shared.dims(env)
        g = cfg.grad_variance_samples   # 0: the probe is off, and holds nothing
        parts = super().memory_per_run(cfg, env) + [
            MemoryPart(f"the probe's grad_variance_samples={g} draws", 4 * g * (d + 2 * obs + 2),
                       ("grad_variance_samples",))]
        if shared.has_exact_gradient(cfg, env, episode_length(env, cfg)):
            name, n = "truth_samples", cfg.truth_samples or TRUTH_SAMPLES
            p = parametrisations.num_params(cfg.policy, cfg, obs, d)
            parts.append(MemoryPart(f"the truth probe's {name}={n} episodes",
                                    4 * n * (2 * p + 2 * obs + 4), (name,)))
        return parts

    def initial_carry(self, cfg, log_sigma, run_keys) -> Carry:
        params = shared.initial_params(self, cfg, log_sigma, run_keys)
        if cfg.probe == "mixed":
            return Carry(params, jax.vmap(self.env.reset)(run_keys))
        return Carry(params)

    # --- the exact and the simulated Q --------------------------------------------------------
    def oracle_q(self, cfg, theta, sigma, state, t):
        """a -> Q^pi_t(s_t, a) exactly (`env.exact_q`) for the linear policy theta."""
        K, b = shared.linear_gain(theta)
        return lambda a: self.base.exact_q(K, b, sigma, cfg.gamma, t, state.obs, a)

    def oracle_v(self, cfg, theta, sigma, state, t):
        """V^pi_t(s_t) exactly (`env.exact_value`)."""
        K, b = shared.linear_gain(theta)
        return self.base.exact_value(K, b, sigma, cfg.gamma, t, state.obs)

    def rollout_q(self, cfg, actor, value_at, theta, sigma, state, t, a, key):
        """Q(s_t, a) simulated: a at state (t steps taken), then the policy mu(s) + sigma eps
        with eps ~ N(0, I) from fold_in(key, k) at the k-th step after it, for branch_horizon
        steps in all (None: to the episode's end), discounted; plus gamma^H V(s_{t+H}) (the
        critic `value_at(obs, t)`) where the branch is alive and t + H < T. Two calls with the
        same key and state share every random number after a: common random numbers."""
        length = self.length
        horizon = cfg.branch_horizon or length                 # static
        first = self.env.step(state, a)

        def body(c, k):
            s, alive, ret = c
            live = alive * (t + k < length)
            eps = est.normal_noise(jax.random.fold_in(key, k), (self.action_dim,))
            nxt = self.env.step(s, actor.apply(theta, s.obs) + sigma * eps)
            ret = ret + jnp.where(live > 0, cfg.gamma ** k * nxt.reward, 0.0)
            return (nxt, live * (1.0 - nxt.done), ret), None
        (s, alive, ret), _ = jax.lax.scan(body, (first, 1.0 - first.done, first.reward),
                                          jnp.arange(1, horizon))
        if cfg.branch_horizon is None:
            return ret
        boot = alive * (t + horizon < length)
        return ret + jnp.where(boot > 0, cfg.gamma ** horizon * value_at(s.obs, t + horizon),
                               0.0)

    # --- one step, one episode ----------------------------------------------------------------
    def step(self, cfg, nets, txs, carry: StepCarry, key, frozen=False) -> StepCarry:
        """One time step (see the module's docstring); frozen: update nothing (the probe's
        whole-episode estimates)."""
        actor, critic = nets
        a_tx, c_tx = txs
        t, (theta, eta, a_st, c_st, log_sigma, s_st), sigma, state, alive, ret, g_sum, sq = carry
        e, learn = est.get(cfg.estimator), learns_sigma(cfg)
        k_act, k_mvd = jax.random.split(jax.random.fold_in(key, t))
        shape = (self.action_dim,)
        eps = est.normal_noise(k_act, shape)
        noise = e.mean.noise(k_mvd, shape) if e.mean.noise else None
        std_noise = None
        if learn and e.std.noise:
            std_noise = e.std.noise(jax.random.fold_in(jax.random.fold_in(key, t), 2), shape)

        mu, mu_vjp = jax.vjp(lambda p: actor.apply(p, state.obs), theta)  # mu(s_t), (D,)
        v, v_vjp = jax.vjp(lambda p: critic.apply(
            p, shared.critic_input(cfg, state.obs, t, self.length))[0], eta)   # V(s_t)
        # Sample a_t from pi and the estimator's branch actions; execute them all from s_t.
        a, actions, n_mean = e.step_actions(mu, sigma, eps, noise, std_noise)
        branches = actions.shape[0] > 1                     # static
        nxt = jax.vmap(self.env.step, in_axes=(None, 0))(state, actions)
        keep = self.continuation(cfg, nxt.done, t)
        value_next = shared.timed_value_fn(self, cfg, critic, eta)
        v_next = jax.vmap(lambda o: value_next(o, t + 1))(nxt.obs)
        q = nxt.reward + cfg.gamma * keep * v_next          # Q(s_t, a) = r + gamma V(s')
        delta = q[0] - v                                    # TD error

        # Critic: eta <- eta + lr delta grad_eta V(s_t) (through the optimiser).
        new_eta, c_st = (eta, c_st) if frozen else ascend(c_tx, cfg.critic_lr, eta, c_st,
                                                          v_vjp(delta)[0])
        q_a, q_branch = q[0], q[1:]
        if cfg.q_source == "oracle":  # the exact Q of the current policy; the critic unused
            q_exact = self.oracle_q(cfg, theta, sigma, state, t)
            q_a = q_exact(a)
            if branches:
                q_branch = jax.vmap(q_exact)(actions[1:])
            dq_da = jax.grad(q_exact)(a) if e.pathwise else None
            baseline = self.oracle_v(cfg, theta, sigma, state, t) if e.uses_baseline else 0.0
        else:
            # Branch values (and pathwise's Q-hat) with the updated critic under critic_first.
            timed = shared.timed_value_fn(self, cfg, critic, new_eta if cfg.critic_first
                                          else eta)
            value = lambda o: timed(o, t + 1)  # noqa: E731
            if cfg.critic_first and branches:
                q_branch = nxt.reward[1:] + cfg.gamma * keep[1:] * jax.vmap(value)(nxt.obs[1:])
            dq_da = jax.grad(shared.q_fn(self, cfg, value, state, t))(a) if e.pathwise else None
            baseline = v if e.uses_baseline else 0.0
        # Actor: the estimator's d/dmu signal, pulled back through mu(s; theta) by jax.vjp.
        signal = e.mean.signal(est.Values(q_a, q_branch[:n_mean], dq_da, baseline),
                               mu, sigma, a, noise) * shared.actor_scale(cfg, sigma)
        direction = mu_vjp(signal)[0]                       # the ascent direction at theta
        if g_sum is not None:
            if frozen and cfg.q_source != "critic":   # the probe's unbiased sum_t gamma^t ...
                direction_t = jax.tree.map(lambda d: cfg.gamma ** t * d, direction)
            else:
                direction_t = direction
            g_sum = jax.tree.map(jnp.add, g_sum, direction_t)
        if sq is not None:
            exact_v = self.oracle_v(cfg, theta, sigma, state, t)
            sq = (sq[0] + (v - exact_v) ** 2, sq[1] + exact_v ** 2)
        new_theta, a_st = (theta, a_st) if frozen else ascend(a_tx, cfg.actor_lr, theta, a_st,
                                                              direction)
        if learn and not frozen:  # log sigma along sigma * d/dsigma, floored at log sigma_final
            signal_sigma = e.std.signal(est.Values(q_a, q_branch[n_mean:], dq_da, baseline),
                                        mu, sigma, a, std_noise)
            log_sigma, s_st = ascend(a_tx, cfg.sigma_lr, log_sigma, s_st, sigma * signal_sigma)
            log_sigma = jnp.maximum(log_sigma, jnp.log(cfg.sigma_final))
            sigma = jnp.exp(log_sigma)
        nxt = jax.tree.map(lambda x: x[0], nxt)
        return StepCarry(t + 1, Params(new_theta, new_eta, a_st, c_st, log_sigma, s_st), sigma,
                         nxt, 1.0 - nxt.done, ret + nxt.reward, g_sum, sq)

    def episode(self, cfg, nets, txs, params: Params, state, sigma, key,
                frozen=False) -> StepCarry:
        """for t in episode length (a while_loop that stops at termination; under "rollout"
        `rollout_episode`). Returns the last step's carry: the params and states, sigma, the
        last State, the return and (where the gradient truth is measured) the sum of the
        actor's ascent directions over the steps (frozen, under "oracle": weighted gamma^t)."""
        if cfg.q_source == "rollout":
            return self.rollout_episode(cfg, nets, txs, params, state, sigma, key, frozen)
        zero = jnp.zeros((), jnp.float32)
        g_sum = jax.tree.map(jnp.zeros_like, params.theta) if self.truth else None
        sq = (zero, zero) if frozen and self.track_value else None
        init = StepCarry(0, params, sigma, state, zero + 1.0, zero, g_sum, sq)
        return jax.lax.while_loop(lambda c: (c.t < self.length) & (c.alive > 0),
                                  lambda c: self.step(cfg, nets, txs, c, key, frozen), init)

    def rollout_episode(self, cfg, nets, txs, params: Params, state, sigma, key,
                        frozen=False) -> StepCarry:
        """q_source "rollout" (the module's docstring): the episode played with theta and sigma
        frozen, the signals from its simulated returns, their sum applied as one optimiser
        step at its end, then the critic's TD steps. g_sum: the sum of the steps' ascent
        directions (frozen: weighted gamma^t, the probe's unbiased estimate of g*)."""
        actor, critic = nets
        a_tx, c_tx = txs
        theta, eta, a_st, c_st, log_sigma, s_st = params
        e, learn = est.get(cfg.estimator), learns_sigma(cfg)
        shape, length = (self.action_dim,), self.length
        value_at = shared.timed_value_fn(self, cfg, critic, eta)

        def play(c, t):
            s, alive = c
            k_t = jax.random.fold_in(key, t)
            k_act, k_mvd = jax.random.split(k_t)
            eps = est.normal_noise(k_act, shape)
            noise = e.mean.noise(k_mvd, shape) if e.mean.noise else None
            std_noise = e.std.noise(jax.random.fold_in(k_t, 2), shape) if (
                learn and e.std.noise) else None
            mu = actor.apply(theta, s.obs)
            a, actions, n_mean = e.step_actions(mu, sigma, eps, noise, std_noise)
            q_branch = None
            if actions.shape[0] > 1:  # the + and - branch of coordinate i share its keys
                k_branch = jax.random.fold_in(k_t, BRANCH_STREAM)
                coords = jnp.arange(actions.shape[0] - 1) % self.action_dim
                q_branch = jax.vmap(lambda ab, i: self.rollout_q(
                    cfg, actor, value_at, theta, sigma, s, t, ab,
                    jax.random.fold_in(k_branch, i)))(actions[1:], coords)
            nxt = self.env.step(s, a)
            rec = dict(obs=s.obs, a=a, mu=mu, noise=noise, std_noise=std_noise,
                       q_branch=q_branch, reward=jnp.where(alive > 0, nxt.reward, 0.0),
                       done=nxt.done, next_obs=nxt.obs, alive=alive)
            return (nxt, alive * (1.0 - nxt.done)), rec
        one = jnp.ones((), jnp.float32)
        (last, alive), rec = jax.lax.scan(play, (state, one), jnp.arange(length))
        n_mean = 0 if e.mean.branches is None else 2 * self.action_dim
        ts = jnp.arange(length)

        def back(g, r):
            g = r + cfg.gamma * g
            return g, g
        _, returns = jax.lax.scan(back, 0.0 * one, rec["reward"], reverse=True)  # G_t
        baselines = jax.vmap(value_at)(rec["obs"], ts) if e.uses_baseline else jnp.zeros(length)

        def values(i, part):
            qb = None if rec["q_branch"] is None else (
                rec["q_branch"][i, :n_mean] if part == "mean" else rec["q_branch"][i, n_mean:])
            return est.Values(returns[i], qb, None, baselines[i])

        def mean_signal(i):
            return e.mean.signal(values(i, "mean"), rec["mu"][i], sigma, rec["a"][i],
                                 None if rec["noise"] is None else rec["noise"][i])
        signals = jax.vmap(mean_signal)(ts) * shared.actor_scale(cfg, sigma)   # (T, D)
        directions = jax.vmap(lambda o, sg: jax.vjp(lambda p: actor.apply(p, o), theta)[1](
            sg)[0])(rec["obs"], signals)
        weights = rec["alive"] * (cfg.gamma ** ts if frozen else 1.0)
        g_sum = jax.tree.map(lambda d: jnp.tensordot(weights, d, axes=1), directions)
        ret = jnp.sum(rec["reward"])
        steps = jnp.sum(rec["alive"] > 0).astype(jnp.int32)   # the episode's steps
        if frozen:
            return StepCarry(steps, params, sigma, last, alive, ret, g_sum)
        plain = g_sum
        theta, a_st = ascend(a_tx, cfg.actor_lr, theta, a_st, plain)
        if learn:  # the std's signals from the same returns and branches, one step too
            def std_signal(i):
                return e.std.signal(values(i, "std"), rec["mu"][i], sigma, rec["a"][i],
                                    None if rec["std_noise"] is None else rec["std_noise"][i])
            total = jnp.tensordot(rec["alive"], jax.vmap(std_signal)(ts), axes=1)
            log_sigma, s_st = ascend(a_tx, cfg.sigma_lr, log_sigma, s_st, sigma * total)
            log_sigma = jnp.maximum(log_sigma, jnp.log(cfg.sigma_final))
            sigma = jnp.exp(log_sigma)

        def td(c, x):  # the critic's TD(0) steps over the episode's transitions, in order
            eta_c, st_c = c
            obs, t, r, done, nobs, live = x
            v, v_vjp = jax.vjp(lambda p: critic.apply(
                p, shared.critic_input(cfg, obs, t, length))[0], eta_c)
            v_next = critic.apply(eta_c, shared.critic_input(cfg, nobs, t + 1, length))[0]
            delta = r + cfg.gamma * self.continuation(cfg, done, t) * v_next - v
            new = ascend(c_tx, cfg.critic_lr, eta_c, st_c, v_vjp(delta)[0])
            return jax.tree.map(lambda n, o: jnp.where(live > 0, n, o), new, c), None
        (eta, c_st), _ = jax.lax.scan(td, (eta, c_st), (rec["obs"], ts, rec["reward"],
                                                       rec["done"], rec["next_obs"],
                                                       rec["alive"]))
        return StepCarry(steps, Params(theta, eta, a_st, c_st, log_sigma, s_st), sigma, last,
                         alive, ret, g_sum)

    # --- the probes -----------------------------------------------------------------------------
    def variance_probe(self, cfg, nets, theta, eta, state, sigma, key, origin):
        """`shared.probe` with the actor's Q: the critic's one-step Q-hat (as before), the
        exact Q ("oracle") or a rollout with its own continuation per draw ("rollout")."""
        if cfg.q_source == "critic" and not cfg.critic_time:
            return shared.probe(self, cfg, nets, theta, eta, state, sigma, key, origin)
        actor, critic = nets
        value_at = shared.timed_value_fn(self, cfg, critic, eta)
        v = value_at(state.obs, 0)
        if cfg.q_source == "oracle":
            q = self.oracle_q(cfg, theta, sigma, state, 0)
            v = self.oracle_v(cfg, theta, sigma, state, 0)
            q_draw = lambda k: q  # noqa: E731
        elif cfg.q_source == "rollout":
            def q_draw(k):
                return lambda a: self.rollout_q(cfg, actor, value_at, theta, sigma, state, 0,
                                                jnp.reshape(a, (self.action_dim,)), k)
        else:
            q = shared.q_fn(self, cfg, lambda o: value_at(o, 1),
                            state if origin is None else origin, 0)
            q_draw = lambda k: q  # noqa: E731
        return shared.probe(self, cfg, nets, theta, eta, state, sigma, key, origin, v=v,
                            q_draw=q_draw)

    def truth_draws(self, cfg, nets, txs, params: Params, sigma, key, n: int):
        """n whole-episode estimates of g* with nothing updated (`episode(frozen=True)`, each
        from its own s_0 ~ reset; keys split from `key`): (their summed directions, a pytree
        shaped like theta with a leading axis n; under "critic" on an env with exact_value the
        sums of (V - V^pi)^2 and (V^pi)^2 per draw, else None). The truth probe's draws, and
        `jaxmvd.gradient_study`'s."""
        def one(k):
            k_reset, k_steps = jax.random.split(k)
            end = self.episode(cfg, nets, txs, params, self.env.reset(k_reset), sigma, k_steps,
                               frozen=True)
            return end.g_sum, end.sq
        return jax.vmap(one)(jax.random.split(key, n))

    def truth_probe(self, cfg, nets, txs, params: Params, sigma, key):
        """The true (dJ/dK, dJ/db) at the epoch's starting theta and sigma
        (`env.exact_gradient`, as the linear policy's {w = K', b}) and truth_samples
        whole-episode estimates of it with nothing updated (`episode(frozen=True)`: each from
        its own s_0 ~ reset, at the starting theta, critic and sigma), and the diagnostics of
        their N draws against it (`jaxmvd.diagnostics`; the module's docstring)."""
        truth = shared.true_gradient(self, cfg, params.theta, sigma)
        draws, sq = self.truth_draws(cfg, nets, txs, params, sigma, key,
                                     cfg.truth_samples or TRUTH_SAMPLES)
        mean = jax.tree.map(lambda x: jnp.mean(x, axis=0), draws)
        out = dict(probe_cosine=diagnostics.cosine_similarity(mean, truth),
                   probe_rel_error=diagnostics.relative_error(mean, truth),
                   probe_noise_floor=diagnostics.noise_floor(draws, truth),
                   probe_bias=diagnostics.bias(draws, truth),
                   grad_snr_norm=diagnostics.snr_norm(draws),
                   grad_snr_unbiased=diagnostics.snr_unbiased(draws))
        out.update(shared.true_returns(self, cfg, params.theta, sigma))
        if sq is not None:
            out["critic_value_error"] = jnp.sqrt(jnp.sum(sq[0]) / jnp.sum(sq[1]))
        return truth, out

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
        probing = shared.probes_variance(cfg)
        if probing:
            var, sigma_var, extra = self.variance_probe(cfg, nets, theta, eta, state, sigma,
                                                        k_probe, origin)
        if self.truth:  # keys from a stream the variance probe's draws do not use
            truth, truth_out = self.truth_probe(cfg, nets, txs, start, sigma,
                                                jax.random.fold_in(k_probe, TRUTH_STREAM))
        end = self.episode(cfg, nets, txs, start, state, sigma, k_steps)
        params, ret, g_sum = end.params, end.ret, end.g_sum
        theta, eta = params.theta, params.eta
        eval_ret, eval_steps = shared.evaluate(self, nets[0].apply, theta, k_eval)
        out = dict(returns=ret, eval_returns=eval_ret, finite=within_bound(ret, theta, eta),
                   sigma=shared.shape_action(self, sigma),
                   episode_length=jnp.asarray(end.t, jnp.int32), eval_length=eval_steps)
        if probing:
            out.update(grad_variance=jnp.sum(var), grad_variance_per_action=var, **extra)
        if self.truth:  # the training episode's summed direction against the truth
            out.update(truth_out, grad_cosine=diagnostics.cosine_similarity(g_sum, truth),
                       grad_rel_error=diagnostics.relative_error(g_sum, truth))
        if learn:
            log_sigma = params.log_sigma
            out.update(finite=out["finite"] & within_bound(log_sigma))
            if probing:
                out["sigma_grad_variance"] = jnp.sum(sigma_var)
        params = params._replace(log_sigma=log_sigma)
        return Carry(params, end.state if cfg.probe == "mixed" else None), out


__all__ = ["GeneralAC", "Carry", "StepCarry", "TRUTH_STREAM", "TRUTH_SAMPLES", "BRANCH_STREAM"]
