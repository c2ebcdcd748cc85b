"""Sweeps: `train` over a grid of Config values, leaf values vmapped in one computation.

    grid = sweep(Config.paper("pendulum", "mvd"), jax.random.key(0),
                 estimator=["sf", "mvd"], actor_lr=[1e-5, 3e-5, 1e-4, 3e-4, 1e-3])
    grid.returns.shape            # (2, 5, 10, 3, 500): estimator, actor_lr, seed, repeat, epoch
    grid.best(by="estimator")     # the best actor_lr of each estimator
    grid.point(estimator="mvd", actor_lr=1e-4)   # a Result, as train would return it

Each axis is a Config field and a list of values; the points are the grid product, in the order
the axes are given. The leaf fields (the Config's pytree leaves: actor_lr, critic_lr, gamma,
sigma_init, sigma_final, rbf_width, ...) of all points become lanes of one computation beside
the seeds and repeats (one lane per point and run, sharded over the devices like `train`'s
runs); the static fields (estimator, env, rbf_per_dim, epochs, ...) change the program, so each
of their combinations is one more computation, compiled within the same call (and reused from
the process's cache of compiled programs, like `train`'s).

Every point uses the same root key, so point p's run (seed i, repeat j) has the key that
`train(cfg.replace(**p), key)` gives it: points differ only by their settings (common random
numbers), and each point's runs are those of that `train` call, to float32 rounding (the vmap
over more lanes may change XLA's order of operations, which the chaotic dynamics amplify over
hundreds of epochs).
"""
from __future__ import annotations

import csv
import dataclasses
import itertools
import math
import sys
import time
import warnings
from typing import Any, Callable, Optional

import numpy as np

from jaxmvd.algorithms import make_runner, runner_class
from jaxmvd.config import MAX_WEIGHT_BYTES, Config
from jaxmvd.result import Result
from jaxmvd.trainer import check, check_call, execute, make_result, run_keys, warn_if_one_core

# The Config fields a sweep vmaps (pytree leaves) and those that change the program.
LEAF_FIELDS = tuple(f.name for f in dataclasses.fields(Config) if not f.metadata.get("static"))
STATIC_FIELDS = tuple(f.name for f in dataclasses.fields(Config) if f.metadata.get("static"))
# Result's arrays (everything but config, timings and env_info), indexed (seed, repeat, ...).
RESULT_ARRAYS = Result.array_fields()


# ----------------------------------------------------------------------------------------------
# SweepResult
# ----------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class SweepResult:
    """What `sweep` returns.

    axes: name -> tuple of values, in grid order. Every Result array is here with the grid's
    axes in front, e.g. `returns`, `eval_returns`, `grad_variance` (*grid, seed, repeat, epoch),
    `diverged_epoch` (*grid, seed, repeat), `actor_weights` (*grid, seed, repeat, F); `arrays`
    holds them by name. Where a static axis changes a size (epochs, num_seeds, rbf_per_dim, ...)
    the arrays are padded to the largest, with NaN (-1 for diverged_epoch); `point()` cuts a
    point's own sizes out. configs: the grid of each point's Config. timings: the whole call
    (compile_seconds, run_seconds, cpu_seconds, wall_seconds, computations).
    """

    config: Config
    axes: dict
    arrays: dict
    configs: np.ndarray
    point_timings: np.ndarray
    env_info: np.ndarray
    shapes: np.ndarray
    timings: dict

    def __getattr__(self, name):
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    @property
    def shape(self) -> tuple:
        """The grid's shape: one entry per axis."""
        return tuple(len(v) for v in self.axes.values())

    def _index(self, values: dict) -> tuple:
        unknown = [k for k in values if k not in self.axes]
        if unknown:
            raise ValueError(f"{unknown[0]!r} is not an axis of this sweep; axes: "
                             f"{', '.join(self.axes)}")
        index = []
        for name, axis in self.axes.items():
            if name not in values:
                if len(axis) == 1:
                    index.append(0)
                    continue
                raise ValueError(f"point() needs a value for the axis {name} "
                                 f"(one of {list(axis)})")
            hits = [i for i, v in enumerate(axis) if _same(v, values[name])]
            if not hits:
                raise ValueError(f"{name}={values[name]!r} is not on the axis; values: "
                                 f"{list(axis)}")
            index.append(hits[0])
        return tuple(index)

    def _result(self, index: tuple) -> Result:
        shapes = self.shapes[index]
        arrays = {name: np.asarray(self.arrays[name][index][tuple(slice(0, k) for k in
                                                                   shapes[name])])
                  for name in self.arrays if name in shapes}
        return Result(config=self.configs[index], timings=dict(self.point_timings[index]),
                      env_info=dict(self.env_info[index]), **arrays)

    def point(self, **values) -> Result:
        """The Result of one point, e.g. point(actor_lr=1e-4): as `train(cfg.replace(**values),
        key)` returns it, but for timings (the point's share of its computation's)."""
        return self._result(self._index(values))

    def points(self):
        """(axis values, Result) for every point, in grid order."""
        for index in np.ndindex(*self.shape):
            yield ({n: v[i] for (n, v), i in zip(self.axes.items(), index)},
                   self._result(index))

    def summary(self, last: int = 100) -> list[dict]:
        """One row per point, in grid order: the axis values, then `Result.summary(last)`."""
        return [{**values, **result.summary(last)} for values, result in self.points()]

    def best(self, metric: str = "reward_mean", *, minimize: bool = False, by=None,
             last: int = 100):
        """The summary row of the point with the largest (smallest if minimize) finite
        `metric`; None if none is finite. by: an axis name, to get {value: best row} instead."""
        rows = self.summary(last)
        if rows and metric not in rows[0]:
            raise ValueError(f"metric={metric!r} is not a summary field; fields: "
                             f"{', '.join(k for k, v in rows[0].items() if _is_number(v))}")
        if by is not None and by not in self.axes and not (rows and by in rows[0]):
            raise ValueError(f"by={by!r} is neither an axis of this sweep ({', '.join(self.axes)})"
                             f" nor a summary field; group by an axis or a field such as "
                             f"estimator or env")

        def pick(candidates):
            ok = [r for r in candidates if _is_number(r[metric]) and math.isfinite(r[metric])]
            if not ok:
                return None
            return (min if minimize else max)(ok, key=lambda r: r[metric])

        if by is None:
            return pick(rows)
        if by in self.axes:
            values = self.axes[by]
        else:  # a field that is not an axis (constant, e.g. the estimator): its values in order
            values = []
            for r in rows:
                if not any(_same(r[by], v) for v in values):
                    values.append(r[by])
        return {v: pick([r for r in rows if _same(r[by], v)]) for v in values}

    def to_csv(self, path, last: int = 100) -> None:
        """`summary()` as CSV: one row per point; diverged_runs is written as their count."""
        rows = [{k: (len(v) if k == "diverged_runs" else v) for k, v in row.items()}
                for row in self.summary(last)]
        # points may have different fields (a learned sigma's sigma_* only where it is learned):
        # one header, the union in order of first appearance, empty cells where a point has none
        fields = list(dict.fromkeys(k for row in rows for k in row))
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields, restval="")
            writer.writeheader()
            writer.writerows(rows)


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _same(a, b) -> bool:
    """Axis values are the same: equal, or (numbers) equal to float32 rounding."""
    if a is b or (type(a) is type(b) and a == b):
        return True
    if _is_number(a) and _is_number(b):
        return bool(np.isclose(float(a), float(b), rtol=1e-6, atol=0.0))
    return isinstance(a, type(b)) and a == b


# ----------------------------------------------------------------------------------------------
# Checks: one-line errors before anything is compiled
# ----------------------------------------------------------------------------------------------
def _check_axes(cfg: Config, axes: dict) -> dict:
    """name -> tuple of values, every value allowed; ValueError naming the first bad one."""
    fields = [f.name for f in dataclasses.fields(Config)]
    out = {}
    for name, values in axes.items():
        if name not in fields:
            raise ValueError(f"unknown sweep axis {name!r}; an axis is a Config field: "
                             f"{', '.join(fields)}")
        if isinstance(values, (str, bytes, dict)) or not hasattr(values, "__iter__"):
            raise ValueError(f"sweep axis {name}={values!r} must be a list of values, e.g. "
                             f"{name}=[{values!r}]")
        values = tuple(v.item() if isinstance(v, np.generic) else v for v in values)
        if not values:
            raise ValueError(f"sweep axis {name}=[] is empty; give it at least one value")
        for i, v in enumerate(values):
            if any(_same(v, w) for w in values[:i]):
                raise ValueError(f"sweep axis {name} lists the value {v!r} twice")
        out[name] = values
    return out


def _fmt_point(values: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in values.items())


# ----------------------------------------------------------------------------------------------
# sweep(cfg, key, **axes)
# ----------------------------------------------------------------------------------------------
def _env_argument(brax_env, axes: dict):
    """sweep's env=: a brax Env object (as for train), or a list of names, the env axis as
    always (in its place among the axes); brax_env= is the Env's deprecated old name. Returns
    (the Env object or None, the axes)."""
    if brax_env is not None:
        warnings.warn("sweep(..., brax_env=) is deprecated: pass the Env object as env=, as "
                      "for train", DeprecationWarning, stacklevel=3)
    env = axes.get("env")
    if env is not None and not isinstance(env, (list, tuple, np.ndarray, str, bytes, dict)):
        if brax_env is not None:
            raise ValueError("sweep: give the Env object once, as env= (brax_env= is its "
                             "deprecated old name)")
        axes = {k: v for k, v in axes.items() if k != "env"}
        brax_env = env
    return brax_env, axes


def check_sweep(cfg: Config, *, brax_env=None, max_weight_bytes: int = MAX_WEIGHT_BYTES,
                point_config=None, **axes) -> dict:
    """Every check `sweep` makes before compiling (axes, every point's config and env, memory);
    returns the axes as name -> tuple. Raises ValueError with one line naming the bad value and
    the first point that has it."""
    brax_env, axes = _env_argument(brax_env, axes)
    return plan(cfg, axes, brax_env, max_weight_bytes, point_config)[0]


def _static_base(cfg: Config, fixed: dict, point_config=None) -> Config:
    """The Config of one combination of the static axes' values. A point whose switch_estimator
    axis value is None has no switch, so its switch_epoch (from another axis or cfg) is dropped:
    switch_estimator=[None, "mvd"], switch_epoch=[250] is "no switch" and "switch at 250"."""
    base = point_config(dict(fixed)) if point_config is not None else cfg.replace(**fixed)
    if "switch_estimator" in fixed and fixed["switch_estimator"] is None:
        base = base.replace(switch_epoch=None)
    return base


def grid_configs(cfg: Config, point_config=None, **axes) -> list:
    """[(axis values, Config)] of every point of the grid, in grid order, unchecked: an axis'
    value wins over cfg's; point_config(static values) -> Config builds a combination of the
    static axes' values instead of cfg.replace(**values) (the CLI's presets)."""
    names = list(axes)
    static = [n for n in names if n in STATIC_FIELDS]
    out, bases = [], {}
    for values in itertools.product(*(tuple(axes[n]) for n in names)):
        point = dict(zip(names, values))
        fixed = tuple((n, point[n]) for n in static)
        if fixed not in bases:
            bases[fixed] = _static_base(cfg, dict(fixed), point_config)
        out.append((point, bases[fixed].replace(**{n: point[n] for n in names
                                                    if n not in static})))
    return out


def plan(cfg: Config, axes: dict, brax_env, max_weight_bytes, point_config=None):
    """(axes, plans, leaf axis names, grid shape): one plan per combination of the static axes'
    values, (fixed values, its Config, env, batches of leaf points, batch size). Every point's
    Config is checked (`trainer.check`), so an axis wins over cfg's own value: only a point
    that is itself invalid is refused, named in the error."""
    if not isinstance(cfg, Config):
        raise TypeError(f"cfg must be a jaxmvd.Config, got {type(cfg).__name__}")
    if not axes:
        raise ValueError("sweep needs at least one axis, e.g. actor_lr=[1e-4, 3e-4]")
    if brax_env is not None and "env" in axes:
        raise ValueError("sweep: give either an Env object (env=) or an env axis, not both")
    axes = _check_axes(cfg, axes)
    if isinstance(max_weight_bytes, bool) or not isinstance(max_weight_bytes, (int, np.integer)) \
            or max_weight_bytes < 1:
        raise ValueError(f"max_weight_bytes={max_weight_bytes!r} must be an integer >= 1")
    static_names = [n for n in axes if n in STATIC_FIELDS]
    leaf_names = [n for n in axes if n in LEAF_FIELDS]
    grid = tuple(len(v) for v in axes.values())
    plans, envs_made = [], {}
    for static_values in itertools.product(*(axes[n] for n in static_names)):
        fixed = dict(zip(static_names, static_values))
        base = _static_base(cfg, fixed, point_config)
        leaf_points = [dict(zip(leaf_names, v))
                       for v in itertools.product(*(axes[n] for n in leaf_names))]
        env = brax_env if brax_env is not None else envs_made.get(base.env)
        for leaf in leaf_points:
            try:
                env = check(base.replace(**leaf), env, max_weight_bytes)
            except (ValueError, TypeError) as err:
                point = f"(sweep point {_fmt_point({**fixed, **leaf})})"
                if isinstance(err, ValueError):
                    err.args = (f"{err} {point}",)
                    raise err from None
                raise ValueError(f"{err} {point}") from None
        if brax_env is None:
            envs_made[base.env] = env
        per_point = runner_class(base, env).bytes_per_run(base, env) * base.num_runs
        size = min(len(leaf_points), max(1, max_weight_bytes // per_point))
        batches = [leaf_points[i:i + size] for i in range(0, len(leaf_points), size)]
        plans.append((fixed, base, env, batches, size))
    return axes, plans, leaf_names, grid


AUTO = "auto"


class TerminalProgress:
    """sweep's default callback: in a terminal, one progress line at a time on stderr (each
    replaces the last, at most every `every` seconds), ended by a newline per computation;
    nothing at all when stderr is not a terminal (a log file, a pipe, a notebook's capture)."""

    def __init__(self, stream=None, every: float = 1.0):
        self.stream = stream if stream is not None else sys.stderr
        self.every, self.last, self.width, self.current = every, None, 0, None
        isatty = getattr(self.stream, "isatty", None)
        self.enabled = bool(isatty and isatty())

    def __call__(self, info: dict) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        done = info["epochs_done"] == info["epochs"]
        if not done and self.last is not None and now - self.last < self.every \
                and info["computation"] == self.current:
            return
        self.last, self.current = now, info["computation"]
        text = (f"sweep: computation {info['computation']}/{info['computations']} "
                f"({info['label']}, {info['points']} point{'s' * (info['points'] != 1)}): "
                f"epoch {info['epochs_done']}/{info['epochs']}, return "
                f"{info['mean_return']:.1f}")
        self.stream.write("\r" + text.ljust(self.width) + ("\n" if done else ""))
        self.stream.flush()
        self.width = 0 if done else len(text)


def sweep(cfg: Config, key, *, chunk_epochs: Optional[int] = None,
          callback: Optional[Callable[[dict], Any]] = AUTO, devices=None,
          max_weight_bytes: int = MAX_WEIGHT_BYTES, point_config=None, brax_env=None,
          **axes) -> SweepResult:
    """Train every point of the grid `axes` (Config field -> list of values) from cfg.

    An axis wins over cfg's own value of its field (sweep(cfg, key, actor_lr=[...]) ignores
    cfg.actor_lr), and every point's Config is checked on its own. Leaf fields are vmapped:
    all their points are one computation; each combination of static fields' values is one
    more (compiled in this call, or taken from the process's cache). Every point uses the root
    `key` (common random numbers): point p's runs are those of `train(cfg.replace(**p), key)`,
    to float32 rounding.

    env: a brax Env object to train on instead of `envs.make(cfg.env)`, as for `train` (then
    env cannot be an axis); a list of env names, as always, is the env axis. brax_env: the
    deprecated old name of env= (a DeprecationWarning). chunk_epochs, callback, devices: as
    for `train`; the callback's dict also has computation and computations (1-based index and
    count), label and points. The default callback ("auto", `TerminalProgress`) prints one
    progress line at a time when stderr is a terminal and nothing otherwise; None is silent.
    max_weight_bytes: what one computation may hold (the weights, and what its algorithm holds
    per run beyond them: `Runner.memory_per_run`). A sweep
    whose points' weights exceed it runs in groups of points that fit, one after another;
    a point whose own weights exceed it is refused before anything compiles.
    point_config: optional, static values -> Config for each combination of the static axes'
    values, instead of cfg.replace(**values) (how the CLI applies a preset per env and
    estimator); leaf axes are then replaced in it.

    Raises ValueError with one line, before compiling, for an unknown field, an empty axis, a
    value listed twice, a point the config does not allow (Config.validate; the first such
    point is named), or a point that does not fit in memory.
    """
    t_start = time.perf_counter()
    brax_env, axes = _env_argument(brax_env, axes)
    check_call(key, chunk_epochs, devices)
    axes, plans, leaf_names, grid = plan(cfg, axes, brax_env, max_weight_bytes, point_config)
    warn_if_one_core(devices)
    if callback == AUTO:
        callback = TerminalProgress()

    total = sum(len(p[3]) for p in plans)
    results, timings, done = {}, dict(compile_seconds=0.0, run_seconds=0.0, cpu_seconds=0.0), 0
    for fixed, base, env, batches, size in plans:
        runner = make_runner(base, env)
        n = base.num_runs
        keys = run_keys(key, base.num_seeds, base.num_repeats)
        for batch in batches:
            done += 1
            real = len(batch)
            if len(batches) > 1:  # the last batch padded to the same size: the same program
                batch = batch + [batch[-1]] * (size - real)
            lanes = {name: np.repeat(np.asarray([p[name] for p in batch]), n)
                     for name in leaf_names}
            label = " ".join(str(v) for v in (base.env, base.cell_name))
            info = dict(computation=done, computations=total, label=label, points=real)
            hook = None if callback is None else (lambda p, info=info: callback({**p, **info}))
            batch_keys = keys if len(batch) == 1 else _tile(keys, len(batch))
            outs, theta, eta, t = execute(base, batch_keys, env, runner, lane_values=lanes,
                                           devices=devices, chunk=chunk_epochs, callback=hook)
            for k in timings:
                timings[k] += t[k]
            share = {k: v / real for k, v in t.items()}
            for p, leaf in enumerate(batch[:real]):
                lanes_p = slice(p * n, (p + 1) * n)
                point_cfg = base.replace(**leaf)
                results[tuple(_index_of(axes, {**fixed, **leaf}))] = make_result(
                    point_cfg, {k: v[lanes_p] for k, v in outs.items()}, theta[lanes_p],
                    eta[lanes_p], share, runner)
    timings.update(wall_seconds=time.perf_counter() - t_start, computations=total)
    return assemble(cfg, axes, grid, results, timings)


def _tile(keys, times: int):
    import jax.numpy as jnp
    return jnp.tile(keys, times)


def _index_of(axes: dict, values: dict):
    return [next(i for i, v in enumerate(axis) if _same(v, values[name]))
            for name, axis in axes.items()]


def assemble(cfg, axes, grid, results: dict, timings: dict) -> SweepResult:
    """Stack the points' Results into arrays with the grid's axes in front (padded where a
    static axis changes a size)."""
    configs, point_timings, env_info, shapes = (np.empty(grid, object) for _ in range(4))
    arrays = {}
    for name in RESULT_ARRAYS:
        parts = {i: getattr(r, name) for i, r in results.items()}
        if all(p is None for p in parts.values()):  # e.g. sigma_grad_variance, sigma not learned
            continue
        # a point without it (sigma not learned, or the variance probe off, where another point
        # has it): NaN there, of the point's (seed, repeat, epoch) and the others' trailing axes
        trailing = next(np.shape(p) for p in parts.values() if p is not None)[3:]
        parts = {i: np.asarray(p) if p is not None else np.full(
            results[i].returns.shape + trailing, np.nan, np.float32) for i, p in parts.items()}
        ndim = next(iter(parts.values())).ndim
        big = tuple(max(p.shape[d] for p in parts.values()) for d in range(ndim))
        dtype = np.result_type(*[p.dtype for p in parts.values()])
        fill = -1 if np.issubdtype(dtype, np.integer) else np.nan
        if not np.issubdtype(dtype, np.integer) and not np.issubdtype(dtype, np.floating):
            fill = np.zeros((), dtype)[()]
        out = np.full(grid + big, fill, dtype)
        for i, p in parts.items():
            out[i][tuple(slice(0, k) for k in p.shape)] = p
        arrays[name] = out
    for i, r in results.items():
        configs[i], point_timings[i], env_info[i] = r.config, r.timings, r.env_info
        shapes[i] = {name: np.shape(getattr(r, name)) for name in RESULT_ARRAYS
                     if getattr(r, name) is not None}
    return SweepResult(config=cfg, axes=dict(axes), arrays=arrays, configs=configs,
                       point_timings=point_timings, env_info=env_info, shapes=shapes,
                       timings=timings)


__all__ = ["sweep", "check_sweep", "grid_configs", "plan", "assemble", "SweepResult",
           "TerminalProgress", "LEAF_FIELDS", "STATIC_FIELDS", "RESULT_ARRAYS"]

