"""`train(cfg, key)`: the executor that runs every seed and repeat of an experiment as one jitted
computation, and the `Result` it returns.

The learning algorithms are per-run programs in `jaxmvd/algorithms/` (`make_runner` picks one):
the paper's actor-critic, Algorithms 1 and 2 (`algorithm="ac"`: the factorised fast path
`algorithms/ac.py` and its general form `algorithms/ac_general.py`), and the batched advantage
actor-critic (`algorithm="a2c"`, `algorithms/a2c.py`). A runner's interface to this module:
`initial_carry`, `grouped_chunk` (epochs for a group of lanes; each lane one run), `weights`,
`feature_count`, its env spec (`low`, `high`, `length`) and, for a2c, `env_steps_per_epoch`.
Every run (seed x repeat) is a `vmap` lane, and the lanes are sharded over the devices, each
device's share in groups of at most GROUP_LANES lanes (and, in a sweep, of one point's share of a
device) one after the other (a `lax.map`), so that a group's weights stay in the CPU's cache;
epochs are a `lax.scan`. A switch of estimator (`Config.switch_estimator`) runs as phases of the
chunk loop in `train`, each phase compiled with its own estimator (`_chunks`).

This module also holds what the algorithms share: the set-up checks that run before anything
compiles (`check`, `_env_spec`), sigma's schedule (`_sigma`), the divergence test
(`within_bound`). The algorithms see the environment only through brax's `Env` interface
(`reset`, `step`, `action_size`) plus what the env says of itself: `observation_low` /
`observation_high` (the RBF scaling) and `max_episode_steps` (the default episode length);
`reset_to` is not needed, since a brax `State` is a value and stepping it twice is branching.

`train` and `jaxmvd.sweep` run through one executor, `_execute`: lanes (runs, and for a sweep
points x runs with one Config leaf value per lane), placed on the devices by `_place_inputs`,
their outputs fetched by `_fetch_outputs`. Compiled executables are kept in `_COMPILED`, keyed
by what changes the program (static Config fields, env, lane count, groups, chunk size,
devices), so that a call differing only in leaf values compiles nothing.
"""
from __future__ import annotations

import collections
import dataclasses
import functools
import math
import time
import typing
import warnings
from typing import Any, Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from jaxmvd import distributed
from jaxmvd.config import MAX_WEIGHT_BYTES, Config
from jaxmvd.stats import per_unit, t_ci95

# A run has diverged once its return or any of its parameters is NaN, inf, or larger in magnitude
# than this (MountainCar SF at actor_lr 1e-3 reaches returns near -1e31 while staying finite).
DIVERGENCE_BOUND = 1e12


def within_bound(*arrays):
    """True where every entry of every array is finite and |x| <= DIVERGENCE_BOUND (a NaN fails
    the comparison): the one divergence test of every trainer path."""
    ok = jnp.bool_(True)
    for x in jax.tree.leaves(arrays):
        ok = ok & jnp.all(jnp.abs(x) <= DIVERGENCE_BOUND)
    return ok


# ----------------------------------------------------------------------------------------------
# Result
# ----------------------------------------------------------------------------------------------
# the gradient-truth diagnostics' Result fields (None where the env has no exact gradient)
TRUTH_FIELDS = ("grad_cosine", "grad_rel_error", "probe_cosine", "probe_rel_error",
                "grad_snr_norm")


@dataclasses.dataclass(frozen=True)
class Result:
    """What `train` returns. Arrays are NumPy, indexed (seed, repeat, epoch).

    returns: the training episode's summed reward. eval_returns: one episode with the mean
    action after each epoch ("Evaluate policy"). grad_variance: the variance (ddof=1) of
    `cfg.grad_variance_samples` actor-gradient estimates dJ/dmu at the epoch's first state, with
    nothing updated (Figures 2 and 4; the estimate is the actor's signal as the update uses it,
    so with mvd_constant=False it is Q+ - Q-, as the authors' code logs; with probe "mixed" the
    env is stepped from the previous episode's last state, as the authors' code does); after a
    switch, that of the estimator in use. sigma: the policy's std at the start of each epoch (the schedule's
    value, or the learned sigma). sigma_grad_variance: with sigma_schedule="learn", the variance
    of as many estimates of dJ/dsigma (`gaussian_std_grad`, the unbiased d/dsigma, not the
    log-sigma step) at the same state and Q-hat as grad_variance; None when sigma is not
    learned. grad_snr: the probe's signal-to-noise ratio |mean| / std (ddof=1) of the same
    estimates as grad_variance (`jaxmvd.diagnostics.snr`; a constant factor such as c leaves it
    unchanged). unbiased_grad_variance: the variance of those estimates as unbiased estimates of
    dJ/dmu, i.e. with c = 1/(sqrt(2 pi) sigma) applied even where the update's MVD signal leaves
    it out (mvd_constant=False: grad_variance is then this over c^2); equal to grad_variance
    otherwise. With D > 1 actions (the general path) grad_variance and sigma_grad_variance are
    summed over the action coordinates, grad_variance_per_action (seed, repeat, epoch, D) holds
    each coordinate's, and sigma is (seed, repeat, epoch, D); grad_variance_per_action is None
    on the fast path (where grad_snr is the norm ratio `diagnostics.snr_norm` over the D
    coordinates and unbiased_grad_variance their sum).
    Gradient truth (the general path's "linear" policy on an env with `exact_gradient`, e.g. the
    LQRs; None elsewhere; `jaxmvd.algorithms.ac_general`): per epoch, grad_cosine and grad_rel_error of the
    training episode's summed actor ascent direction against the true (dJ/dK, dJ/db) at the
    epoch's starting parameters and sigma; probe_cosine and probe_rel_error of the mean of
    grad_variance_samples whole-episode directions with nothing updated, grad_snr_norm their
    ||mean|| / sqrt(tr Cov). With algorithm "a2c" only grad_cosine is given: the cosine of the
    epoch's first update direction (`jaxmvd.algorithms.a2c`).
    env_steps: algorithm "a2c": the env steps of training up to the end of each epoch, branch
    steps included (seed, repeat, epoch; float64, exact); None for "ac".
    diverged_epoch: (seed, repeat) -> first epoch with a NaN, an inf or a value beyond
    DIVERGENCE_BOUND (|x| > 1e12) in the weights (and log sigma) or the return, -1 if none. actor_weights, critic_weights: final theta and eta, (seed, repeat, F).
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
    sigma: Optional[np.ndarray] = None
    sigma_grad_variance: Optional[np.ndarray] = None
    grad_variance_per_action: Optional[np.ndarray] = None
    grad_snr: Optional[np.ndarray] = None
    unbiased_grad_variance: Optional[np.ndarray] = None
    grad_cosine: Optional[np.ndarray] = None
    grad_rel_error: Optional[np.ndarray] = None
    probe_cosine: Optional[np.ndarray] = None
    probe_rel_error: Optional[np.ndarray] = None
    grad_snr_norm: Optional[np.ndarray] = None
    env_steps: Optional[np.ndarray] = None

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
        cfg = self.config
        out = dict(
            env=cfg.env, estimator=cfg.cell_name, switch_estimator=cfg.switch_estimator,
            switch_epoch=cfg.switch_epoch, sigma_schedule=cfg.sigma_schedule,
            reward_mean=float(mean), reward_ci95=float(half), last_epochs=int(min(last, epochs)),
            ci_units="seeds" if self.config.num_seeds > 1 else "repeats",
            num_runs=runs, diverged_runs=self.diverged_runs(),
            divergence_bound=DIVERGENCE_BOUND,
            compile_seconds=self.timings["compile_seconds"],
            wall_seconds=self.timings["run_seconds"],
            cpu_seconds=self.timings["cpu_seconds"],
            cpu_seconds_per_epoch=self.timings["cpu_seconds"] / epochs,
            cpu_seconds_per_run_epoch=self.timings["cpu_seconds"] / (epochs * runs),
            grad_variance_median=float(np.nanmedian(np.where(ok[..., None], self.grad_variance,
                                                             np.nan))) if ok.any() else math.nan,
        )
        for name in ("grad_snr", "unbiased_grad_variance") + TRUTH_FIELDS:
            if getattr(self, name) is not None:
                out[f"{name}_median"] = float(np.nanmedian(np.where(
                    ok[..., None], getattr(self, name), np.nan))) if ok.any() else math.nan
        if self.env_steps is not None:  # a2c: the training's env steps, branches included
            out.update(algorithm=cfg.algorithm, env_steps=int(self.env_steps[0, 0, -1]))
        if self.sigma_grad_variance is not None:  # sigma learned
            last_sigma = self.sigma[:, :, -1]   # (seed, repeat), or (..., D): their mean
            last_sigma = last_sigma.mean(axis=-1) if last_sigma.ndim == 3 else last_sigma
            final = per_unit(last_sigma[..., None], ok)[..., 0]
            out["sigma_last_epoch_mean"], out["sigma_last_epoch_ci95"] = map(float, t_ci95(final))
            out["sigma_grad_variance_median"] = float(np.nanmedian(np.where(
                ok[..., None], self.sigma_grad_variance, np.nan))) if ok.any() else math.nan
        return out


# ----------------------------------------------------------------------------------------------
# Set-up: what the env says of itself, and checks that run before anything is compiled
# ----------------------------------------------------------------------------------------------
class WeightMemoryError(ValueError):
    """A config whose runs' float32 weights (actor and critic) exceed the memory limit; its
    attributes say what sets the size (num_seeds, num_repeats, rbf_per_dim, obs_dim)."""

    def __init__(self, cfg: Config, obs_dim: int, limit: int):
        self.num_seeds, self.num_repeats = cfg.num_seeds, cfg.num_repeats
        self.rbf_per_dim, self.obs_dim, self.limit = cfg.rbf_per_dim, obs_dim, limit
        self.features = cfg.rbf_per_dim ** obs_dim
        self.bytes = 2 * 4 * self.features * cfg.num_runs
        super().__init__(
            f"the weights of num_seeds={cfg.num_seeds} x num_repeats={cfg.num_repeats} = "
            f"{cfg.num_runs} runs x {self.features} features (rbf_per_dim={cfg.rbf_per_dim} ** "
            f"{obs_dim} observation dims) x 2 (actor, critic) float32 take "
            f"{self.bytes / 2**30:.1f} GiB, more than max_weight_bytes={limit / 2**30:.3g} GiB")



def uses_general_path(cfg: Config, env) -> bool:
    """The general path (`jaxmvd.algorithms.ac_general`) for parametrisations other than rbf,
    optimisers other than sgd, more than one action, or algorithm a2c; else the factorised fast
    path (`jaxmvd.algorithms.ac._Run`)."""
    return cfg.general or int(env.action_size) != 1


def _episode_length(env, cfg: Config) -> int:
    """cfg.episode_length, else the env's own max_episode_steps (one-line error if neither)."""
    if cfg.episode_length is not None:
        return int(cfg.episode_length)
    base = getattr(env, "unwrapped", env)
    length = getattr(base, "max_episode_steps", None)
    if length is None:
        raise ValueError(f"env {type(base).__name__} has no max_episode_steps; "
                         "set episode_length")
    return int(length)


def _env_spec(env, cfg: Config, max_weight_bytes: int = MAX_WEIGHT_BYTES):
    base = getattr(env, "unwrapped", env)
    if not all(hasattr(env, name) for name in ("reset", "step", "action_size")):
        raise ValueError(f"env={type(env).__name__} is not a brax Env: it needs reset, step and "
                         "action_size")
    if uses_general_path(cfg, env):
        return _general_spec(env, cfg, max_weight_bytes)
    low = getattr(base, "observation_low", None)
    high = getattr(base, "observation_high", None)
    if low is None or high is None:
        raise ValueError(f"env {type(base).__name__} has no observation_low/observation_high; "
                         "the RBF features need finite observation bounds: use policy and "
                         "critic 'linear' or 'mlp' (--policy linear --critic linear)")
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    if low.ndim != 1 or low.shape != high.shape or not np.all(np.isfinite(low) & np.isfinite(high)
                                                              & (high > low)):
        raise ValueError(f"observation bounds low={low.tolist()} high={high.tolist()} must be "
                         "finite vectors with high > low")
    length = _episode_length(env, cfg)
    if weight_bytes(cfg, env) > max_weight_bytes:
        raise WeightMemoryError(cfg, len(low), max_weight_bytes)
    return low, high, int(length)


def _general_spec(env, cfg: Config, max_weight_bytes: int = MAX_WEIGHT_BYTES):
    """The general path's checks: bounds only where an rbf parametrisation needs them, the
    parameters (and optimiser states) of the chosen parametrisations within max_weight_bytes."""
    from jaxmvd import parametrisations
    base = getattr(env, "unwrapped", env)
    action_dim = int(env.action_size)
    if action_dim < 1:
        raise ValueError(f"env action_size={action_dim}; the Gaussian policy needs at least 1")
    obs_dim = getattr(env, "observation_size", None)
    if not isinstance(obs_dim, (int, np.integer)) or obs_dim < 1:
        raise ValueError(f"env {type(base).__name__} has observation_size={obs_dim!r}; the "
                         "general path needs a vector observation")
    if cfg.mvd_branch_state != "current":
        raise ValueError(f"mvd_branch_state={cfg.mvd_branch_state!r} is the fast path's only "
                         f"(policy=critic='rbf', sgd, one action); use 'current' with "
                         f"policy={cfg.policy!r}")
    low = getattr(base, "observation_low", None)
    high = getattr(base, "observation_high", None)
    if low is not None and high is not None:
        low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
        if low.shape != (obs_dim,) or high.shape != (obs_dim,) or not np.all(
                np.isfinite(low) & np.isfinite(high) & (high > low)):
            low = high = None
    else:
        low = high = None
    for what, name, out in (("policy", cfg.policy, action_dim), ("critic", cfg.critic, 1)):
        parametrisations.check(name, what, cfg, int(obs_dim), low, high)
    length = _episode_length(env, cfg)
    floats = _general_floats(cfg, env)
    weight_bytes = 4 * floats * cfg.num_runs
    if weight_bytes > max_weight_bytes:
        raise ValueError(f"policy={cfg.policy!r}, critic={cfg.critic!r} hold {floats} floats per "
                         f"run with their optimiser states ({weight_bytes / 2**30:.1f} GiB for "
                         f"{cfg.num_runs} runs); at most max_weight_bytes="
                         f"{max_weight_bytes / 2**30:.3g} GiB")
    return low, high, int(length)


def _general_floats(cfg: Config, env) -> int:
    """The floats of one run's parameters and optimiser states on the general path."""
    from jaxmvd import parametrisations
    from jaxmvd.algorithms.ac_general import STATE_PER_PARAM
    obs_dim, action_dim = int(env.observation_size), int(env.action_size)
    return sum(parametrisations.num_params(name, cfg, obs_dim, out) * (1 + STATE_PER_PARAM[opt])
               for name, out, opt in ((cfg.policy, action_dim, cfg.actor_optimizer),
                                      (cfg.critic, 1, cfg.critic_optimizer)))


def weight_bytes(cfg: Config, env) -> int:
    """The float32 weights (actor and critic, with the general path's optimiser states) of cfg's
    runs, as `check` counts them against max_weight_bytes."""
    if uses_general_path(cfg, env):
        return 4 * _general_floats(cfg, env) * cfg.num_runs
    base = getattr(env, "unwrapped", env)
    return 2 * 4 * cfg.rbf_per_dim ** len(np.asarray(base.observation_low)) * cfg.num_runs


def make_runner(cfg: Config, env):
    """The per-run program for cfg on env (`jaxmvd.algorithms.make_runner`)."""
    from jaxmvd import algorithms
    return algorithms.make_runner(cfg, env)


def check(cfg: Config, env=None, max_weight_bytes: int = MAX_WEIGHT_BYTES):
    """Every check `train` makes before compiling (config values, env interface, memory: the
    runs' weights within max_weight_bytes, else WeightMemoryError); returns the env. Raises
    ValueError with a one-line message naming the bad value."""
    if not isinstance(cfg, Config):
        raise TypeError(f"cfg must be a jaxmvd.Config, got {type(cfg).__name__}")
    cfg.validate()
    if isinstance(max_weight_bytes, bool) or not isinstance(max_weight_bytes, (int, np.integer)) \
            or max_weight_bytes < 1:
        raise ValueError(f"max_weight_bytes={max_weight_bytes!r} must be an integer >= 1")
    if env is None:
        import envs
        env = envs.make(cfg.env)
    _env_spec(env, cfg, max_weight_bytes)
    return env


def _learns_sigma(cfg: Config) -> bool:
    return cfg.sigma_schedule == "learn"


def _sigma(cfg: Config, epoch):
    """The policy's std at `epoch`: sigma (or sigma^2) linear from sigma_init to sigma_final
    (not used when sigma is learned)."""
    frac = epoch / max(cfg.epochs - 1, 1)
    if cfg.sigma_schedule == "std":
        return cfg.sigma_init + (cfg.sigma_final - cfg.sigma_init) * frac
    return jnp.sqrt(cfg.sigma_init**2 + (cfg.sigma_final**2 - cfg.sigma_init**2) * frac)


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
# train(cfg, key)
# ----------------------------------------------------------------------------------------------
def run_keys(key, num_seeds: int, num_repeats: int):
    """The key of run (seed, repeat) is fold_in(fold_in(key, seed), repeat), flattened."""
    return _run_keys(_root_key(key), num_seeds, num_repeats)


@functools.partial(jax.jit, static_argnums=(1, 2))
def _run_keys(root, num_seeds: int, num_repeats: int):
    # One jitted program: run op by op, the same keys took a dozen small compiles (about 0.5 s
    # of a fresh process's first train call; the keys are the same bits either way).
    per_seed = jax.vmap(lambda s: jax.random.fold_in(root, s))(jnp.arange(num_seeds))
    keys = jax.vmap(lambda k: jax.vmap(lambda r: jax.random.fold_in(k, r))(
        jnp.arange(num_repeats)))(per_seed)
    return keys.reshape(num_seeds * num_repeats)


# Inside each device's share the lanes run in groups of at most GROUP_LANES (`grouped_chunk`).
# Measured on 2 CPU cores, Pendulum MVD paper preset (see benchmarks/sweep.py).
GROUP_LANES = 32
# XLA's compiler options for programs on CPU devices. Region-based copy insertion drops the
# copies XLA's default inserts for loop-carried buffers (the training step's buffer of factors
# was copied twice a step): Pendulum MVD paper cell, 30 runs, thunks per training step 44 -> 36
# and per epoch and device 12 559 -> 10 683 (`python benchmarks/thunks.py`); the arithmetic is
# untouched, bit for bit (tests/test_compile_options.py).
CPU_COMPILER_OPTIONS = {"xla_cpu_copy_insertion_use_region_analysis": True}
# Compiled executables of this process, keyed by everything that changes the program; a call
# that differs only in leaf values (actor_lr, gamma, ...) reuses its entry. Oldest out first.
_COMPILED: "collections.OrderedDict" = collections.OrderedDict()
MAX_COMPILED = 64


def clear_compile_cache() -> None:
    """Forget this process's compiled executables (the next `train` or `sweep` compiles)."""
    _COMPILED.clear()


def _group_lanes(point_runs: int, num_devices: int) -> int:
    """The most lanes of a group: GROUP_LANES, or one point's share of a device where that is
    fewer (point_runs: cfg.num_runs, the lanes of one `train` call). A sweep's group is then the
    program `train` compiles for one of its points, so the sweep compiles as long as one `train`
    call does, at every size. Measured on 2 cores, Pendulum MVD paper preset, 5 points x 30 runs
    (interleaved repeats, medians): groups of 15 lanes (train's) compile in 2.4 s and run at
    0.241 ms per run-epoch, groups of 25 compile in 3.3 s and run at 0.231: larger groups pay
    their longer compile (0.9 s) back only beyond about 90 000 run-epochs (0.01 ms each)."""
    return max(1, min(GROUP_LANES, -(-point_runs // num_devices)))


def _lane_layout(n: int, point_runs: int, num_devices: int, group_lanes: Optional[int] = None):
    """(padded lanes, groups per device) of n lanes, points of point_runs lanes each: groups of
    one point's share of a device (`_group_lanes`) where that pads no more lanes than groups of
    at most GROUP_LANES do, else the latter (e.g. 2 points x 3 runs on 2 devices: 6 lanes in one
    group a device, not 8 in two). group_lanes: force groups of at most that many."""
    if group_lanes:
        return _layout(n, num_devices, group_lanes)
    plain = _layout(n, num_devices, GROUP_LANES)
    shaped = _layout(n, num_devices, _group_lanes(point_runs, num_devices))
    return shaped if shaped[0] <= plain[0] else plain


def _layout(n: int, num_devices: int, group_lanes: int = GROUP_LANES):
    """(padded lanes, groups per device): each device gets the same number of lanes, split into
    `groups` equal groups of at most group_lanes (one group, unpadded, when they fit)."""
    per_device = -(-n // num_devices)
    groups = -(-per_device // group_lanes)
    per_device = -(-per_device // groups) * groups
    return per_device * num_devices, groups


@functools.lru_cache(maxsize=None)
def _float_fields() -> frozenset:
    """The Config fields typed float (or Optional[float])."""
    hints = typing.get_type_hints(Config)
    return frozenset(name for name, hint in hints.items()
                     if hint is float or float in typing.get_args(hint))


def _canonical(name: str, x) -> np.ndarray:
    """A leaf value as a strongly typed NumPy value: float32 for a float field (an int given
    for it too), else JAX's canonical dtype of its own."""
    x = np.asarray(x)
    if name in _float_fields():
        return x.astype(np.float32)
    return x.astype(jax.dtypes.canonicalize_dtype(x.dtype))


def _leaf_args(cfg: Config) -> Config:
    """cfg with every leaf a strongly typed NumPy scalar (float32 for the float fields), so
    that Python floats and ints, NumPy float64s and float32s all meet the same compiled
    executable."""
    leaves = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)
              if not f.metadata.get("static") and getattr(cfg, f.name) is not None}
    return cfg.replace(**{name: _canonical(name, v) for name, v in leaves.items()})


def _env_key(env, spec):
    """What of the env changes the program: the env itself where it hashes (by value, as our
    envs do: their type and params; otherwise by identity, the object held by the cache), else
    its identity, and what the trainer reads from it (bounds and episode length)."""
    low, high, length = spec
    try:
        hash(env)
        ident = env
    except TypeError:
        ident = ("id", id(env))
    bounds = tuple(None if x is None else x.tobytes() for x in (low, high))
    return (ident,) + bounds + (length,)


def _host_value(x):
    """A NumPy copy of x, except typed PRNG keys (an env State may hold one, e.g. the LQR's
    noise key), which `_place_inputs` places as they are."""
    if jax.dtypes.issubdtype(getattr(x, "dtype", None), jax.dtypes.prng_key):
        return x
    return np.asarray(x)


def _place_inputs(mesh, *inputs):
    """Put the lanes' inputs on the devices: every (N, ...) array split along the runs axis.
    The values are host values every process computed identically; with several processes
    (`jaxmvd.distributed`) each process transfers only its own devices' shards."""
    runs = NamedSharding(mesh, P("runs"))
    return distributed.put_global(inputs, runs)


def _fetch_outputs(out):
    """The per-epoch outputs (sharded over the runs axis) as complete NumPy arrays on the host,
    on every process (with several processes an all-gather, with one `np.asarray`)."""
    return distributed.fetch(jax.block_until_ready(out))


_ONE_DEVICE_WARNED = False


def _warn_if_one_core(devices) -> None:
    """Once per process: JAX started with one CPU device on a multi-core machine."""
    global _ONE_DEVICE_WARNED
    if _ONE_DEVICE_WARNED or devices is not None:
        return
    from jaxmvd import backend
    message = backend.one_core_warning()
    if message:
        _ONE_DEVICE_WARNED = True
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def _compiler_options(devices) -> Optional[dict]:
    """CPU_COMPILER_OPTIONS for a program on CPU devices, else None (XLA's defaults)."""
    if CPU_COMPILER_OPTIONS and all(d.platform == "cpu" for d in devices):
        return dict(CPU_COMPILER_OPTIONS)
    return None


def _chunks(cfg: Config, chunk: int) -> list:
    """[(first epoch, number of epochs, Config)] of the jitted chunks: each phase of
    `cfg.phases()` (one, or two around a switch) cut into chunks of at most `chunk` epochs."""
    return [(start + i, min(chunk, size - i), phase)
            for start, size, phase in cfg.phases() for i in range(0, size, chunk)]


def _execute(cfg: Config, keys, env, runner, *, lane_values=None, devices=None,
             chunk: Optional[int] = None, callback=None, group_lanes: Optional[int] = None):
    """Run every lane of one program: the executor behind `train` and `sweep`.

    keys: (N,) run keys, one per lane. lane_values: Config leaf name -> (N,) values, one per lane
    (a sweep's points, cfg.num_runs lanes each); the other leaves are cfg's. group_lanes: the
    most lanes of a group (default: `_lane_layout`'s choice). Returns (outs, theta,
    eta, timings): outs maps each of the runner's `epoch` output names to an (N, epochs, ...) NumPy
    array, theta and eta are the final weights (N, F), flattened (`runner.weights`).
    """
    lane_values = {k: _canonical(k, v) for k, v in (lane_values or {}).items()}
    n = keys.shape[0]
    chunk = min(cfg.epochs if chunk is None else int(chunk), cfg.epochs)
    devices = tuple(jax.devices() if devices is None else devices)
    mesh = Mesh(np.array(devices), ("runs",))
    n_pad, groups = _lane_layout(n, cfg.num_runs, len(devices), group_lanes)
    if n_pad > n:  # padding lanes: more keys from the same root, the last lane's values
        keys = jnp.concatenate([keys, jax.random.split(keys[-1], n_pad - n)])
        lane_values = {k: np.concatenate([v, np.repeat(v[-1:], n_pad - n)])
                       for k, v in lane_values.items()}
    # log sigma starts at log(sigma_init), the lane's own where a sweep varies it (it is only
    # carried through when sigma follows a schedule)
    sigma_init = lane_values.get("sigma_init", np.full(n_pad, cfg.sigma_init, np.float32))
    log_sigma = np.log(np.asarray(sigma_init, np.float64)).astype(np.float32)
    # host values, computed alike on every process
    carry = jax.tree.map(_host_value, runner.initial_carry(cfg, log_sigma, keys))
    lane_values, keys, carry = _place_inputs(mesh, lane_values, keys, carry)

    runs, everywhere = NamedSharding(mesh, P("runs")), NamedSharding(mesh, P())
    # Runs are independent: each device runs its own share, with no communication.
    fn = jax.jit(jax.shard_map(functools.partial(runner.grouped_chunk, groups), mesh=mesh,
                               in_specs=(P(),) + (P("runs"),) * 3 + (P(),),
                               out_specs=P("runs"), check_vma=False),
                 in_shardings=(everywhere,) + (runs,) * 3 + (everywhere,),
                 out_shardings=runs)
    lanes = (tuple(sorted((k, v.dtype) for k, v in lane_values.items())),
             _env_key(env, (runner.low, runner.high, runner.length)), n_pad, groups, devices,
             type(runner))
    compile_s, outs, wall, cpu = 0.0, [], 0.0, 0.0
    for start, size, phase in _chunks(cfg, chunk):  # a switch's phases: one program each
        args = _leaf_args(phase)
        ids = jnp.arange(start, start + size)
        key = (jax.tree.structure(args),
               tuple((np.shape(x), np.result_type(x)) for x in jax.tree.leaves(args))) + lanes \
            + (size,)
        if key not in _COMPILED:
            t0 = time.perf_counter()
            _COMPILED[key] = (fn.lower(args, lane_values, keys, carry, ids).compile(
                compiler_options=_compiler_options(devices)), env)
            compile_s += time.perf_counter() - t0
            while len(_COMPILED) > MAX_COMPILED:
                _COMPILED.popitem(last=False)
        _COMPILED.move_to_end(key)
        t0, c0 = time.perf_counter(), time.process_time()
        carry, out = _COMPILED[key][0](args, lane_values, keys, carry, ids)
        out = _fetch_outputs(out)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        outs.append(out)
        if callback is not None:
            latest = out["returns"][:n, -1]
            finite = latest[np.isfinite(latest)]
            callback(dict(epochs_done=start + size, epochs=cfg.epochs,
                          elapsed=wall + compile_s, compile_seconds=compile_s, run_seconds=wall,
                          mean_return=float(finite.mean()) if finite.size else math.nan))
    outs = {name: np.concatenate([o[name] for o in outs], axis=1)[:n] for name in outs[0]}
    theta, eta = (runner.weights(cfg, w) for w in _fetch_outputs(carry[:2]))
    # With several processes: the slowest process's wall time, the CPU time of all of them.
    timings = distributed.combine_timings(dict(compile_seconds=compile_s, run_seconds=wall,
                                               cpu_seconds=cpu), runs)
    return outs, theta[:n], eta[:n], timings


def _make_result(cfg: Config, outs: dict, theta, eta, timings: dict, runner,
                 env) -> Result:
    """The Result of cfg's runs from the executor's outputs for them (lanes in run order)."""
    s, r = cfg.num_seeds, cfg.num_repeats
    outs = dict(outs)
    bad = ~outs.pop("finite")
    base = getattr(env, "unwrapped", env)
    low, high = (None if x is None else x.tolist() for x in (runner.low, runner.high))
    per_epoch = getattr(runner, "env_steps_per_epoch", None)
    if per_epoch is not None:  # the same for every run: E T (1 + K H) per update
        steps = np.arange(1, cfg.epochs + 1, dtype=np.float64) * per_epoch(cfg)
        outs["env_steps"] = np.broadcast_to(steps, (s * r, cfg.epochs)).copy()
    return Result(
        config=cfg,
        **{name: x.reshape((s, r) + x.shape[1:]) for name, x in outs.items()},
        actor_weights=np.asarray(theta).reshape(s, r, -1),
        critic_weights=np.asarray(eta).reshape(s, r, -1),
        diverged_epoch=np.where(bad.any(axis=1), bad.argmax(axis=1), -1).reshape(s, r),
        timings=dict(timings),
        env_info=dict(name=type(base).__name__, episode_length=runner.length,
                      observation_low=low, observation_high=high,
                      num_features=runner.feature_count(cfg)),
    )


def _check_call(key, chunk_epochs, devices) -> None:
    _root_key(key)
    if chunk_epochs is not None and (isinstance(chunk_epochs, bool) or not isinstance(
            chunk_epochs, (int, np.integer)) or chunk_epochs < 1):
        raise ValueError(f"chunk_epochs={chunk_epochs!r} must be an integer >= 1")
    if devices is not None and len(list(devices)) == 0:
        raise ValueError("devices=[] must name at least one device")


def train(cfg: Config, key, *, env=None, chunk_epochs: Optional[int] = None,
          callback: Optional[Callable[[dict], Any]] = None, devices=None,
          max_weight_bytes: int = MAX_WEIGHT_BYTES) -> Result:
    """Train cfg.num_seeds x cfg.num_repeats independent runs of AC-SF / AC-MVD.

    key: a `jax.random.key`, a legacy `PRNGKey` or an int seed. env: any brax `Env` with
    action_size 1 and observation bounds (default `envs.make(cfg.env)`). chunk_epochs: run the epochs in jitted
    chunks of this size (the results do not depend on it), calling `callback(progress)` after
    each with epochs_done, epochs, mean_return (latest epoch, over runs) and elapsed seconds.
    devices: the runs axis is sharded over these (default: all of `jax.devices()`); when the
    number of runs is not a multiple of their count, padding runs are computed and dropped.
    Results do not depend on the devices. max_weight_bytes: the most the runs' float32 weights
    may take (default 8 GiB); a config over it raises `WeightMemoryError` before compiling.

    The compiled program is kept for the rest of the process, keyed by what changes it (the
    static Config fields, the env, the number of runs, the chunk size, the devices): a call
    that differs only in leaf values (actor_lr, gamma, ...) compiles nothing
    (`result.timings["compile_seconds"]` near 0). `jaxmvd.enable_compilation_cache()` keeps them
    across processes too.

    In a multi-process program (`jaxmvd.distributed.initialize`, i.e. `jax.distributed`), every
    process calls train with the same arguments; the default devices are those of all processes,
    each process computes the runs on its own devices, and every process returns the same
    complete Result (timings: the slowest process's wall time, the CPU time of all processes).
    """
    env = check(cfg, env, max_weight_bytes)
    _check_call(key, chunk_epochs, devices)
    _warn_if_one_core(devices)
    runner = make_runner(cfg, env)
    keys = run_keys(key, cfg.num_seeds, cfg.num_repeats)
    outs, theta, eta, timings = _execute(cfg, keys, env, runner, devices=devices,
                                         chunk=chunk_epochs, callback=callback)
    return _make_result(cfg, outs, theta, eta, timings, runner, env)
