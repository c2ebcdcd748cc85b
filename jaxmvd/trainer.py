"""On-policy actor-critic with SF or MVD actor gradients: the paper's Algorithms 1 and 2.

Policy pi(a|s) = N(mu = theta . phi(s), sigma^2), critic V(s) = eta . phi(s), phi the RBF
features (`jaxmvd.features`). `train(cfg, key)` is one jitted computation: every run (seed x
repeat) is a `vmap` lane and the lanes are sharded over the devices; epochs are a `lax.scan`;
an episode is a `lax.while_loop` over blocks of BLOCK steps (a `lax.scan` each), which stops
once every lane's episode has terminated; the executed action and the MVD's + and - branch
actions are one vmapped `env.step` from the same state (with mvd_branch_state "next", the
authors' code, the branches are a second one from the executed step's next state).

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
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from jaxmvd import estimators as est
from jaxmvd.buffered import BufferedWeights
from jaxmvd.config import MAX_WEIGHT_BYTES, Config
from jaxmvd.features import RBF
from jaxmvd.stats import per_unit, t_ci95

# The weight tensors' last axis is zero-padded to a multiple of LANE floats (see features.py).
LANE = 8
# Steps whose rank-one updates are buffered before they are written into the weights.
BLOCK = 8
# Index of the actor's (theta) and the critic's (eta) weights in the BufferedWeights.
ACTOR, CRITIC = 0, 1


# ----------------------------------------------------------------------------------------------
# Result
# ----------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Result:
    """What `train` returns. Arrays are NumPy, indexed (seed, repeat, epoch).

    returns: the training episode's summed reward. eval_returns: one episode with the mean
    action after each epoch ("Evaluate policy"). grad_variance: the variance (ddof=1) of
    `cfg.grad_variance_samples` actor-gradient estimates dJ/dmu at the epoch's first state, with
    nothing updated (Figures 2 and 4; the estimate is the actor's signal as the update uses it,
    so with mvd_constant=False it is Q+ - Q-, as the authors' code logs; with probe "mixed" the
    env is stepped from the previous episode's last state, as the authors' code does).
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
    if not all(hasattr(env, name) for name in ("reset", "step", "action_size")):
        raise ValueError(f"env={type(env).__name__} is not a brax Env: it needs reset, step and "
                         "action_size")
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


def check(cfg: Config, env=None):
    """Every check `train` makes before compiling (config values, env interface, memory); returns
    the env. Raises ValueError with a one-line message naming the bad value."""
    if not isinstance(cfg, Config):
        raise TypeError(f"cfg must be a jaxmvd.Config, got {type(cfg).__name__}")
    cfg.validate()
    if env is None:
        import envs
        env = envs.make(cfg.env)
    _env_spec(env, cfg)
    return env


def _sigma(cfg: Config, epoch):
    """The policy's std at `epoch`: sigma (or sigma^2) linear from sigma_init to sigma_final."""
    frac = epoch / max(cfg.epochs - 1, 1)
    if cfg.sigma_schedule == "std":
        return cfg.sigma_init + (cfg.sigma_final - cfg.sigma_init) * frac
    return jnp.sqrt(cfg.sigma_init**2 + (cfg.sigma_final**2 - cfg.sigma_init**2) * frac)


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


def _root_key(key):
    """A typed key from a typed key, a legacy PRNGKey (uint32, shape (2,)) or an int seed."""
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        return jax.random.key(int(key))
    arr = key if isinstance(key, jax.Array) else np.asarray(key) if isinstance(
        key, (np.ndarray, list, tuple)) else None
    if arr is not None and jnp.issubdtype(arr.dtype, jax.dtypes.prng_key) and arr.shape == ():
        return arr
    if arr is not None and arr.dtype == np.uint32 and arr.shape == (2,):
        return jax.random.wrap_key_data(jnp.asarray(arr))
    raise ValueError(f"key={key!r} must be a jax.random.key(seed), a jax.random.PRNGKey(seed) "
                     "or an int seed")


# ----------------------------------------------------------------------------------------------
# One run: Algorithms 1 and 2
# ----------------------------------------------------------------------------------------------
class _Run:
    """The per-run computation, closed over the static set-up (env, features, sizes)."""

    def __init__(self, cfg: Config, env):
        self.env = env
        self.low, self.high, self.length = _env_spec(env, cfg)

    def rbf(self, cfg):
        return RBF(self.low, self.high, cfg.rbf_per_dim, cfg.rbf_width, lane=LANE)

    def continuation(self, cfg, done, t):
        """1 where V(s') bootstraps: 0 at a true termination, and at the time limit unless
        bootstrap_on_truncation."""
        keep = 1.0 - done
        if not cfg.bootstrap_on_truncation:
            keep = keep * (t < self.length - 1)
        return keep

    def branch_continuation(self, cfg, done, t):
        """The continuation of a branch's V(s'+-). From s_t (mvd_branch_state "current") it is
        the executed step's. From s_{t+1} ("next", the authors' code) a branch bootstraps unless
        its own step terminates: the code's branch envs are fresh copies that never report the
        time limit (measured without effect beside noise, REFERENCE.md)."""
        if cfg.mvd_branch_state == "next":
            return 1.0 - done
        return self.continuation(cfg, done, t)

    def actor_scale(self, cfg, sigma):
        """1, or 1/c for MVD when mvd_constant=False (the authors' code omits c)."""
        if cfg.estimator in est.MVD_KINDS and not cfg.mvd_constant:
            return 1.0 / est.mvd_constant(sigma)
        return 1.0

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
        buffer slot `slot`), the State s_t, its RBF factors g, mu = theta . phi(s_t) and
        v = V_eta(s_t). The executed action and the MVD's a+ and a- are one vmapped env.step
        from s_t. One kernel matrix, phi(x) . phi(s') for x the buffered states and s_t and s'
        the next states, serves every value this step needs: a value under the updated weights
        is the old value plus c phi(s_t) . phi(s').
        """
        w, state, g, mu, v, alive, ret = carry
        t, slot, eps, weib = xs                 # the step's random numbers, drawn up front
        alive = alive * (t < self.length)       # steps that pad the last block do nothing
        kind = cfg.estimator
        phi_norm = rbf.norm(g)                  # grad_theta g(s_t) = grad_eta V(s_t) = phi(s_t)

        # Sample action a_t from pi; for MVD also compute a+, a- with a common random number.
        a = est.gaussian_action(mu, sigma, eps)
        actions = a[None]
        if kind in est.MVD_KINDS:
            actions = jnp.concatenate([actions, est.mvd_actions(mu, sigma, weib)])
        from_next = cfg.mvd_branch_state == "next"  # static: the authors' code, not Algorithm 2
        if kind in est.MVD_KINDS and from_next:
            # mvd_branch_state "next": a_t from s_t, then a+ and a- (still mu(s_t) +- sigma W)
            # from s_{t+1}: a second vmapped env.step. Rows 0, 1, 2 as below.
            executed = self.env.step(state, actions[:1])
            branches = jax.vmap(self.env.step, in_axes=(None, 0))(executed, actions[1:, None])
            nxt = jax.tree.map(lambda x, y: jnp.concatenate([x[None], y]), executed, branches)
        else:
            # Execute them in env from s_t: observe s_{t+1}, r_{t+1} (and s+-, r+-).
            nxt = jax.vmap(self.env.step, in_axes=(None, 0))(state, actions[:, None])
        g_next = rbf.factors(nxt.obs)
        # The buffered states and, in the last row, s_t (next into the buffer).
        k_all = rbf.kernel_matrix(jnp.concatenate([w.g, g[None]]), g_next)
        k_buf, k_next = k_all[:-1], k_all[-1]   # phi(s_j) . phi(s'), phi(s_t) . phi(s')
        v_next = w.values(rbf, CRITIC, g_next, k_buf)  # V(s_{t+1}) (and V(s+-)), old critic
        keep = self.continuation(cfg, nxt.done, t)
        if kind in est.MVD_KINDS and from_next:   # the branches' own continuation
            keep = jnp.concatenate([keep[:1], self.branch_continuation(cfg, nxt.done[1:], t)])
        q = nxt.reward + cfg.gamma * keep * v_next   # Q(s_t, a) = r + gamma V(s')
        delta = q[0] - v                        # TD error

        # Critic update: eta <- eta + eps delta grad_eta V(s_t).
        c_eta = _step_size(cfg.critic_lr, alive * delta, phi_norm, cfg.max_grad_norm)

        # Actor update: theta <- theta + eps [d/dmu Q-estimate] grad_theta g(s_t, theta).
        branch_step = c_eta if cfg.critic_first else 0.0
        if kind in est.SF_KINDS:                # Algorithm 1: (Q - V(s)) (a - mu) / sigma^2
            signal = est.score_function(q[0], a, mu, sigma, v if kind == "sf" else 0.0)
        elif kind in est.MVD_KINDS:             # Algorithm 2: c (Q+ - Q-)
            q_pm = q[1:] + cfg.gamma * keep[1:] * branch_step * k_next[1:]
            signal = est.measure_valued(q_pm[0], q_pm[1], sigma)
        else:                                   # pathwise: dQ/da at a_t
            value = lambda gn: (w.values(rbf, CRITIC, gn[None])[0]  # noqa: E731
                                + branch_step * rbf.kernel(g, gn))
            origin = jax.tree.map(lambda x: x[0], nxt) if from_next else state  # s_{t+1} or s_t
            signal = jax.grad(self.q_hat(cfg, rbf, value, origin, t,
                                         self.branch_continuation))(a)
        signal = signal * self.actor_scale(cfg, sigma)
        c_theta = _step_size(cfg.actor_lr, alive * signal, phi_norm, cfg.max_grad_norm)

        # theta . phi(s_{t+1}) and V(s_{t+1}) under the updated weights, for the next step.
        mu = w.values(rbf, ACTOR, g_next[:1], k_buf[:, :1])[0] + c_theta * k_next[0]
        v = v_next[0] + c_eta * k_next[0]
        w = w.add(slot, (c_theta, c_eta), g)    # theta += c_theta phi(s_t), eta += c_eta phi(s_t)
        nxt = jax.tree.map(lambda x: x[0], nxt)
        if cfg.probe == "mixed":  # static: keep the episode's last live state for the probe
            nxt = jax.tree.map(lambda n, s: jnp.where(alive > 0, n, s), nxt, state)
        ret = ret + alive * nxt.reward
        alive = alive * (1.0 - nxt.done)        # a terminated episode stops learning
        return (w, nxt, g_next[0], mu, v, alive, ret), None

    def episode(self, cfg, rbf, sigma, theta, eta, state, key):
        """for t in episode length: the steps, in blocks of BLOCK whose updates are buffered."""
        blocks = -(-self.length // BLOCK)
        t = jnp.arange(blocks * BLOCK)
        k_act, k_mvd = jnp.moveaxis(jax.vmap(lambda i: jax.random.split(
            jax.random.fold_in(key, i)))(t), 1, 0)
        eps = jax.vmap(est.normal_noise)(k_act)
        w = jax.vmap(lambda k: est.weibull_noise(k, cfg.estimator != "mvd-uncoupled"))(k_mvd)
        xs = jax.tree.map(lambda x: x.reshape((blocks, BLOCK) + x.shape[1:]),
                          (t, t % BLOCK, eps, w))

        def block(carry):
            b, theta, eta, *rest = carry
            w = BufferedWeights.start((theta, eta), rbf, BLOCK)
            block_xs = jax.tree.map(lambda x: jax.lax.dynamic_index_in_dim(x, b, keepdims=False),
                                    xs)
            carry, _ = jax.lax.scan(lambda c, x: self.step(cfg, rbf, sigma, c, x),
                                    (w, *rest), block_xs)
            w, *rest = carry
            return (b + 1, *w.flush(rbf), *rest)

        def running(carry):                     # stop once the episode has terminated
            b, *_, alive, _ = carry
            return (b < blocks) & (alive > 0)

        zero = jnp.zeros((), jnp.float32)
        g = rbf.factors(state.obs)
        init = (0, theta, eta, state, g, rbf.dot(theta, g), rbf.dot(eta, g), zero + 1.0, zero)
        _, theta, eta, last, *_, ret = jax.lax.while_loop(running, block, init)
        return theta, eta, ret, last  # last: the State the episode ended in (probe "mixed")

    def probe(self, cfg, rbf, theta, eta, state, sigma, key, origin=None):
        """Variance (ddof=1) of grad_variance_samples estimates of dJ/dmu at `state`, nothing
        updated: mu and V(s) at `state`, Q(s, a) one env step from `origin` (default `state`;
        probe "mixed": the previous episode's last state, as the authors' code does)."""
        g = rbf.factors(state.obs)
        mu, v = rbf.dot(theta, g), rbf.dot(eta, g)
        origin = state if origin is None else origin
        q = self.q_hat(cfg, rbf, lambda gn: rbf.dot(eta, gn), origin, 0)
        keys = jax.random.split(key, cfg.grad_variance_samples)
        draws = jax.vmap(lambda k: est.gaussian_mean_grad(
            cfg.estimator, q, mu, sigma, k, baseline=v))(keys)
        return jnp.var(draws * self.actor_scale(cfg, sigma), ddof=1)

    def evaluate(self, cfg, rbf, theta, key):
        """One episode with the mean action mu(s) (Algorithm 1/2: "Evaluate policy")."""
        def body(carry):
            t, state, alive, ret = carry
            nxt = self.env.step(state, jnp.reshape(rbf.dot(theta, rbf.factors(state.obs)), (1,)))
            return t + 1, nxt, alive * (1.0 - nxt.done), ret + alive * nxt.reward
        zero = jnp.zeros((), jnp.float32)
        _, _, _, ret = jax.lax.while_loop(lambda c: (c[0] < self.length) & (c[2] > 0), body,
                                          (0, self.env.reset(key), zero + 1.0, zero))
        return ret

    def initial_carry(self, cfg, theta, eta, run_keys):
        """What `epoch` carries: (theta, eta), and under probe "mixed" the previous episode's
        last State (a placeholder before the first epoch, which uses its own s_0)."""
        if cfg.probe == "mixed":
            return theta, eta, jax.vmap(self.env.reset)(run_keys)
        return theta, eta

    def epoch(self, cfg, run_key, carry, i):
        """for i in epochs: initialise s_0; run the episode; evaluate the policy."""
        theta, eta, *last = carry               # last: [previous episode's last State] if mixed
        rbf = self.rbf(cfg)
        sigma = _sigma(cfg, i)
        k_reset, k_probe, k_steps, k_eval = jax.random.split(jax.random.fold_in(run_key, i), 4)
        state = self.env.reset(k_reset)
        origin = None                           # probe "frozen": the env stepped from s_0
        if cfg.probe == "mixed":                # from the previous episode's last state
            origin = jax.tree.map(lambda s0, s: jnp.where(i == 0, s0, s), state, last[0])
        grad_var = self.probe(cfg, rbf, theta, eta, state, sigma, k_probe, origin)
        theta, eta, ret, final = self.episode(cfg, rbf, sigma, theta, eta, state, k_steps)
        eval_ret = self.evaluate(cfg, rbf, theta, k_eval)
        finite = jnp.isfinite(ret) & jnp.all(jnp.isfinite(theta)) & jnp.all(jnp.isfinite(eta))
        carry = (theta, eta, final) if cfg.probe == "mixed" else (theta, eta)
        return carry, (ret, eval_ret, grad_var, finite)

    def chunk(self, cfg, run_keys, carry, epoch_ids):
        """Epochs `epoch_ids` for every run (the leading axis of run_keys and of every leaf of
        carry, `initial_carry`'s (theta, eta[, last State]))."""
        def one(run_key, c):
            return jax.lax.scan(lambda c, i: self.epoch(cfg, run_key, c, i), c, epoch_ids)
        return jax.vmap(one)(run_keys, carry)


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


def _runs_mesh(devices, n):
    """A 1-d mesh over the runs axis, and n rounded up to a multiple of the device count."""
    devices = list(jax.devices() if devices is None else devices)
    mesh = Mesh(np.array(devices), ("runs",))
    return mesh, -(-n // len(devices)) * len(devices)


def train(cfg: Config, key, *, env=None, chunk_epochs: Optional[int] = None,
          callback: Optional[Callable[[dict], Any]] = None, devices=None) -> Result:
    """Train cfg.num_seeds x cfg.num_repeats independent runs of AC-SF / AC-MVD.

    key: a `jax.random.key`, a legacy `PRNGKey` or an int seed. env: any brax `Env` with
    action_size 1 and observation bounds (default `envs.make(cfg.env)`). chunk_epochs: run the epochs in jitted
    chunks of this size (the results do not depend on it), calling `callback(progress)` after
    each with epochs_done, epochs, mean_return (latest epoch, over runs) and elapsed seconds.
    devices: the runs axis is sharded over these (default: all of `jax.devices()`); when the
    number of runs is not a multiple of their count, padding runs are computed and dropped.
    Results do not depend on the devices.
    """
    env = check(cfg, env)
    _root_key(key)
    if chunk_epochs is not None and (isinstance(chunk_epochs, bool) or not isinstance(
            chunk_epochs, (int, np.integer)) or chunk_epochs < 1):
        raise ValueError(f"chunk_epochs={chunk_epochs!r} must be an integer >= 1")
    if devices is not None and len(list(devices)) == 0:
        raise ValueError("devices=[] must name at least one device")
    runner = _Run(cfg, env)
    chunk = cfg.epochs if chunk_epochs is None else int(chunk_epochs)
    chunk = min(chunk, cfg.epochs)

    n = cfg.num_runs
    rbf = runner.rbf(cfg)
    mesh, n_pad = _runs_mesh(devices, n)
    runs, everywhere = NamedSharding(mesh, P("runs")), NamedSharding(mesh, P())
    keys = run_keys(key, cfg.num_seeds, cfg.num_repeats)
    if n_pad > n:  # padding runs: more keys from the same root, results dropped
        keys = jnp.concatenate([keys, jax.random.split(keys[-1], n_pad - n)])
    keys = jax.device_put(keys, runs)
    theta = jax.device_put(jnp.zeros((n_pad,) + rbf.shape, jnp.float32), runs)  # start at zero
    eta = jax.device_put(jnp.zeros((n_pad,) + rbf.shape, jnp.float32), runs)

    carry = jax.device_put(runner.initial_carry(cfg, theta, eta, keys), runs)

    # Runs are independent: each device runs its own share, with no communication.
    fn = jax.jit(jax.shard_map(runner.chunk, mesh=mesh, in_specs=(P(), P("runs"), P("runs"),
                                                                   P()),
                               out_specs=P("runs"), check_vma=False),
                 in_shardings=(everywhere, runs, runs, everywhere), out_shardings=runs)
    compiled, compile_s = {}, 0.0
    outs, done, wall, cpu = [], 0, 0.0, 0.0
    while done < cfg.epochs:
        size = min(chunk, cfg.epochs - done)
        ids = jnp.arange(done, done + size)
        if size not in compiled:
            t0 = time.perf_counter()
            compiled[size] = fn.lower(cfg, keys, carry, ids).compile()
            compile_s += time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        carry, out = compiled[size](cfg, keys, carry, ids)
        out = jax.tree.map(np.asarray, jax.block_until_ready(out))
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        outs.append(out)
        done += size
        if callback is not None:
            latest = out[0][:n, -1]
            finite = latest[np.isfinite(latest)]
            callback(dict(epochs_done=done, epochs=cfg.epochs, elapsed=wall + compile_s,
                          compile_seconds=compile_s, run_seconds=wall,
                          mean_return=float(finite.mean()) if finite.size else math.nan))

    ret, eval_ret, grad_var, finite = (np.concatenate(x, axis=1)[:n] for x in zip(*outs))
    theta, eta = carry[0][:n], carry[1][:n]
    s, r = cfg.num_seeds, cfg.num_repeats
    bad = ~finite
    diverged = np.where(bad.any(axis=1), bad.argmax(axis=1), -1).reshape(s, r)
    base = getattr(env, "unwrapped", env)
    return Result(
        config=cfg,
        returns=ret.reshape(s, r, -1), eval_returns=eval_ret.reshape(s, r, -1),
        grad_variance=grad_var.reshape(s, r, -1),
        actor_weights=np.asarray(rbf.unpad(theta)).reshape(s, r, -1),
        critic_weights=np.asarray(rbf.unpad(eta)).reshape(s, r, -1),
        diverged_epoch=diverged,
        timings=dict(compile_seconds=compile_s, run_seconds=wall, cpu_seconds=cpu),
        env_info=dict(name=type(base).__name__, episode_length=runner.length,
                      observation_low=runner.low.tolist(), observation_high=runner.high.tolist(),
                      num_features=rbf.num_features),
    )
