"""On-policy actor-critic with SF or MVD actor gradients: the paper's Algorithms 1 and 2.

Policy pi(a|s) = N(mu = theta . phi(s), sigma^2), critic V(s) = eta . phi(s), phi the RBF
features (`jaxmvd.features`). `train(cfg, key)` is one jitted computation: every run (seed x
repeat) is a `vmap` lane, epochs and the steps of an episode are `lax.scan`s, and the MVD's + and
- branch transitions are one vmapped `env.step` from the same state.

The trainer sees the environment only through brax's `Env` interface (`reset`, `step`,
`action_size`) plus what the env says of itself: `observation_low` / `observation_high` (the RBF
scaling) and `max_episode_steps` (the default episode length); `reset_to` is not needed, since a
brax `State` is a value and stepping it twice is branching.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxmvd import estimators as est
from jaxmvd.config import MAX_WEIGHT_BYTES, Config
from jaxmvd.features import RBF
from jaxmvd.stats import per_unit, t_ci95


# ----------------------------------------------------------------------------------------------
# Result
# ----------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Result:
    """What `train` returns. Arrays are NumPy, indexed (seed, repeat, epoch).

    returns: the training episode's summed reward. eval_returns: one episode with the mean
    action after each epoch ("Evaluate policy"). grad_variance: the variance of
    `cfg.grad_variance_samples` actor-gradient estimates dJ/dmu at the epoch's first state, with
    nothing updated (Figures 2 and 4; the estimate is the actor's signal as the update uses it,
    so with mvd_constant=False it is Q+ - Q-, as the authors' code logs).
    diverged_epoch: (seed, repeat) -> first epoch with a NaN or inf in the weights or the
    return, -1 if none. actor_weights, critic_weights: final theta and eta, (seed, repeat, F).
    timings: compile_seconds, run_seconds (wall), cpu_seconds (process CPU while running).
    """

    config: Config
    returns: np.ndarray
    eval_returns: np.ndarray
    grad_variance: np.ndarray
    actor_weights: np.ndarray
    critic_weights: np.ndarray
    diverged_epoch: np.ndarray
    timings: dict
    env_info: dict

    @property
    def diverged(self) -> bool:
        return bool(np.any(self.diverged_epoch >= 0))

    def diverged_runs(self) -> list[dict]:
        seeds, repeats = np.nonzero(self.diverged_epoch >= 0)
        return [dict(seed=int(s), repeat=int(r), epoch=int(self.diverged_epoch[s, r]))
                for s, r in zip(seeds, repeats)]

    def summary(self, last: int = 100) -> dict:
        """Table 2's figure: the mean return of the last `last` epochs, +- 95% CI over seeds."""
        ok = self.diverged_epoch < 0
        window = self.returns[..., -min(last, self.returns.shape[-1]):].mean(axis=-1)
        units = per_unit(window[..., None], ok)[..., 0]
        mean, half = t_ci95(units)
        epochs = self.config.epochs
        runs = self.config.num_runs
        out = dict(
            env=self.config.env, estimator=self.config.estimator,
            reward_mean=float(mean), reward_ci95=float(half), last_epochs=int(min(last, epochs)),
            ci_units="seeds" if self.config.num_seeds > 1 else "repeats",
            num_runs=runs, diverged_runs=self.diverged_runs(),
            compile_seconds=self.timings["compile_seconds"],
            wall_seconds=self.timings["run_seconds"],
            cpu_seconds=self.timings["cpu_seconds"],
            cpu_seconds_per_epoch=self.timings["cpu_seconds"] / epochs,
            cpu_seconds_per_run_epoch=self.timings["cpu_seconds"] / (epochs * runs),
            grad_variance_median=float(np.nanmedian(np.where(ok[..., None], self.grad_variance,
                                                             np.nan))) if ok.any() else math.nan,
        )
        return out


# ----------------------------------------------------------------------------------------------
# Set-up: what the env says of itself, and checks that run before anything is compiled
# ----------------------------------------------------------------------------------------------
def _env_spec(env, cfg: Config):
    base = getattr(env, "unwrapped", env)
    if env.action_size != 1:
        raise ValueError(f"env action_size={env.action_size}; the Gaussian policy here needs 1")
    low = getattr(base, "observation_low", None)
    high = getattr(base, "observation_high", None)
    if low is None or high is None:
        raise ValueError(f"env {type(base).__name__} has no observation_low/observation_high; "
                         "the RBF features need finite observation bounds")
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    if low.ndim != 1 or low.shape != high.shape or not np.all(np.isfinite(low) & np.isfinite(high)
                                                              & (high > low)):
        raise ValueError(f"observation bounds low={low.tolist()} high={high.tolist()} must be "
                         "finite vectors with high > low")
    length = cfg.episode_length
    if length is None:
        length = getattr(base, "max_episode_steps", None)
        if length is None:
            raise ValueError(f"env {type(base).__name__} has no max_episode_steps; "
                             "set episode_length")
    features = cfg.rbf_per_dim ** len(low)
    weight_bytes = 2 * 4 * features * cfg.num_runs
    if weight_bytes > MAX_WEIGHT_BYTES:
        raise ValueError(f"rbf_per_dim={cfg.rbf_per_dim} gives {features} features per weight "
                         f"vector ({weight_bytes / 2**30:.1f} GiB for {cfg.num_runs} runs); "
                         f"at most {MAX_WEIGHT_BYTES / 2**30:.0f} GiB is allowed")
    return low, high, int(length)


def _sigma(cfg: Config, epoch):
    """The policy's std at `epoch`: sigma (or sigma^2) linear from sigma_init to sigma_final."""
    frac = epoch / max(cfg.epochs - 1, 1)
    if cfg.sigma_schedule == "std":
        return cfg.sigma_init + (cfg.sigma_final - cfg.sigma_init) * frac
    return jnp.sqrt(cfg.sigma_init**2 + (cfg.sigma_final**2 - cfg.sigma_init**2) * frac)


def _ascend(params, direction, lr, max_grad_norm):
    """params + lr * direction, through optax (SGD, optionally clipped to a global norm)."""
    parts = [] if max_grad_norm is None else [optax.clip_by_global_norm(max_grad_norm)]
    opt = optax.chain(*parts, optax.sgd(lr))
    updates, _ = opt.update(-direction, opt.init(params), params)
    return optax.apply_updates(params, updates)


def _root_key(key):
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return key
    return jax.random.wrap_key_data(key)


# ----------------------------------------------------------------------------------------------
# One run: Algorithms 1 and 2
# ----------------------------------------------------------------------------------------------
class _Run:
    """The per-run computation, closed over the static set-up (env, features, sizes)."""

    def __init__(self, cfg: Config, env):
        self.env = env
        self.low, self.high, self.length = _env_spec(env, cfg)

    def rbf(self, cfg):
        return RBF(self.low, self.high, cfg.rbf_per_dim, cfg.rbf_width)

    def continuation(self, cfg, done, t):
        """1 where V(s') bootstraps: 0 at a true termination, and at the time limit unless
        bootstrap_on_truncation."""
        keep = 1.0 - done
        if not cfg.bootstrap_on_truncation:
            keep = keep * (t < self.length - 1)
        return keep

    def q_hat(self, cfg, rbf, eta, state, t):
        """a -> (Q(s_t, a) = r + gamma V_eta(s'), next State): one env step plus bootstrap."""
        def q(a):
            nxt = self.env.step(state, jnp.reshape(a, (1,)))
            v_next = rbf.dot(eta, rbf.factors(nxt.obs))
            return nxt.reward + cfg.gamma * self.continuation(cfg, nxt.done, t) * v_next, nxt
        return q

    def actor_scale(self, cfg, sigma):
        """1, or 1/c for MVD when mvd_constant=False (the authors' code omits c)."""
        if cfg.estimator in est.MVD_KINDS and not cfg.mvd_constant:
            return 1.0 / est.mvd_constant(sigma)
        return 1.0

    def step(self, cfg, rbf, sigma, key, carry, t):
        """One time step of Algorithm 1 (sf*) or Algorithm 2 (mvd*), or the pathwise variant."""
        theta, eta, state, g, alive, ret = carry
        k_act, k_mvd = jax.random.split(jax.random.fold_in(key, t))
        mu = rbf.dot(theta, g)
        v = rbf.dot(eta, g)

        # Sample action a_t from pi, execute it in env, observe s_{t+1}, r_{t+1}.
        a = est.gaussian_action(mu, sigma, k_act)
        q_old = self.q_hat(cfg, rbf, eta, state, t)
        q, nxt = q_old(a)                       # Q(s_t, a_t) = r_{t+1} + gamma V(s_{t+1})
        delta = q - v                           # TD error

        # Critic update: eta <- eta + eps delta grad_eta V(s_t),  grad_eta V(s_t) = phi(s_t).
        phi = rbf.outer(g)
        eta_next = _ascend(eta, alive * delta * phi, cfg.critic_lr, cfg.max_grad_norm)

        # Actor update: theta <- theta + eps [d/dmu Q-estimate] grad_theta g(s_t, theta).
        kind = cfg.estimator
        if kind in est.SF_KINDS:                # Algorithm 1: (Q - V(s)) (a - mu) / sigma^2
            signal = est.score_function(q, a, mu, sigma, v if kind == "sf" else 0.0)
        else:
            q_branch = self.q_hat(cfg, rbf, eta_next if cfg.critic_first else eta, state, t)
            if kind in est.MVD_KINDS:           # Algorithm 2
                # Compute a+, a- with a common random number; observe s+-, r+- from s_t.
                a_pm = est.mvd_actions(mu, sigma, k_mvd, coupled=(kind == "mvd"))
                q_pm, _ = jax.vmap(q_branch)(a_pm)  # Q^+-(s_t, a+-) = r+- + gamma V(s+-)
                signal = est.measure_valued(q_pm[0], q_pm[1], sigma)  # c (Q+ - Q-)
            else:                               # pathwise: dQ/da at a_t
                signal = jax.grad(lambda x: q_branch(x)[0])(a)
        signal = signal * self.actor_scale(cfg, sigma)
        theta_next = _ascend(theta, alive * signal * phi, cfg.actor_lr, cfg.max_grad_norm)

        ret = ret + alive * nxt.reward
        alive = alive * (1.0 - nxt.done)        # a terminated episode stops learning
        return (theta_next, eta_next, nxt, rbf.factors(nxt.obs), alive, ret), None

    def probe(self, cfg, rbf, theta, eta, state, sigma, key):
        """Variance of grad_variance_samples estimates of dJ/dmu at `state`, nothing updated."""
        g = rbf.factors(state.obs)
        mu, v = rbf.dot(theta, g), rbf.dot(eta, g)
        q = self.q_hat(cfg, rbf, eta, state, 0)
        keys = jax.random.split(key, cfg.grad_variance_samples)
        draws = jax.vmap(lambda k: est.gaussian_mean_grad(
            cfg.estimator, lambda a: q(a)[0], mu, sigma, k, baseline=v))(keys)
        return jnp.var(draws * self.actor_scale(cfg, sigma), ddof=1)

    def evaluate(self, cfg, rbf, theta, key):
        """One episode with the mean action mu(s) (Algorithm 1/2: "Evaluate policy")."""
        def body(carry, _):
            state, alive, ret = carry
            nxt = self.env.step(state, jnp.reshape(rbf.dot(theta, rbf.factors(state.obs)), (1,)))
            return (nxt, alive * (1.0 - nxt.done), ret + alive * nxt.reward), None
        zero = jnp.zeros((), jnp.float32)
        (_, _, ret), _ = jax.lax.scan(body, (self.env.reset(key), zero + 1.0, zero), None,
                                      length=self.length)
        return ret

    def epoch(self, cfg, run_key, carry, i):
        """for i in epochs: initialise s_0; run the episode; evaluate the policy."""
        theta, eta = carry
        rbf = self.rbf(cfg)
        sigma = _sigma(cfg, i)
        k_reset, k_probe, k_steps, k_eval = jax.random.split(jax.random.fold_in(run_key, i), 4)
        state = self.env.reset(k_reset)
        grad_var = self.probe(cfg, rbf, theta, eta, state, sigma, k_probe)
        zero = jnp.zeros((), jnp.float32)
        init = (theta, eta, state, rbf.factors(state.obs), zero + 1.0, zero)
        step = lambda c, t: self.step(cfg, rbf, sigma, k_steps, c, t)  # noqa: E731
        (theta, eta, *_, ret), _ = jax.lax.scan(step, init, jnp.arange(self.length))
        eval_ret = self.evaluate(cfg, rbf, theta, k_eval)
        finite = jnp.isfinite(ret) & jnp.all(jnp.isfinite(theta)) & jnp.all(jnp.isfinite(eta))
        return (theta, eta), (ret, eval_ret, grad_var, finite)

    def chunk(self, cfg, run_keys, theta, eta, epoch_ids):
        """Epochs `epoch_ids` for every run (the leading axis of run_keys, theta and eta)."""
        def one(run_key, th, et):
            return jax.lax.scan(lambda c, i: self.epoch(cfg, run_key, c, i), (th, et), epoch_ids)
        return jax.vmap(one)(run_keys, theta, eta)


# ----------------------------------------------------------------------------------------------
# train(cfg, key)
# ----------------------------------------------------------------------------------------------
def run_keys(key, num_seeds: int, num_repeats: int):
    """The key of run (seed, repeat) is fold_in(fold_in(key, seed), repeat), flattened."""
    root = _root_key(key)
    per_seed = jax.vmap(lambda s: jax.random.fold_in(root, s))(jnp.arange(num_seeds))
    keys = jax.vmap(lambda k: jax.vmap(lambda r: jax.random.fold_in(k, r))(
        jnp.arange(num_repeats)))(per_seed)
    return keys.reshape(num_seeds * num_repeats)


def train(cfg: Config, key, *, env=None, chunk_epochs: Optional[int] = None,
          callback: Optional[Callable[[dict], Any]] = None) -> Result:
    """Train cfg.num_seeds x cfg.num_repeats independent runs of AC-SF / AC-MVD.

    key: a `jax.random.key` or legacy `PRNGKey`. env: any brax `Env` with action_size 1 and
    observation bounds (default `envs.make(cfg.env)`). chunk_epochs: run the epochs in jitted
    chunks of this size (the results do not depend on it), calling `callback(progress)` after
    each with epochs_done, epochs, mean_return (latest epoch, over runs) and elapsed seconds.
    """
    cfg.validate()
    if env is None:
        import envs
        env = envs.make(cfg.env)
    runner = _Run(cfg, env)
    chunk = cfg.epochs if chunk_epochs is None else int(chunk_epochs)
    if chunk < 1:
        raise ValueError(f"chunk_epochs={chunk_epochs!r} must be an integer >= 1")
    chunk = min(chunk, cfg.epochs)

    n = cfg.num_runs
    shape = (cfg.rbf_per_dim,) * len(runner.low)
    keys = run_keys(key, cfg.num_seeds, cfg.num_repeats)
    theta = jnp.zeros((n,) + shape, jnp.float32)   # actor and critic weights start at zero
    eta = jnp.zeros((n,) + shape, jnp.float32)

    fn = jax.jit(runner.chunk)
    compiled, compile_s = {}, 0.0
    outs, done, wall, cpu = [], 0, 0.0, 0.0
    while done < cfg.epochs:
        size = min(chunk, cfg.epochs - done)
        ids = jnp.arange(done, done + size)
        if size not in compiled:
            t0 = time.perf_counter()
            compiled[size] = fn.lower(cfg, keys, theta, eta, ids).compile()
            compile_s += time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        (theta, eta), out = compiled[size](cfg, keys, theta, eta, ids)
        out = jax.tree.map(np.asarray, jax.block_until_ready(out))
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        outs.append(out)
        done += size
        if callback is not None:
            callback(dict(epochs_done=done, epochs=cfg.epochs, elapsed=wall + compile_s,
                          mean_return=float(np.nanmean(out[0][:, -1]))))

    ret, eval_ret, grad_var, finite = (np.concatenate(x, axis=1) for x in zip(*outs))
    s, r = cfg.num_seeds, cfg.num_repeats
    bad = ~finite
    diverged = np.where(bad.any(axis=1), bad.argmax(axis=1), -1).reshape(s, r)
    base = getattr(env, "unwrapped", env)
    return Result(
        config=cfg,
        returns=ret.reshape(s, r, -1), eval_returns=eval_ret.reshape(s, r, -1),
        grad_variance=grad_var.reshape(s, r, -1),
        actor_weights=np.asarray(theta).reshape(s, r, -1),
        critic_weights=np.asarray(eta).reshape(s, r, -1),
        diverged_epoch=diverged,
        timings=dict(compile_seconds=compile_s, run_seconds=wall, cpu_seconds=cpu),
        env_info=dict(name=type(base).__name__, episode_length=runner.length,
                      observation_low=runner.low.tolist(), observation_high=runner.high.tolist(),
                      num_features=int(np.prod(shape))),
    )
