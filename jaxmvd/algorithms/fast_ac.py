"""The paper's actor-critic (`algorithm="ac"`), its factorised fast path: Algorithms 1 and 2.

Policy pi(a|s) = N(mu = theta . phi(s), sigma^2), critic V(s) = eta . phi(s), phi the RBF
features (`jaxmvd.features`), one action, SGD. `FastAC` is the per-run program the executor
(`jaxmvd.trainer`) vmaps over runs and scans over epochs: an episode is a `lax.while_loop` over
blocks of BLOCK steps (a `lax.scan` each), which stops once every lane's episode has terminated;
the executed action and the MVD's branch actions (+ and - for the mean, and M and N for a learned
std) are one vmapped `env.step` from the same state (with mvd_branch_state "next", the authors'
code, the branches are a second one from the executed step's next state); a step's rank-one
updates are buffered (`BufferedWeights`) and written into the weights once per block.

Parametrisations other than rbf, optimisers other than sgd and several actions take the general
form of the same algorithm (`jaxmvd.algorithms.general_ac.GeneralAC`), which `tests/
test_general.py` checks equal to this one on the paper's settings.
"""
from __future__ import annotations

import copy
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxmvd import diagnostics
from jaxmvd import estimators as est
from jaxmvd.algorithms.base import Runner
from jaxmvd.algorithms.shared import actor_scale, evaluate, probes_variance
from jaxmvd.buffered import BufferedWeights
from jaxmvd.features import RBF
from jaxmvd.result import within_bound
from jaxmvd.schedule import learns_sigma, sigma as scheduled_sigma

# The weight tensors' last axis is zero-padded to a multiple of LANE floats (see features.py).
LANE = 8
# Steps whose rank-one updates are buffered before they are written into the weights.
BLOCK = 8
# Index of the actor's (theta) and the critic's (eta) weights in the BufferedWeights.
ACTOR, CRITIC = 0, 1


def _step_size(lr, signal, phi_norm, max_grad_norm):
    """The coefficient c of the SGD ascent step w <- w + c phi(s) for the gradient signal phi(s).

    Every update here is rank one, so optax's `clip_by_global_norm(max_grad_norm)` followed by
    `sgd(lr)` reduces to this closed form: the gradient's norm is |signal| ||phi(s)||, and
    ||phi(s)|| comes from the factors (a test checks it against optax on the dense gradient).
    """
    if max_grad_norm is None:
        return lr * signal
    norm = jnp.abs(signal) * phi_norm
    return lr * jnp.where(norm < max_grad_norm, signal,
                          signal * max_grad_norm / jnp.maximum(norm, 1e-30))


class Carry(NamedTuple):
    """What an epoch carries: the weights theta and eta (RBF layout, padded), log sigma (the
    learned parameter; passed through unused when sigma follows a schedule) and, under probe
    "mixed", the previous episode's last State (else None)."""
    theta: Any
    eta: Any
    log_sigma: Any
    last: Any = None


class StepCarry(NamedTuple):
    """What a step carries: theta and eta as one `BufferedWeights` w, the State s_t, its RBF
    factors g, mu = theta . phi(s_t), v = V_eta(s_t), sigma, alive (1 until the episode ends),
    the return so far and the steps taken."""
    w: Any
    state: Any
    g: Any
    mu: Any
    v: Any
    sigma: Any
    alive: Any
    ret: Any
    steps: Any


class BlockCarry(NamedTuple):
    """What the episode's loop over blocks carries: the block index b, the weights written
    after each block, and the step's carry without its buffer."""
    b: Any
    theta: Any
    eta: Any
    state: Any
    g: Any
    mu: Any
    v: Any
    sigma: Any
    alive: Any
    ret: Any
    steps: Any


class FastAC(Runner):
    """The paper's actor-critic on the fast path, closed over the static set-up (env, features,
    sizes)."""

    def lanes_per_group(self, cfg, devices):
        """1 on CPU devices where the env's episodes can end early (`terminates_early`; an env
        that does not say is taken to): a vmapped group's loop runs until its longest episode
        has ended (MountainCar: 31% of its lane-steps idle, `benchmarks/lane_use.py
        --vmapped`). On the CPU the episode's loop is one compiled kernel
        (`jaxmvd.backend.use_small_loop_kernels`) that steps a group's lanes one by one, so a
        group of one lane loses little and ends each episode at its own end (and its whole
        program can be one kernel: `grouped_chunk`). Else (Pendulum, and every GPU) the
        executor's groups. Measured: `benchmarks/lane_groups.py`."""
        if not all(d.platform == "cpu" for d in devices):
            return None
        return 1 if self.terminates_early() else None

    # The RBF values with no library call (`RBF.inline`) and the probe's draws one after the
    # other: set on a copy of the runner by `grouped_chunk` where a lane runs alone.
    inline_values = False

    def rbf(self, cfg):
        return RBF(self.low, self.high, cfg.rbf_per_dim, cfg.rbf_width, lane=LANE,
                   inline=self.inline_values)

    def grouped_chunk(self, groups, cfg, lane_values, run_keys, carry, epoch_ids):
        """`Runner.grouped_chunk`. Where each group is one lane on the CPU (MountainCar's,
        `lanes_per_group`) and the observation has at most 2 dimensions, a lane's program
        leaves no library call (an Eigen dot, a YNN fusion) anywhere in it: the RBF values
        inline (`RBF.inline`) and the probe's draws one after the other (`lax.map`; vmapped,
        their product went to YNN). XLA then compiles the lane's whole loop over the chunk's
        epochs into one kernel (`jaxmvd.backend.use_small_loop_kernels`), where each epoch's
        own work (reset, keys, probe, the episode's first values) ran as some 100 thunks
        beside the episode's kernel. A 3-dimensional observation (Pendulum's 15 x 15 x 16
        tensors) keeps the library calls: a Pendulum lane alone ran 2.3x (SF) and 11x (MVD)
        slower as one kernel. Measured: benchmarks/results/HISTORY.md."""
        runner = self
        if run_keys.shape[0] == groups and len(self.low) <= 2 and jax.default_backend() == "cpu":
            runner = copy.copy(self)
            runner.inline_values = True
        return super(FastAC, runner).grouped_chunk(groups, cfg, lane_values, run_keys, carry,
                                                   epoch_ids)

    def branch_continuation(self, cfg, done, t):
        """The continuation of a branch's V(s'+-). From s_t (mvd_branch_state "current") it is
        the executed step's. From s_{t+1} ("next", the authors' code) a branch bootstraps unless
        its own step terminates: the code's branch envs are fresh copies that never report the
        time limit (measured without effect beside noise, REFERENCE.md)."""
        if cfg.mvd_branch_state == "next":
            return 1.0 - done
        return self.continuation(cfg, done, t)

    def q_hat(self, cfg, rbf, value, state, t, continuation=None):
        """a -> Q(s_t, a) = r + gamma V(s'): one env step from `state` plus bootstrap, where
        value(g') = V(s') for the RBF factors g' of s' (continuation: default the executed
        step's, `self.continuation`)."""
        keep = continuation or self.continuation

        def q(a):
            nxt = self.env.step(state, jnp.reshape(a, (1,)))
            v_next = value(rbf.factors(nxt.obs))
            return nxt.reward + cfg.gamma * keep(cfg, nxt.done, t) * v_next
        return q

    def step(self, cfg, rbf, sigma, carry, xs):
        """One time step of Algorithm 1 (sf*) or Algorithm 2 (mvd*), or the pathwise variant.

        Carried: theta and eta as one `BufferedWeights` w (the step's rank-one updates go into
        buffer slot `slot`), the State s_t, its RBF factors g, mu = theta . phi(s_t),
        v = V_eta(s_t) and sigma. The executed action and the MVD's branch actions are one
        vmapped env.step from s_t. One kernel matrix, phi(x) . phi(s') for x the buffered states
        and s_t and s' the next states, serves every value this step needs: a value under the
        updated weights is the old value plus c phi(s_t) . phi(s').

        Learned sigma (sigma_schedule="learn"): after the critic and the actor's mean, the same
        step ascends log sigma with the same estimator, at the same a_t, mu(s_t) and sigma, from
        the same Q-hat (the MVD's M and N branches valued like its + and - ones, so critic_first
        applies to them too): d/dlog sigma = sigma d/dsigma, clipped, then sigma >= sigma_final.
        The new sigma acts from the next step on.
        """
        w, state, g, mu, v, sigma, alive, ret, steps = carry
        t, slot, eps, noise, std_noise = xs     # the step's random numbers (`step_draws`)
        alive = alive * (t < self.length)       # steps that pad the last block do nothing
        e, learn = est.get(cfg.estimator), learns_sigma(cfg)
        phi_norm = rbf.norm(g)                  # grad_theta g(s_t) = grad_eta V(s_t) = phi(s_t)

        # Sample action a_t from pi; for MVD also compute a+, a- with a common random number
        # (and, for a learned sigma, a_M = mu + sigma M, a_N = mu + sigma N).
        a, actions, n_mean = e.step_actions(mu, sigma, eps, noise, std_noise)
        branches = actions.shape[0] > 1             # static
        from_next = cfg.mvd_branch_state == "next"  # static: the authors' code, not Algorithm 2
        if branches and from_next:
            # mvd_branch_state "next": a_t from s_t, then the branches (still mu(s_t) +- sigma W,
            # and mu(s_t) + sigma M, N) from s_{t+1}: a second vmapped env.step.
            executed = self.env.step(state, actions[:1])
            stepped = jax.vmap(self.env.step, in_axes=(None, 0))(executed, actions[1:, None])
            nxt = jax.tree.map(lambda x, y: jnp.concatenate([x[None], y]), executed, stepped)
        else:
            # Execute them in env from s_t: observe s_{t+1}, r_{t+1} (and the branches' s', r).
            nxt = jax.vmap(self.env.step, in_axes=(None, 0))(state, actions[:, None])
        g_next = rbf.factors(nxt.obs)
        k_buf = rbf.kernel_columns(w.gt, g_next)        # phi(s_j) . phi(s'), s_j buffered
        k_next = rbf.kernel_columns(g[..., None], g_next)[0]  # phi(s_t) . phi(s') (next in)
        v_next = w.values(rbf, CRITIC, g_next, k_buf)  # V(s_{t+1}) (and V(s+-)), old critic
        keep = self.continuation(cfg, nxt.done, t)
        if branches and from_next:              # the branches' own continuation
            keep = jnp.concatenate([keep[:1], self.branch_continuation(cfg, nxt.done[1:], t)])
        q = nxt.reward + cfg.gamma * keep * v_next   # Q(s_t, a) = r + gamma V(s')
        delta = q[0] - v                        # TD error

        # Critic update: eta <- eta + eps delta grad_eta V(s_t).
        c_eta = _step_size(cfg.critic_lr, alive * delta, phi_norm, cfg.max_grad_norm)

        # Actor update: theta <- theta + eps [d/dmu Q-estimate] grad_theta g(s_t, theta):
        # SF (Algorithm 1) (Q - V(s)) (a - mu) / sigma^2, MVD (Algorithm 2) c (Q+ - Q-),
        # pathwise dQ/da at a_t (`jaxmvd.estimators`).
        branch_step = c_eta if cfg.critic_first else 0.0
        q_branch = q[1:] + cfg.gamma * keep[1:] * branch_step * k_next[1:]
        dq_da = None
        if e.pathwise:
            value = lambda gn: (w.values(rbf, CRITIC, gn[None])[0]  # noqa: E731
                                + branch_step * rbf.kernel(g, gn))
            origin = jax.tree.map(lambda x: x[0], nxt) if from_next else state  # s_{t+1} or s_t
            dq_da = jax.grad(self.q_hat(cfg, rbf, value, origin, t, self.branch_continuation))(a)
        baseline = v if e.uses_baseline else 0.0
        signal = e.mean.signal(est.Values(q[0], q_branch[:n_mean], dq_da, baseline),
                               mu, sigma, a, noise)
        if learn:                               # the same Q-hat's estimate of dQ/dsigma
            signal_sigma = e.std.signal(est.Values(q[0], q_branch[n_mean:], dq_da, baseline),
                                        mu, sigma, a, std_noise)
        signal = signal * actor_scale(cfg, sigma)
        c_theta = _step_size(cfg.actor_lr, alive * signal, phi_norm, cfg.max_grad_norm)
        if learn:  # log sigma <- max(log sigma + lr sigma dQ/dsigma, log sigma_final), as sigma e^c
            c_log_sigma = _step_size(cfg.sigma_lr, alive * sigma * signal_sigma, 1.0,
                                     cfg.max_grad_norm)
            sigma = jnp.maximum(sigma * jnp.exp(c_log_sigma), cfg.sigma_final)

        # theta . phi(s_{t+1}) and V(s_{t+1}) under the updated weights, for the next step.
        mu = w.values(rbf, ACTOR, g_next[:1], k_buf[:, :1])[0] + c_theta * k_next[0]
        v = v_next[0] + c_eta * k_next[0]
        w = w.add(slot, (c_theta, c_eta), g)    # theta += c_theta phi(s_t), eta += c_eta phi(s_t)
        nxt = jax.tree.map(lambda x: x[0], nxt)
        if cfg.probe == "mixed":  # static: keep the episode's last live state for the probe
            nxt = jax.tree.map(lambda n, s: jnp.where(alive > 0, n, s), nxt, state)
        ret = ret + alive * nxt.reward
        steps = steps + (alive > 0)
        alive = alive * (1.0 - nxt.done)        # a terminated episode stops learning
        return StepCarry(w, nxt, g_next[0], mu, v, sigma, alive, ret, steps), None

    def step_draws(self, cfg, key, t):
        """The random numbers of the steps t (an int array), leaves t.shape + ...: (t, t's slot in
        its block, eps, the mean MVD's noise, a learned sigma's). Step t's key is fold_in(key, t),
        split into the action's and the mean MVD's keys; a learned sigma's MVD draws (M, N) from
        fold_in(step key, 2), the next stream after them. A step's numbers depend on its t
        alone, so drawing them up front or block by block gives the same numbers."""
        k_step = jax.vmap(lambda i: jax.random.fold_in(key, i))(t)
        k_act, k_mvd = jnp.moveaxis(jax.vmap(jax.random.split)(k_step), 1, 0)
        eps = jax.vmap(est.normal_noise)(k_act)
        e = est.get(cfg.estimator)
        mean_noise = std_noise = None
        if e.mean.noise:
            mean_noise = jax.vmap(lambda k: e.mean.noise(k, ()))(k_mvd)
        if learns_sigma(cfg) and e.std.noise:
            std_noise = jax.vmap(lambda k: e.std.noise(jax.random.fold_in(k, 2), ()))(k_step)
        return t, t % BLOCK, eps, mean_noise, std_noise

    def draws_ahead(self) -> bool:
        """Whether an episode draws all its steps' numbers before its loop (`step_draws` over
        the whole length, one batch) rather than each block's at the block's start. Up front
        where every episode runs its whole length (Pendulum: one batch of 200 costs less than
        25 of 8); block by block where episodes can end early (`terminates_early`), so that
        the steps after an episode's end draw nothing (MountainCar's loop has 1000 steps, its
        episodes end at the goal). The same numbers either way (`tests/test_fast_draws.py`);
        measured: benchmarks/results/HISTORY.md."""
        return not self.terminates_early()

    def episode(self, cfg, rbf, sigma, theta, eta, state, key):
        """for t in episode length: the steps, in blocks of BLOCK whose updates are buffered,
        with the random numbers of `step_draws` (drawn up front or per block: `draws_ahead`).
        Returns theta, eta, sigma (changed only when learned), the episode's return, its last
        State and its steps."""
        blocks = -(-self.length // BLOCK)
        if self.draws_ahead():
            xs = jax.tree.map(lambda x: x.reshape((blocks, BLOCK) + x.shape[1:]),
                              self.step_draws(cfg, key, jnp.arange(blocks * BLOCK)))
            block_draws = lambda b: jax.tree.map(  # noqa: E731
                lambda x: jax.lax.dynamic_index_in_dim(x, b, keepdims=False), xs)
        else:
            block_draws = lambda b: self.step_draws(  # noqa: E731
                cfg, key, b * BLOCK + jnp.arange(BLOCK))

        def block(c: BlockCarry) -> BlockCarry:
            w = BufferedWeights.start((c.theta, c.eta), rbf, BLOCK)
            s, _ = jax.lax.scan(lambda sc, x: self.step(cfg, rbf, sigma, sc, x),
                                StepCarry(w, c.state, c.g, c.mu, c.v, c.sigma, c.alive, c.ret,
                                          c.steps),
                                block_draws(c.b))
            theta, eta = s.w.flush(rbf)
            return BlockCarry(c.b + 1, theta, eta, s.state, s.g, s.mu, s.v, s.sigma, s.alive,
                              s.ret, s.steps)

        def running(c: BlockCarry):             # stop once the episode has terminated
            return (c.b < blocks) & (c.alive > 0)

        zero = jnp.zeros((), jnp.float32)
        g = rbf.factors(state.obs)
        init = BlockCarry(0, theta, eta, state, g, rbf.dot(theta, g), rbf.dot(eta, g), sigma,
                          zero + 1.0, zero, jnp.zeros((), jnp.int32))
        end = jax.lax.while_loop(running, block, init)
        # end.state: the State the episode ended in (probe "mixed")
        return end.theta, end.eta, end.sigma, end.ret, end.state, end.steps

    def _each_draw(self, draw, keys):
        """draw(k) for each of the probe's keys: vmapped, or one after the other (`lax.map`)
        in an inline lane (`grouped_chunk`: vmapped, their product goes to YNN)."""
        return jax.lax.map(draw, keys) if self.inline_values else jax.vmap(draw)(keys)

    def probe(self, cfg, rbf, theta, eta, state, sigma, key, origin=None):
        """Variance (ddof=1) of grad_variance_samples estimates of dJ/dmu at `state`, nothing
        updated: mu and V(s) at `state`, Q(s, a) one env step from `origin` (default `state`;
        probe "mixed": the previous episode's last state, as the authors' code does). With a
        learned sigma also that of as many estimates of dJ/dsigma (keys from
        fold_in(key, grad_variance_samples), the stream after the mean's), else None. Third:
        the same draws' unbiased_grad_variance and grad_snr (`Result`)."""
        g = rbf.factors(state.obs)
        mu, v = rbf.dot(theta, g), rbf.dot(eta, g)
        origin = state if origin is None else origin
        q = self.q_hat(cfg, rbf, lambda gn: rbf.dot(eta, gn), origin, 0)
        n = cfg.grad_variance_samples
        keys = jax.random.split(key, n)
        draws = self._each_draw(lambda k: est.gaussian_mean_grad(
            cfg.estimator, q, mu, sigma, k, baseline=v), keys)   # unbiased dJ/dmu estimates
        mean_var = jnp.var(draws * actor_scale(cfg, sigma), ddof=1)
        # the unbiased estimates' variance (differs from mean_var by c^2 when the MVD's signal
        # leaves c out), and their SNR |mean| / std (the same for the signal: a scale)
        extra = dict(unbiased_grad_variance=jnp.var(draws, ddof=1),
                     grad_snr=diagnostics.snr(draws))
        if not learns_sigma(cfg):
            return mean_var, None, extra
        keys = jax.random.split(jax.random.fold_in(key, n), n)
        draws = self._each_draw(lambda k: est.gaussian_std_grad(
            cfg.estimator, q, mu, sigma, k, baseline=v), keys)
        return mean_var, jnp.var(draws, ddof=1), extra

    def feature_count(self, cfg):
        """The RBF features per weight vector (the Result's env_info)."""
        return self.rbf(cfg).num_features

    def weights(self, cfg, theta):
        """(N, F) NumPy: the lanes' weights without the padding."""
        return np.asarray(self.rbf(cfg).unpad(theta))

    def final_weights(self, carry: Carry):
        return carry.theta, carry.eta

    def initial_carry(self, cfg, log_sigma, run_keys) -> Carry:
        """The weights at zero, log sigma, and under probe "mixed" a placeholder for the last
        State (the first epoch uses its own s_0)."""
        theta = eta = np.zeros((len(run_keys),) + self.rbf(cfg).shape, np.float32)
        if cfg.probe == "mixed":
            return Carry(theta, eta, log_sigma, jax.vmap(self.env.reset)(run_keys))
        return Carry(theta, eta, log_sigma)

    def epoch(self, cfg, run_key, carry, i):
        """for i in epochs: initialise s_0; run the episode; evaluate the policy.

        carry: a `Carry` (`initial_carry`'s)."""
        theta, eta, log_sigma = carry.theta, carry.eta, carry.log_sigma
        rbf = self.rbf(cfg)
        learn = learns_sigma(cfg)
        sigma = jnp.exp(log_sigma) if learn else scheduled_sigma(cfg, i)
        k_reset, k_probe, k_steps, k_eval = jax.random.split(jax.random.fold_in(run_key, i), 4)
        state = self.env.reset(k_reset)
        origin = None                           # probe "frozen": the env stepped from s_0
        if cfg.probe == "mixed":                # from the previous episode's last state
            origin = jax.tree.map(lambda s0, s: jnp.where(i == 0, s0, s), state, carry.last)
        probing = probes_variance(cfg)
        if probing:
            grad_var, sigma_grad_var, probe_extra = self.probe(cfg, rbf, theta, eta, state,
                                                               sigma, k_probe, origin)
        theta, eta, sigma_end, ret, final, steps = self.episode(cfg, rbf, sigma, theta, eta,
                                                                state, k_steps)
        eval_ret, eval_steps = evaluate(   # Algorithm 1/2: "Evaluate policy" (mean action)
            self, lambda th, obs: jnp.reshape(rbf.dot(th, rbf.factors(obs)), (1,)), theta, k_eval)
        finite = within_bound(ret, theta, eta)
        # Named per-epoch outputs: each becomes a Result field of that name ("finite" becomes
        # diverged_epoch).
        out = dict(returns=ret, eval_returns=eval_ret, finite=finite,
                   sigma=jnp.asarray(sigma, jnp.float32), episode_length=steps,
                   eval_length=jnp.asarray(eval_steps, jnp.int32))
        if probing:
            out.update(grad_variance=grad_var, **probe_extra)
        if learn:
            log_sigma = jnp.log(sigma_end)
            out.update(finite=finite & within_bound(log_sigma))
            if probing:
                out["sigma_grad_variance"] = sigma_grad_var
        return Carry(theta, eta, log_sigma, final if cfg.probe == "mixed" else None), out


__all__ = ["FastAC", "Carry", "LANE", "BLOCK"]
