"""`train(cfg, key)`: the executor that runs every seed and repeat of an experiment as one jitted
computation.

The learning algorithms are per-run programs, `Runner`s (`jaxmvd.algorithms`, whose `base.py`
writes the interface down); `algorithms.make_runner` picks the one of `cfg.algorithm`. Every
run (seed x repeat) is a `vmap` lane, and the lanes are sharded over the devices, each device's
share in groups of at most GROUP_LANES lanes (and, in a sweep, of one point's share of a device)
one after the other (a `lax.map`, `Runner.grouped_chunk`), so that a group's weights stay in the
CPU's cache; a runner may ask for smaller groups (`Runner.lanes_per_group`: the paper's fast
path on the CPU, one lane a group where episodes end early); epochs are a `lax.scan`.
A switch of estimator (`Config.switch_estimator`) runs as phases of the chunk loop, each phase
compiled with its own estimator (`chunks`).

`train` and `jaxmvd.sweep` run through one executor, `execute`: lanes (runs, and for a sweep
points x runs with one Config leaf value per lane), placed on the devices by `place_inputs`,
their outputs fetched by `fetch_outputs`, and turned into a `jaxmvd.result.Result` by
`make_result`. Compiled executables are kept in `_COMPILED`, keyed by what changes the program
(static Config fields, env, lane count, groups, chunk size, devices), so that a call differing
only in leaf values compiles nothing.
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

import envs
from jaxmvd import algorithms, backend, distributed
from jaxmvd.config import MAX_WEIGHT_BYTES, Config
from jaxmvd.result import Result
from jaxmvd.spec import env_spec


def check(cfg: Config, env=None, max_weight_bytes: int = MAX_WEIGHT_BYTES):
    """Every check `train` makes before compiling (config values, env interface, memory: the
    runs' weights within max_weight_bytes, else WeightMemoryError, and all the runner holds,
    else RunMemoryError); returns the env. Raises
    ValueError with a one-line message naming the bad value."""
    if not isinstance(cfg, Config):
        raise TypeError(f"cfg must be a jaxmvd.Config, got {type(cfg).__name__}")
    cfg.validate()
    if isinstance(max_weight_bytes, bool) or not isinstance(max_weight_bytes, (int, np.integer)) \
            or max_weight_bytes < 1:
        raise ValueError(f"max_weight_bytes={max_weight_bytes!r} must be an integer >= 1")
    if env is None:
        env = envs.make(cfg.env)
    env_spec(env, cfg, max_weight_bytes)
    algorithms.check_memory(cfg, env, max_weight_bytes)
    return env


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
    # One jitted program: run op by op, the same keys took a dozen small compiles (measured
    # slower, see benchmarks/results/HISTORY.md; the keys are the same bits either way).
    per_seed = jax.vmap(lambda s: jax.random.fold_in(root, s))(jnp.arange(num_seeds))
    keys = jax.vmap(lambda k: jax.vmap(lambda r: jax.random.fold_in(k, r))(
        jnp.arange(num_repeats)))(per_seed)
    return keys.reshape(num_seeds * num_repeats)


# Inside each device's share the lanes run in groups of at most GROUP_LANES (`grouped_chunk`).
# Measured on 2 CPU cores, Pendulum MVD paper preset (see benchmarks/sweep.py).
GROUP_LANES = 32
# XLA's compiler options for programs on CPU devices. Region-based copy insertion drops the
# copies XLA's default inserts for loop-carried buffers (the training step's buffer of factors
# was copied twice a step): fewer thunks per step (`python benchmarks/thunks.py`, see
# benchmarks/results/HISTORY.md); the arithmetic is untouched, bit for bit
# (tests/test_compile_options.py).
CPU_COMPILER_OPTIONS = {"xla_cpu_copy_insertion_use_region_analysis": True}
# Compiled executables of this process, keyed by everything that changes the program; a call
# that differs only in leaf values (actor_lr, gamma, ...) reuses its entry. Oldest out first.
_COMPILED: "collections.OrderedDict" = collections.OrderedDict()
MAX_COMPILED = 64


def clear_compile_cache() -> None:
    """Forget this process's compiled executables (the next `train` or `sweep` compiles)."""
    _COMPILED.clear()


def group_lanes(point_runs: int, num_devices: int) -> int:
    """The most lanes of a group: GROUP_LANES, or one point's share of a device where that is
    fewer (point_runs: cfg.num_runs, the lanes of one `train` call). A sweep's group is then the
    program `train` compiles for one of its points, so the sweep compiles as long as one `train`
    call does, at every size: larger groups pay their longer compile back only in very long
    sweeps (measured, see benchmarks/results/HISTORY.md)."""
    return max(1, min(GROUP_LANES, -(-point_runs // num_devices)))


def lane_layout(n: int, point_runs: int, num_devices: int, most: Optional[int] = None):
    """(padded lanes, groups per device) of n lanes, points of point_runs lanes each: groups of
    one point's share of a device (`group_lanes`) where that pads no more lanes than groups of
    at most GROUP_LANES do, else the latter (e.g. 2 points x 3 runs on 2 devices: 6 lanes in one
    group a device, not 8 in two). most: force groups of at most that many."""
    if most:
        return layout(n, num_devices, most)
    plain = layout(n, num_devices, GROUP_LANES)
    shaped = layout(n, num_devices, group_lanes(point_runs, num_devices))
    return shaped if shaped[0] <= plain[0] else plain


def runner_layout(cfg: Config, runner, devices, n: Optional[int] = None,
                  group_lanes: Optional[int] = None):
    """(padded lanes, groups per device) that `execute` runs n lanes (default cfg.num_runs, one
    `train` call) of runner's program with on devices: groups of at most group_lanes, else of
    the runner's `lanes_per_group`, else `lane_layout`'s choice."""
    devices = tuple(devices)
    most = group_lanes or runner.lanes_per_group(cfg, devices)
    return lane_layout(cfg.num_runs if n is None else n, cfg.num_runs, len(devices), most)


def layout(n: int, num_devices: int, group_lanes: int = GROUP_LANES):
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
    noise key), which `place_inputs` places as they are."""
    if jax.dtypes.issubdtype(getattr(x, "dtype", None), jax.dtypes.prng_key):
        return x
    return np.asarray(x)


def place_inputs(mesh, *inputs):
    """Put the lanes' inputs on the devices: every (N, ...) array split along the runs axis.
    The values are host values every process computed identically; with several processes
    (`jaxmvd.distributed`) each process transfers only its own devices' shards."""
    runs = NamedSharding(mesh, P("runs"))
    return distributed.put_global(inputs, runs)


def fetch_outputs(out):
    """The per-epoch outputs (sharded over the runs axis) as complete NumPy arrays on the host,
    on every process (with several processes an all-gather, with one `np.asarray`)."""
    return distributed.fetch(jax.block_until_ready(out))


_ONE_DEVICE_WARNED = False


def warn_if_one_core(devices) -> None:
    """Once per process: JAX started with one CPU device on a multi-core machine."""
    global _ONE_DEVICE_WARNED
    if _ONE_DEVICE_WARNED or devices is not None:
        return
    message = backend.one_core_warning()
    if message:
        _ONE_DEVICE_WARNED = True
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def _compiler_options(devices) -> Optional[dict]:
    """CPU_COMPILER_OPTIONS for a program on CPU devices, else None (XLA's defaults)."""
    if CPU_COMPILER_OPTIONS and all(d.platform == "cpu" for d in devices):
        return dict(CPU_COMPILER_OPTIONS)
    return None


def chunks(cfg: Config, chunk: int) -> list:
    """[(first epoch, number of epochs, Config)] of the jitted chunks: each phase of
    `cfg.phases()` (one, or two around a switch) cut into chunks of at most `chunk` epochs."""
    return [(start + i, min(chunk, size - i), phase)
            for start, size, phase in cfg.phases() for i in range(0, size, chunk)]


def execute(cfg: Config, keys, env, runner, *, lane_values=None, devices=None,
             chunk: Optional[int] = None, callback=None, group_lanes: Optional[int] = None):
    """Run every lane of one program: the executor behind `train` and `sweep`.

    keys: (N,) run keys, one per lane. lane_values: Config leaf name -> (N,) values, one per lane
    (a sweep's points, cfg.num_runs lanes each); the other leaves are cfg's. group_lanes: the
    most lanes of a group (default: `runner_layout`'s choice). Returns (outs, theta,
    eta, timings): outs maps each of the runner's `epoch` output names to an (N, epochs, ...) NumPy
    array, theta and eta are the final weights (N, F), flattened (`runner.weights`).
    """
    lane_values = {k: _canonical(k, v) for k, v in (lane_values or {}).items()}
    n = keys.shape[0]
    chunk = min(cfg.epochs if chunk is None else int(chunk), cfg.epochs)
    devices = tuple(jax.devices() if devices is None else devices)
    mesh = Mesh(np.array(devices), ("runs",))
    n_pad, groups = runner_layout(cfg, runner, devices, n, group_lanes)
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
    lane_values, keys, carry = place_inputs(mesh, lane_values, keys, carry)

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
    for start, size, phase in chunks(cfg, chunk):  # a switch's phases: one program each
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
        out = fetch_outputs(out)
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
    theta, eta = (runner.weights(cfg, w) for w in fetch_outputs(runner.final_weights(carry)))
    # With several processes: the slowest process's wall time, the CPU time of all of them.
    timings = distributed.combine_timings(dict(compile_seconds=compile_s, run_seconds=wall,
                                               cpu_seconds=cpu), runs)
    return outs, theta[:n], eta[:n], timings


def make_result(cfg: Config, outs: dict, theta, eta, timings: dict, runner) -> Result:
    """The Result of cfg's runs from the executor's outputs for them (lanes in run order)."""
    s, r = cfg.num_seeds, cfg.num_repeats
    outs = dict(outs)
    unknown = sorted(set(outs) - set(Result.array_fields()) - {"finite"})
    if unknown or "finite" not in outs:
        raise ValueError(f"{type(runner).__name__}.epoch outputs {unknown or 'no finite'}: its "
                         f"outputs are Result array fields ({', '.join(Result.array_fields())})"
                         " and 'finite'")
    bad = ~outs.pop("finite")
    low, high = (None if x is None else x.tolist() for x in (runner.low, runner.high))
    per_epoch = runner.env_steps_per_epoch(cfg)
    if per_epoch is not None:  # the same for every run (a2c: E T (1 + K H) per update)
        steps = np.arange(1, cfg.epochs + 1, dtype=np.float64) * per_epoch
        outs["env_steps"] = np.broadcast_to(steps, (s * r, cfg.epochs)).copy()
    outs.setdefault("grad_variance", None)   # None: the variance probe was off
    return Result(
        config=cfg,
        **{name: None if x is None else x.reshape((s, r) + x.shape[1:])
           for name, x in outs.items()},
        actor_weights=np.asarray(theta).reshape(s, r, -1),
        critic_weights=np.asarray(eta).reshape(s, r, -1),
        diverged_epoch=np.where(bad.any(axis=1), bad.argmax(axis=1), -1).reshape(s, r),
        timings=dict(timings),
        env_info=dict(name=type(runner.base).__name__, episode_length=runner.length,
                      observation_low=low, observation_high=high,
                      num_features=runner.feature_count(cfg)),
    )


def check_call(key, chunk_epochs, devices) -> None:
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
    check_call(key, chunk_epochs, devices)
    warn_if_one_core(devices)
    runner = algorithms.make_runner(cfg, env)
    keys = run_keys(key, cfg.num_seeds, cfg.num_repeats)
    outs, theta, eta, timings = execute(cfg, keys, env, runner, devices=devices,
                                         chunk=chunk_epochs, callback=callback)
    return make_result(cfg, outs, theta, eta, timings, runner)


__all__ = ["train", "check", "run_keys", "clear_compile_cache", "execute", "make_result",
           "check_call", "warn_if_one_core", "GROUP_LANES", "CPU_COMPILER_OPTIONS", "lane_layout",
           "runner_layout", "layout", "group_lanes", "place_inputs", "fetch_outputs", "chunks"]
