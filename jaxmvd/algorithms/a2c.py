"""Batched advantage actor-critic (A2C) with the actor's gradient estimator as a slot.

`Config(algorithm="a2c")`; the paper's one-sample online actor-critic stays `algorithm="ac"`
(`jaxmvd.algorithms.fast_ac`, `jaxmvd.algorithms.general_ac`). Per run, `num_envs` (E) envs
run side by side, each reset on its own when it terminates or reaches the episode length L;
every update:

    rollout: for t < T (rollout_length): a_t = mu(s_t) + sigma eps_t, one vmapped env.step of
      a_t and of the estimator's branch actions from the same s_t (for MVD, 2D of them: action
      coordinate i replaced by mu_i + sigma_i W_i and by mu_i - sigma_i W'_i); with q_source
      "rollout" a branch then runs H - 1 more steps under pi (H = branch_horizon; None: to the
      episode's end), the + and - branch of a coordinate with the same policy noise (and the
      env noise of the State they copy), and stops at its episode's end
    delta_t = r_t + gamma k_t V(s'_t) - V(s_t)       k_t = 0 at a termination (and at the time
                                                      limit unless bootstrap_on_truncation)
    A_t = delta_t + gamma lambda (1 - end_t) A_{t+1}  GAE(lambda), A_T = 0; end_t: the episode
                                                      ended at t (terminated or truncated)
    G_t = A_t + V(s_t)                                the critic's target: lambda = 0 the one-step
                                                      TD target, lambda = 1 the return (to the
                                                      rollout's end, then bootstrapped)
    critic: eta <- optimiser step down mean_t,e 1/2 (G_t - V(s_t))^2
    actor: theta <- optimiser step up the batch mean of the estimator's signal pulled back
      through mu(s; theta) (`jax.vjp`), per sample:
        sf:            w_t (a_t - mu_t) / sigma^2,  w_t = A_t (the baseline V(s_t) subtracted)
        sf-nobaseline: the same with w_t = G_t
        mvd:           c_i (Q(s_t, a^{i+}) - Q(s_t, a^{i-})),  c_i = 1 / (sqrt(2 pi) sigma_i),
                       Q(s, a+-) = sum_{h<H} gamma^h r_h + gamma^H k V(s_H) along the branch
                       (H = 1 unless q_source "rollout"; a branch that ends its episode at
                       h < H: the rewards to there, gamma^{h+1} V(s_{h+1}) only at a time
                       limit with bootstrap_on_truncation)
        mvd-uncoupled: W' drawn independently of W
        pathwise:      dQ/da at a_t, Q(s, a) = r(s, a) + gamma k V(s'(a)) through the env
    q_source "rollout": SF's G_t is the GAE(1) return (the rewards to the rollout's end, then
      gamma^n k V, the critic's bootstrap at the rollout's end only), MVD's Q(s, a+-) above;
      the critic still learns GAE(lambda) targets. q_source "oracle" (the LQRs, linear policy,
      episode length = the env's horizon T): the exact Q^pi_t and V^pi_t of the rollout's
      theta and sigma (`envs.lqr.LQR.exact_q`, `exact_value`, t = the env's steps taken in its
      episode, T - t left): SF's w_t = Q_t(s_t, a_t) - V_t(s_t) (sf-nobaseline: Q_t(s_t, a_t)),
      MVD's Q_t(s_t, a+-), pathwise's dQ_t/da; no branch is stepped.
    normalize_advantage: SF's w -> (w - mean w) / std w over the batch; MVD's differences
      Q+ - Q- -> (Q+ - Q-) / std over the batch, per coordinate (no centring: the mean of the
      differences is the gradient itself)
    sigma_schedule "learn": log sigma steps up sigma times the batch mean of the estimator's
      d/dsigma signal, from the same samples (MVD: 2D more branches, M and N).

An epoch is ceil(L / T) rollouts and updates, so that every env ends at least one episode in each
epoch; `returns` is the mean return of the training episodes that ended in the epoch (each env's
episodes continue across updates and epochs), `eval_returns` one episode of the mean action after
the epoch. `Result.env_steps` counts every env step of training, the branches' included:
E T (1 + K H) per update, K the branch actions per step (2D for MVD, 4D with a learned sigma; 1
for pathwise's differentiated step; 0 for the oracle), H `horizon` (branch_horizon None: L, the
loop's length; the steps after a branch's episode end are run and masked, and counted), so that
SF and MVD compare at equal simulation budgets (`epochs_for_budget`). The variance probe is the
general path's (`shared.probe`: one-step Q-hat with the critic whatever the q_source, nothing
updated) at each env's state at the epoch's start, averaged over the E states.
On an env with an exact gradient (the LQRs, linear policy, episode length = horizon)
`grad_cosine` is the cosine of the epoch's first update direction (the actor's batch-mean ascent
direction before the optimiser, at the epoch's starting theta and sigma) with the true gradient,
and `true_return` (`true_return_sigma`) the exact J of the epoch's starting policy at sigma = 0
(at its sigma), as under "ac".
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple, Optional

import jax
import jax.numpy as jnp

from jaxmvd import diagnostics, parametrisations
from jaxmvd import estimators as est
from jaxmvd.algorithms import shared
from jaxmvd.algorithms.base import MemoryPart
from jaxmvd.algorithms.shared import Params
from jaxmvd.checks import check_int, check_real
from jaxmvd.optim import ascend
from jaxmvd.result import within_bound
from jaxmvd.schedule import learns_sigma, sigma as scheduled_sigma
from jaxmvd.spec import episode_length

# The envs' first states come from fold_in(run key, RESET_STREAM), a stream no epoch uses.
RESET_STREAM = 2**32 - 2
# The std of a batch below this is taken as this (normalisation of a constant batch).
NORM_EPS = 1e-8


def updates_per_epoch(cfg, length: int) -> int:
    """ceil(L / rollout_length): every env ends at least one episode per epoch."""
    return -(-int(length) // cfg.rollout_length)


def branch_actions_per_step(cfg, action_dim: int) -> int:
    """K: the env steps an estimator adds to each executed step's first one (branches, or
    pathwise's differentiated step); 0 with q_source 'oracle', whose Q is computed, not
    simulated."""
    if cfg.q_source == "oracle":
        return 0
    e = est.get(cfg.estimator)
    k = 2 * action_dim if e.has_branches else 0
    if e.has_branches and learns_sigma(cfg):
        k += 2 * action_dim
    return k + (1 if e.pathwise else 0)


def horizon(cfg, length: Optional[int] = None) -> int:
    """H, the env steps each branch runs, its first included: 1 (r + gamma V) unless q_source
    is 'rollout', then branch_horizon, at most the episode length L (a branch stops at its
    episode's end; the loop still runs H - 1 steps after the first, counted as run), and L for
    branch_horizon None (to the episode's end from any step)."""
    if cfg.q_source != "rollout":
        return 1
    if length is None:
        if cfg.branch_horizon is None:
            raise ValueError("branch_horizon=None runs to the episode's end: horizon(cfg, "
                             "length) needs the episode length")
        return cfg.branch_horizon
    return int(length) if cfg.branch_horizon is None else min(cfg.branch_horizon, int(length))


def env_steps_per_update(cfg, action_dim: int, length: Optional[int] = None) -> int:
    """E T (1 + K H): the env steps of one rollout, branch steps included."""
    k = branch_actions_per_step(cfg, action_dim)
    return cfg.num_envs * cfg.rollout_length * (1 + k * horizon(cfg, length))


def env_steps_per_epoch(cfg, action_dim: int, length: int) -> int:
    return updates_per_epoch(cfg, length) * env_steps_per_update(cfg, action_dim, length)


def epochs_for_budget(cfg, env, env_steps: int) -> int:
    """The most epochs whose training fits in `env_steps` env steps (branches included), at least
    1: the matched-budget epochs of cfg's estimator on env."""
    per_epoch = env_steps_per_epoch(cfg, int(env.action_size), episode_length(env, cfg))
    return max(1, int(env_steps) // per_epoch)


def oracle_values(base, cfg, theta, sigma):
    """(q, v): q(t, x, a) = Q^pi_t(x, a) and v(t, x) = V^pi_t(x), the exact values
    (`envs.lqr.LQR.exact_q`, `exact_value`) of the linear policy theta = {w = K', b} at sigma,
    t the steps taken in the episode (T - t left)."""
    K, b = theta["w"].T, theta["b"]
    q = lambda t, x, a: base.exact_q(K, b, sigma, cfg.gamma, t, x, a)  # noqa: E731
    v = lambda t, x: base.exact_value(K, b, sigma, cfg.gamma, t, x)  # noqa: E731
    return q, v


def _normalised(x, on):
    """(x - mean) / std over the batch (the leading axis) where `on` (a leaf bool), else x."""
    std = jnp.maximum(jnp.std(x, axis=0), NORM_EPS)
    return jnp.where(on, (x - jnp.mean(x, axis=0)) / std, x)


def gae(delta, ends, gamma, lam):
    """A_t = delta_t + gamma lambda (1 - end_t) A_{t+1}, A_T = 0, over the leading (time) axis."""
    def back(a_next, x):
        d, end = x
        a = d + gamma * lam * (1.0 - end) * a_next
        return a, a
    _, adv = jax.lax.scan(back, jnp.zeros_like(delta[0]), (delta, ends), reverse=True)
    return adv


def next_values(cfg, value, v, batch):
    """V(s'_t) of the rollout's steps, flat (T E,), where TD(0) reads them (k_t > 0); value:
    obs (M, obs) -> (M,), v: V(s_t), flat. Where bootstrap_on_truncation is False, k_t = 0 at
    every episode end, and elsewhere s'_t is s_{t+1} (the env was not reset): V(s'_t) is
    V(s_{t+1}) from v, and only the rollout's last step needs a pass of the critic (at an end
    the value returned is the next episode's first V, which k_t = 0 discards). Otherwise the
    critic's pass over every s'_t (a time limit bootstraps from its terminal s')."""
    t_len, n_env = batch["reward"].shape
    if cfg.bootstrap_on_truncation:
        return value(jnp.reshape(batch["next_obs"], (t_len * n_env, -1)))
    v_last = value(batch["next_obs"][-1])                                 # V(s'_{T-1}), (E,)
    return jnp.concatenate([jnp.reshape(v, (t_len, n_env))[1:], v_last[None]]).reshape(-1)


class Envs(NamedTuple):
    """The E envs of a run: their States, their step counts within the episode and their
    running returns."""
    states: Any
    t_env: Any
    ep_ret: Any


class Carry(NamedTuple):
    """What an epoch carries: the run's parameters (`shared.Params`) and its envs."""
    params: Params
    envs: Envs


class A2C(shared.ParamsRunner):
    """The per-run computation of A2C."""

    FIELDS = ("num_envs", "rollout_length", "gae_lambda", "normalize_advantage")

    @classmethod
    def validate(cls, cfg) -> None:
        for name in ("num_envs", "rollout_length"):
            check_int(name, getattr(cfg, name), 1)
        check_real("gae_lambda", cfg.gae_lambda, lo=0.0, hi=1.0, lo_open=False)
        if not isinstance(cfg.normalize_advantage, (bool, jax.core.Tracer)):
            raise ValueError(f"normalize_advantage={cfg.normalize_advantage!r} must be True or "
                             "False")
        if cfg.probe != "frozen":
            raise ValueError(f"probe={cfg.probe!r} is algorithm 'ac''s (the authors' code); "
                             "algorithm='a2c' probes at its envs' states: use 'frozen'")
        if cfg.mvd_branch_state != "current":
            raise ValueError(f"mvd_branch_state={cfg.mvd_branch_state!r} is algorithm 'ac''s; "
                             "algorithm='a2c' branches from s_t: use 'current'")
        if cfg.q_source == "oracle" and cfg.policy != "linear":
            raise ValueError(f"q_source='oracle' needs policy='linear' (the exact Q is the "
                             f"linear Gaussian policy's); policy={cfg.policy!r}: use 'linear', "
                             "or q_source 'critic' or 'rollout'")
        if cfg.q_source == "rollout" and est.get(cfg.estimator).pathwise:
            raise ValueError(f"q_source='rollout' with estimator={cfg.estimator!r} is not built "
                             "for algorithm='a2c' (its dQ/da is one step through the env); use "
                             "q_source 'critic' or 'oracle'")
        if cfg.truth_samples is not None:
            raise ValueError(f"truth_samples={cfg.truth_samples!r} is algorithm 'ac''s truth "
                             "probe; algorithm='a2c' gives grad_cosine and true_return without "
                             "one: leave it None")
        if cfg.critic_time:
            raise ValueError("critic_time=True is not built for algorithm='a2c' yet (the "
                             "critic's input, initialisation and probe are algorithms/shared.py's, "
                             "shared with 'ac'); leave it False")

    def __init__(self, cfg, env, spec):
        super().__init__(cfg, env, spec)
        self.obs_dim, self.action_dim = shared.dims(env)
        self.truth = shared.has_exact_gradient(cfg, env, self.length)
        self.updates = updates_per_epoch(cfg, self.length)
        # q_source's env checks (oracle's exact Q over the whole horizon, rollout's budget of
        # branch steps to the episode's end): jaxmvd.spec, for every algorithm, before this
        # runner is built

    @classmethod
    def memory_per_run(cls, cfg, env) -> list:
        """The weights, the rollout batch (per sample: s, s', a, r, done, trunc, the estimator's
        noise, per branch its return, discount and last observation, and the actor's mu and
        residuals where it keeps its forward pass), the E envs' states
        (and their T resets, drawn ahead of the rollout) and the probe's draws at them (D + 2
        obs + 2 floats each)."""
        obs, d = shared.dims(env)
        k = branch_actions_per_step(cfg, d)
        sample = 2 * obs + 4 * d + 3 + k * (2 + obs)
        res = parametrisations.residual_size(cfg.policy, cfg, obs)
        sample += res + d if res else 0   # the actor's forward pass, kept for the update
        e, t, g = cfg.num_envs, cfg.rollout_length, cfg.grad_variance_samples
        return super().memory_per_run(cfg, env) + [
            MemoryPart(f"the rollout batches of num_envs={e} x rollout_length={t} x {sample} "
                       "floats", 4 * e * t * sample, ("num_envs", "rollout_length")),
            MemoryPart(f"the states of num_envs={e} envs and up to rollout_length={t} resets each",
                       4 * e * (1 + t) * (2 * obs + 4), ("num_envs", "rollout_length")),
            MemoryPart(f"the probe's num_envs={e} x grad_variance_samples={g} draws",
                       4 * e * g * (d + 2 * obs + 2), ("num_envs", "grad_variance_samples"))]

    def env_steps_per_epoch(self, cfg) -> int:
        return env_steps_per_epoch(cfg, self.action_dim, self.length)

    # --- set-up -------------------------------------------------------------------------------
    def initial_carry(self, cfg, log_sigma, run_keys) -> Carry:
        """The parameters and optimiser states (`shared.initial_params`), then the E envs."""
        params = shared.initial_params(self, cfg, log_sigma, run_keys)
        e = cfg.num_envs

        def envs(k):
            return jax.vmap(self.env.reset)(jax.random.split(
                jax.random.fold_in(k, RESET_STREAM), e))
        states = jax.vmap(envs)(run_keys)
        n = len(run_keys)
        return Carry(params, Envs(states, jnp.zeros((n, e), jnp.int32),
                                  jnp.zeros((n, e), jnp.float32)))

    # --- the rollout --------------------------------------------------------------------------
    def branch_rollout(self, cfg, actor, theta, sigma, first, t_env, key):
        """From the branches' first steps `first` (a State of (K,) leaves; t_env the step's time)
        H - 1 more steps under pi; returns, per branch, (sum_h gamma^h r_h, the bootstrap's
        coefficient, the observation it bootstraps from).

        A branch stops at its episode's end: at a termination (no bootstrap), at the time limit
        (V there where bootstrap_on_truncation, as the critic's targets), else after H steps
        (gamma^H V(s_H)); the loop's steps after a stop are run and masked out. Common random
        numbers: the + and - branch of a coordinate (branches j and j + D of each 2D block)
        take the same policy noise at every step, and step the same env noise (it is in the
        State they copy)."""
        keep = self.continuation(cfg, first.done, t_env)
        h_max = horizon(cfg, self.length)
        if h_max == 1:
            return first.reward, cfg.gamma * keep, first.obs
        k, d = first.reward.shape[0], self.action_dim
        last = self.length - 1

        def one(c, h):
            state, ret, boot, obs, live, g = c
            z = est.normal_noise(jax.random.fold_in(key, h), (k // (2 * d), d, d))
            z = jnp.concatenate([z, z], axis=1).reshape(k, d)   # pair (+i, -i): one draw
            mu = jax.vmap(actor.apply, in_axes=(None, 0))(theta, state.obs)
            state = jax.vmap(self.env.step)(state, est.gaussian_action(mu, sigma, z))
            g = g * cfg.gamma
            ret = ret + live * g * state.reward
            t = t_env + h
            boot = jnp.where(live > 0, g * cfg.gamma * self.continuation(cfg, state.done, t),
                             boot)
            obs = jnp.where(live[:, None] > 0, state.obs, obs)
            live = live * (1.0 - state.done) * (t < last)
            return (state, ret, boot, obs, live, g), None

        live = (1.0 - first.done) * (t_env < last)
        init = (first, first.reward, cfg.gamma * keep, first.obs, live,
                jnp.ones((), jnp.float32))
        (_, ret, boot, obs, _, _), _ = jax.lax.scan(one, init, jnp.arange(1, h_max))
        return ret, boot, obs

    def step_draws(self, cfg, key, lead=()):
        """The random numbers of one env's step (lead ()), or of lead = (T, E) steps at once,
        from one key: the policy noise eps (lead + (D,)), the estimator's noise (MVD's W, W';
        a learned sigma's M, N: lead + (k, D), an estimator's `noise(key, shape)` drawn at
        shape lead + (D,) with its own leading axes moved behind lead) and the branches' keys
        (lead), each from its own key of split(key, 4). Drawn for a whole rollout at once, no
        draw of the executed step or of a branch's first step is left in the step loop (XLA's
        CPU backend runs each threefry call as a loop of its own, and a loop per step costs more
        than the arithmetic it feeds); what stays in it is the env's own draws in its step or
        reset, and under q_source "rollout" a branch's later steps' noise, from its k_branch
        (`branch_rollout`)."""
        return self.keyed_draws(cfg, jax.random.split(key, 4), lead)

    def keyed_draws(self, cfg, keys, lead=()):
        """`step_draws` from its four keys (the action's, the mean MVD's, a learned sigma's and
        the branches'), already split."""
        e = est.get(cfg.estimator)
        k_act, k_mvd, k_std, k_branch = keys
        shape = tuple(lead) + (self.action_dim,)

        def behind_lead(x):  # noise (k,) + lead + (D,) -> lead + (k, D)
            return jnp.moveaxis(x, tuple(range(x.ndim - len(shape))),
                                tuple(range(len(lead), x.ndim - 1)))
        draws = dict(eps=est.normal_noise(k_act, shape))
        if e.mean.noise:
            draws["noise"] = jax.tree.map(behind_lead, e.mean.noise(k_mvd, shape))
        if learns_sigma(cfg) and e.std.noise:
            draws["std_noise"] = jax.tree.map(behind_lead, e.std.noise(k_std, shape))
        if e.has_branches and horizon(cfg, self.length) > 1:
            n = math.prod(lead)
            draws["k_branch"] = jax.random.split(k_branch, n).reshape(lead) if lead else k_branch
        return draws

    def env_step(self, cfg, nets, theta, eta, sigma, state, t_env, key):
        """One env's step from its key (`step_draws`, then `drawn_step`)."""
        return self.drawn_step(cfg, nets, theta, eta, sigma, state, t_env,
                               self.step_draws(cfg, key))

    def drawn_step(self, cfg, nets, theta, eta, sigma, state, t_env, draws):
        """One env's step: a_t ~ pi(s_t) and the estimator's branch actions, all from s_t (with
        q_source 'oracle' only a_t is stepped: the branches' Q is exact); draws: `step_draws`."""
        actor, critic = nets
        e = est.get(cfg.estimator)
        oracle = cfg.q_source == "oracle"
        shape = (self.action_dim,)
        if actor.forward is None:
            mu, residuals = actor.apply(theta, state.obs), None
        else:  # kept for the update's pullback (`update`): no second forward pass there
            mu, residuals = actor.forward(theta, state.obs)
        eps, noise, std_noise = draws["eps"], draws.get("noise"), draws.get("std_noise")
        a, actions, _ = e.step_actions(mu, sigma, eps, noise, std_noise)
        nxt = jax.vmap(self.env.step, in_axes=(None, 0))(state, actions[:1] if oracle
                                                         else actions)
        out = dict(obs=state.obs, a=a, reward=nxt.reward[0], done=nxt.done[0],
                   next_obs=nxt.obs[0], trunc=(t_env >= self.length - 1).astype(jnp.float32))
        if residuals is not None:
            out["mu"], out["actor_residuals"] = mu, residuals
        if noise is not None:
            out["noise"] = noise
        if std_noise is not None:
            out["std_noise"] = std_noise
        if oracle:
            out["t"] = t_env
            if actions.shape[0] > 1:
                out["branch_actions"] = actions[1:]
        elif actions.shape[0] > 1:  # the branches' first steps, then H - 1 more each
            first = jax.tree.map(lambda x: x[1:], nxt)
            out["branch_ret"], out["branch_disc"], out["branch_obs"] = self.branch_rollout(
                cfg, actor, theta, sigma, first, t_env, draws.get("k_branch"))
        if e.pathwise and not oracle:
            value = shared.value_fn(critic, eta)
            out["dq_da"] = jax.grad(shared.q_fn(self, cfg, value, state, t_env))(a)
        return jax.tree.map(lambda x: x[0], nxt), out

    def resets_per_step(self, cfg) -> bool:
        """Whether a rollout draws a fresh State per step and env (T x E of them), or one per
        env: where episodes never end before the episode length L (the env's
        `terminates_early` False: Pendulum, gymnax's Pendulum-v1) and T <= L, an env ends at
        most one episode in a rollout's T steps, so one fresh State per env serves it."""
        return self.terminates_early() or cfg.rollout_length > self.length

    def rollout_draws(self, cfg, key):
        """Every random number of a rollout's T steps, drawn before its loop, from one split of
        its key: the first four keys give the `step_draws` of all T x E steps at once
        (`keyed_draws`, leaves (T, E, ...)), the others the fresh States of the envs' resets,
        T x E of them (leaves (T, E, ...)) or, where `resets_per_step` is False, E (leaves
        (E, ...)). (Earlier code gave each step its own keys, fold_in(key, t) split per env
        and again per draw, then split the key in two and each half again, and drew T x E
        resets everywhere: the same distribution, other numbers;
        benchmarks/results/HISTORY.md.)"""
        lead = (cfg.rollout_length, cfg.num_envs)
        per_step = self.resets_per_step(cfg)
        keys = jax.random.split(key, 4 + (math.prod(lead) if per_step else cfg.num_envs))
        draws = self.keyed_draws(cfg, keys[:4], lead)
        fresh = jax.vmap(self.env.reset)(keys[4:])
        if per_step:
            fresh = jax.tree.map(lambda x: x.reshape(lead + x.shape[1:]), fresh)
        return draws, fresh

    def envs_step(self, cfg, nets, theta, eta, sigma):
        """The E envs' `drawn_step`, vmapped: (States, t_env, draws) -> (States, outputs)."""
        return jax.vmap(lambda s, te, d: self.drawn_step(cfg, nets, theta, eta, sigma, s, te, d))

    def rollout(self, cfg, nets, theta, eta, sigma, carry, key, batch=None):
        """T steps of the E envs; an env that ends its episode is reset at once. Step t's outputs
        go to index t of `batch` (leaves (T, E, ...)): the previous rollout's buffers, carried by
        the epoch's loop over updates (every index is written again), or new ones where None
        (`empty_batch`). Carried, they are not zero-filled anew for each rollout: 0.96 the time
        of a2c_peer.py's SF runs, bit for bit the same (benchmarks/results/HISTORY.md)."""
        draws, fresh = self.rollout_draws(cfg, key)
        per_step = self.resets_per_step(cfg)
        step = self.envs_step(cfg, nets, theta, eta, sigma)
        if batch is None:
            batch = self.empty_batch(cfg, nets, theta, eta, sigma, carry[0], carry[1], key)

        def one(c, x):
            (states, t_env, ep_ret, ended_sum, ended_count), batch = c
            t, x = x
            draws, fresh_t = x if per_step else (x, fresh)
            nxt, out = step(states, t_env, draws)
            end = jnp.maximum(out["done"], out["trunc"])
            ep_ret = ep_ret + out["reward"]
            ended_sum = ended_sum + jnp.sum(end * ep_ret)
            ended_count = ended_count + jnp.sum(end)
            states = jax.tree.map(lambda f, n: jnp.where(
                jnp.reshape(end, end.shape + (1,) * (f.ndim - 1)) > 0, f, n), fresh_t, nxt)
            t_env = jnp.where(end > 0, 0, t_env + 1)
            ep_ret = jnp.where(end > 0, 0.0, ep_ret)
            batch = jax.tree.map(lambda b, o: b.at[t].set(o), batch, out)
            return ((states, t_env, ep_ret, ended_sum, ended_count), batch), None
        xs = (draws, fresh) if per_step else draws
        (carry, batch), _ = jax.lax.scan(one, (carry, batch), (jnp.arange(cfg.rollout_length), xs))
        return carry, batch

    def empty_batch(self, cfg, nets, theta, eta, sigma, states, t_env, key):
        """Zeros in the shapes of a rollout's batch (leaves (T, E, ...)): `rollout`'s buffers."""
        def first_step(key):
            draws = jax.tree.map(lambda x: x[0], self.rollout_draws(cfg, key)[0])
            return self.envs_step(cfg, nets, theta, eta, sigma)(states, t_env, draws)[1]
        return jax.tree.map(lambda s: jnp.zeros((cfg.rollout_length,) + s.shape, s.dtype),
                            jax.eval_shape(first_step, key))

    # --- the update ---------------------------------------------------------------------------
    def update(self, cfg, nets, txs, params: Params, sigma, batch):
        """One update of critic, actor (and a learned log sigma) from the rollout's batch
        (leaves (T, E, ...)); returns the new params and the actor's ascent direction."""
        actor, critic = nets
        a_tx, c_tx = txs
        theta, eta, a_st, c_st, log_sigma, s_st = params
        e, learn = est.get(cfg.estimator), learns_sigma(cfg)
        t_len, n_env = batch["reward"].shape
        n = t_len * n_env
        flat = lambda x: jnp.reshape(x, (n,) + x.shape[2:])  # noqa: E731
        obs = flat(batch["obs"])
        values = lambda p, o: jax.vmap(critic.apply, in_axes=(None, 0))(p, o)[:, 0]  # noqa: E731

        # TD errors and GAE(lambda) with the critic before the update.
        v, v_vjp = jax.vjp(lambda p: values(p, obs), eta)                  # V(s_t), (N,)
        v_next = next_values(cfg, lambda o: values(eta, o), v, batch)      # V(s'_t), (N,)
        keep = (1.0 - batch["done"]) * jnp.where(cfg.bootstrap_on_truncation, 1.0,
                                                 1.0 - batch["trunc"])
        delta = batch["reward"] + cfg.gamma * keep * v_next.reshape(t_len, n_env) \
            - v.reshape(t_len, n_env)
        ends = jnp.maximum(batch["done"], batch["trunc"])
        adv = flat(gae(delta, ends, cfg.gamma, cfg.gae_lambda))          # A_t
        target = jax.lax.stop_gradient(adv + v)                           # G_t
        # Critic: descend mean 1/2 (G - V)^2, i.e. ascend mean (G - V) grad V.
        new_eta, c_st = ascend(c_tx, cfg.critic_lr, eta, c_st, v_vjp((target - v) / n)[0])

        # The branches' values Q(s, a+-), with the updated critic under critic_first.
        value_eta = new_eta if cfg.critic_first else eta
        q_branch = None
        if "branch_obs" in batch:
            b_obs = flat(batch["branch_obs"])                                 # (N, K, obs)
            v_b = jax.vmap(lambda o: values(value_eta, o))(b_obs)             # (N, K)
            q_branch = flat(batch["branch_ret"]) + flat(batch["branch_disc"]) * v_b
        n_mean = 2 * self.action_dim if e.has_branches else 0

        # Actor: the estimator's per-sample signal, its batch mean pulled back through mu.
        # mu(s_t) and its pullback: from the rollout's forward pass where the actor keeps one
        # (`Parametrisation.forward`), else jax.vjp of apply over the batch (the same derivative)
        if "actor_residuals" in batch:
            mu, residuals = flat(batch["mu"]), jax.tree.map(flat, batch["actor_residuals"])
            mu_vjp = lambda g: (actor.pullback(theta, obs, residuals, g),)  # noqa: E731
        else:
            mu, mu_vjp = jax.vjp(lambda p: jax.vmap(actor.apply, in_axes=(None, 0))(p, obs),
                                 theta)
        a = flat(batch["a"])
        q_a, baseline = target, v             # critic: G_t (GAE(lambda)) and V(s_t)
        dq_da = flat(batch["dq_da"]) if "dq_da" in batch else None
        if cfg.q_source == "rollout":         # the return to the rollout's end: GAE(1)
            q_a = jax.lax.stop_gradient(flat(gae(delta, ends, cfg.gamma, 1.0)) + v)
        elif cfg.q_source == "oracle":        # the exact Q^pi_t and V^pi_t of this theta
            q_exact, v_exact = oracle_values(self.base, cfg, theta, sigma)
            x, t = obs, flat(batch["t"])
            q_a, baseline = q_exact(t, x, a), v_exact(t, x)
            if "branch_actions" in batch:
                q_branch = q_exact(t[:, None], x[:, None], flat(batch["branch_actions"]))
            if e.pathwise:
                dq_da = jax.vmap(jax.grad(lambda aa, tt, xx: q_exact(tt, xx, aa)))(a, t, x)
        weight = _normalised(q_a - (baseline if e.uses_baseline else 0.0),
                             cfg.normalize_advantage)                          # A_t, or G_t

        def signals(part, q_pairs, noise):
            if q_pairs is not None:  # MVD: each coordinate's Q+ - Q- scaled by its batch std
                pairs = q_pairs.reshape(n, 2, self.action_dim)
                scale = jnp.std(pairs[:, 0] - pairs[:, 1], axis=0, keepdims=True)
                scale = jnp.where(cfg.normalize_advantage, jnp.maximum(scale, NORM_EPS), 1.0)
                q_pairs = (pairs / scale[:, None]).reshape(n, -1)
            return jax.vmap(lambda w, qb, dq, m, aa, z: part.signal(
                est.Values(w, qb, dq, 0.0), m, sigma, aa, z))(
                    weight, q_pairs, dq_da, mu, a, noise)

        noise = flat(batch["noise"]) if "noise" in batch else None
        signal = signals(e.mean, None if q_branch is None else q_branch[:, :n_mean], noise)
        signal = signal * shared.actor_scale(cfg, sigma)
        direction = mu_vjp(signal / n)[0]                 # the batch-mean ascent direction
        new_theta, a_st = ascend(a_tx, cfg.actor_lr, theta, a_st, direction)
        if learn:  # log sigma along sigma * d/dsigma, floored at log sigma_final
            std_noise = flat(batch["std_noise"]) if "std_noise" in batch else None
            signal_sigma = signals(e.std, None if q_branch is None else q_branch[:, n_mean:],
                                   std_noise)
            log_sigma, s_st = ascend(a_tx, cfg.sigma_lr, log_sigma, s_st,
                                     sigma * jnp.mean(signal_sigma, axis=0))
            log_sigma = jnp.maximum(log_sigma, jnp.log(cfg.sigma_final))
        return Params(new_theta, new_eta, a_st, c_st, log_sigma, s_st), direction

    # --- an epoch -----------------------------------------------------------------------------
    def epoch(self, cfg, run_key, carry: Carry, i):
        """for i in epochs: probe at the envs' states; ceil(L / T) rollouts and updates;
        evaluate the policy."""
        start = carry.params
        nets = shared.nets(self, cfg)
        txs = shared.optimisers(cfg)
        learn = learns_sigma(cfg)
        sigma_of = lambda ls: jnp.exp(ls) if learn else jnp.broadcast_to(  # noqa: E731
            jnp.asarray(scheduled_sigma(cfg, i), jnp.float32), ls.shape)
        sigma = sigma_of(start.log_sigma)
        k_probe, k_updates, k_eval = jax.random.split(jax.random.fold_in(run_key, i), 3)
        theta, eta = start.theta, start.eta
        probing = shared.probes_variance(cfg)
        if probing:
            probe = jax.vmap(lambda s, k: shared.probe(self, cfg, nets, theta, eta, s, sigma,
                                                       k))(
                carry.envs.states, jax.random.split(k_probe, cfg.num_envs))
            var, sigma_var, extra = jax.tree.map(lambda x: jnp.mean(x, axis=0), probe)

        def one_update(c, u):
            params, envs, first_direction, batch = c
            sigma = sigma_of(params.log_sigma)
            (states, t_env, ep_ret, ended_sum, ended_count), batch = self.rollout(
                cfg, nets, params.theta, params.eta, sigma, tuple(envs) + (zero, zero),
                jax.random.fold_in(k_updates, u), batch)
            params, direction = self.update(cfg, nets, txs, params, sigma, batch)
            if first_direction is not None:
                first_direction = jax.tree.map(lambda f, d: jnp.where(u == 0, d, f),
                                               first_direction, direction)
            return (params, Envs(states, t_env, ep_ret), first_direction, batch), (ended_sum,
                                                                                   ended_count)

        zero = jnp.zeros((), jnp.float32)
        first = jax.tree.map(jnp.zeros_like, theta) if self.truth else None
        envs0 = carry.envs
        batch = self.empty_batch(cfg, nets, theta, eta, sigma, envs0.states, envs0.t_env, k_updates)
        (params, envs, first, _), (ended_sum, ended_count) = jax.lax.scan(
            one_update, (start, carry.envs, first, batch), jnp.arange(self.updates))
        ret = jnp.sum(ended_sum) / jnp.maximum(jnp.sum(ended_count), 1.0)
        theta, eta, log_sigma = params.theta, params.eta, params.log_sigma
        eval_ret, _ = shared.evaluate(self, nets[0].apply, theta, k_eval)
        out = dict(returns=ret, eval_returns=eval_ret, finite=within_bound(ret, theta, eta),
                   sigma=shared.shape_action(self, sigma))
        if probing:
            out.update(grad_variance=jnp.sum(var), grad_variance_per_action=var, **extra)
        if self.truth:  # against the truth at the epoch's starting theta and sigma
            out["grad_cosine"] = diagnostics.cosine_similarity(
                first, shared.true_gradient(self, cfg, start.theta, sigma))
            out.update(shared.true_returns(self, cfg, start.theta, sigma))
        if learn:
            out.update(finite=out["finite"] & within_bound(log_sigma))
            if probing:
                out["sigma_grad_variance"] = jnp.sum(sigma_var)
        return Carry(params, envs), out


__all__ = ["A2C", "Carry", "Envs", "gae", "next_values", "updates_per_epoch",
           "branch_actions_per_step", "horizon", "env_steps_per_update", "env_steps_per_epoch",
           "epochs_for_budget", "oracle_values"]
