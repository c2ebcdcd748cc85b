"""From flags to Configs: the presets, one cell's config, a sweep's plan, and every check that
runs before anything compiles, each failure a `UsageError` naming the flag.

`check_args` needs nothing but the flags (`jaxmvd.fields`) and runs before JAX is imported; the
functions that build a `Config` or check it against its env import the library when called."""
from __future__ import annotations

import dataclasses
import math
import os
import re
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

from jaxmvd.cli.flags import UsageError, flag_of, one_line
from jaxmvd.distributed import parse_address
from jaxmvd.fields import CHECKED, MAX_WEIGHT_BYTES, ConfigFields, check_value, registered

if TYPE_CHECKING:
    from jaxmvd.config import Config


DEFAULT_PRESET = "paper"


def max_weight_bytes(args) -> int:
    """--max-memory GiB as the library's max_weight_bytes (default MAX_WEIGHT_BYTES)."""
    gib = getattr(args, "max_memory", None)
    return MAX_WEIGHT_BYTES if gib is None else max(1, int(gib * 2**30))


def preset_config(preset: str, **fields) -> Config:
    """The Config a --preset (`jaxmvd.config.PRESETS`) makes of the given fields (env and
    estimator among them): every command builds its cells here, so one preset means one config
    everywhere."""
    from jaxmvd.config import PRESETS

    return PRESETS[preset](**fields)


def resolve_preset(args) -> str:
    """args.preset, where it was not given: an --algorithm X implies the preset named X where
    `PRESETS` has one (--algorithm a2c: Config.a2c, its usual settings), else "paper". Sets it
    on args and returns it."""
    if args.preset is None:
        algorithm = getattr(args, "algorithm", None)
        algorithms = algorithm if isinstance(algorithm, tuple) else (algorithm,)
        presets = registered("preset")
        named = [a for a in algorithms if a in presets]
        args.preset = named[0] if named else DEFAULT_PRESET
    return args.preset


def given_fields(args, exclude=()) -> dict:
    """The Config fields set on the command line (less `exclude`)."""
    return {f.name: getattr(args, f.name) for f in dataclasses.fields(ConfigFields)
            if f.name not in exclude and getattr(args, f.name, None) is not None}


def make_config(args, env=None, estimator=None) -> Config:
    """The Config of one cell: the preset, overridden by the flags that were given."""
    given = given_fields(args)
    given["env"] = env or given.get("env") or ConfigFields().env
    given["estimator"] = estimator or ConfigFields().estimator
    return preset_config(resolve_preset(args), **given)


def check_args(args) -> None:
    """The checks of the flags alone (no JAX): --seed, --chunk-epochs, the multi-process flags,
    and each Config flag's value (`check_field_values`)."""
    if not 0 <= args.seed < 2**32:
        raise UsageError("--seed", f"seed={args.seed} must be an integer in [0, 2**32)")
    if args.chunk_epochs is not None and args.chunk_epochs < 1:
        raise UsageError("--chunk-epochs", f"chunk_epochs={args.chunk_epochs} must be >= 1")
    check_distributed_args(args)
    check_field_values(args)


def check_variance_probe(args, figures: str) -> None:
    """Refuse --grad-variance-samples 0 for a command whose `figures` draw the variance probe."""
    if args.grad_variance_samples == 0:
        raise UsageError("--grad-variance-samples", "grad_variance_samples=0 turns off the "
                                                    f"variance probe {figures} draw; give 2 or "
                                                    "more")


def check_field_values(args) -> None:
    """Each value given to a Config flag (every item of a sweep's comma list) within what its
    field allows whatever the others are (`jaxmvd.fields.check_value`: ranges, booleans); the
    checks that need the whole config or its env run later (`check_config`)."""
    for name, value in given_fields(args).items():
        if name in CHECKED:
            for item in value if isinstance(value, tuple) else (value,):
                try:
                    check_value(name, item)
                except ValueError as err:
                    raise usage_error(err) from None


def check_distributed_args(args) -> None:
    """The multi-process flags: --distributed alone, or all three of --coordinator,
    --num-processes and --process-id, with 0 <= id < N."""
    if not hasattr(args, "distributed"):
        return
    explicit = {"--coordinator": args.coordinator, "--num-processes": args.num_processes,
                "--process-id": args.process_id}
    given = [flag for flag, value in explicit.items() if value is not None]
    if args.distributed and given:
        raise UsageError(given[0], "--distributed finds the processes itself; give either "
                                   "--distributed or --coordinator, --num-processes and "
                                   "--process-id, not both")
    if given and len(given) < 3:
        missing = [flag for flag in explicit if flag not in given]
        raise UsageError(given[0], f"an explicit launch needs --coordinator HOST:PORT, "
                                   f"--num-processes N and --process-id I; missing "
                                   f"{' and '.join(missing)}")
    if given:
        try:
            parse_address(args.coordinator)
        except ValueError as err:
            raise UsageError("--coordinator", f"coordinator={err}") from None
        if args.num_processes < 1:
            raise UsageError("--num-processes",
                             f"num_processes={args.num_processes} must be >= 1")
        if not 0 <= args.process_id < args.num_processes:
            raise UsageError("--process-id", f"process_id={args.process_id} must be in 0.."
                                             f"{args.num_processes - 1} (--num-processes "
                                             f"{args.num_processes})")
    if args.distributed_timeout is not None:
        if not (args.distributed or given):
            raise UsageError("--distributed-timeout",
                             "is only used with --distributed or --coordinator")
        if args.distributed_timeout < 1:
            raise UsageError("--distributed-timeout",
                             f"distributed_timeout={args.distributed_timeout} must be >= 1 "
                             "second")


def check_config(cfg: Config, args=None) -> None:
    """cfg.validate() and the trainer's set-up checks (memory within --max-memory), as a
    UsageError naming the flag."""
    from jaxmvd.spec import WeightMemoryError
    from jaxmvd.trainer import check

    try:
        check(cfg, max_weight_bytes=max_weight_bytes(args))
    except WeightMemoryError as err:
        raise memory_error(err, args) from None
    except ValueError as err:
        raise usage_error(err) from None


def memory_error(err, args=None, points: int = 1) -> UsageError:
    """A WeightMemoryError in the flags' words: what sets the size (--seeds x --repeats, a
    sweep's points, --rbf-per-dim) and --max-memory, naming first the size flag that was given."""
    given = [name for name in ("num_seeds", "num_repeats", "rbf_per_dim")
             if args is not None and getattr(args, name, None) is not None]
    flag = flag_of(given[0] if given else "num_seeds")
    gib = getattr(args, "max_memory", None) or err.limit / 2**30   # as the user wrote it
    per = (f" for one point (the sweep's {points} points run in groups that fit)"
           if points > 1 else "")
    return UsageError(flag, f"--seeds {err.num_seeds} x --repeats {err.num_repeats} = "
                            f"{err.num_seeds * err.num_repeats} runs x {err.features} features "
                            f"(--rbf-per-dim {err.rbf_per_dim} ** {err.obs_dim} observation "
                            f"dims) x 2 float32 weights take {err.bytes / 2**30:.1f} GiB, more "
                            f"than --max-memory {gib:g} GiB{per}; lower --seeds, "
                            "--repeats or --rbf-per-dim, or raise --max-memory")


def usage_error(err: ValueError) -> UsageError:
    """A library ValueError as a UsageError naming the flag of the first Config field it names."""
    message = one_line(err)
    names = [f.name for f in dataclasses.fields(ConfigFields)]
    hits = [(m.start(), n) for n in names
            if (m := re.search(rf"(?<![\w-]){re.escape(n)}(?![\w-])", message))]
    return UsageError(flag_of(min(hits)[1]) if hits else "", message)


def check_out(path) -> Path:
    path = Path(path)
    if path.exists():
        raise UsageError("--out", f"{path} already exists; name a new folder")
    parent = next((p for p in [path.parent, *path.parent.parents] if p.exists()), Path("."))
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".jaxmvd-probe-", dir=parent))
    except OSError:
        raise UsageError("--out", f"cannot create {path}: {parent} is not a writable folder") \
            from None
    return path


def default_out(*parts) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    parts = [str(p).replace(":", "_") for p in parts]   # "gymnax:Reacher-misc": no ':' in paths
    base = Path("runs") / "-".join([*parts, stamp])
    path, i = base, 2
    while path.exists():
        path, i = base.with_name(f"{base.name}-{i}"), i + 1
    return path


# ----------------------------------------------------------------------------------------------
# Sweeps: comma lists of values as the axes of jaxmvd.sweep
# ----------------------------------------------------------------------------------------------
def static_fields() -> tuple:
    return tuple(f.name for f in dataclasses.fields(ConfigFields) if f.metadata.get("static"))


def sweep_plan(args):
    """(base Config, axes, point_config) from flags that take comma lists: a flag with one value
    overrides the preset, one with several is an axis. env and estimator are always axes (one
    value or more), so that every row names them; an env name means what the preset makes of
    it ('pendulum' is the paper's Pendulum-v0 under paper and authors). point_config(static
    values) is the preset's Config of that combination (`preset_config`, as `jaxmvd.run` makes
    it: with --preset authors, MVD branches from s_{t+1} and SF from s_t), the flags with one
    value overriding it; the sweep then replaces its leaf axes."""
    resolve_preset(args)
    lists = given_fields(args)
    single = {k: v[0] for k, v in lists.items() if len(v) == 1 and k not in ("env", "estimator")}
    envs_ = tuple(preset_config(args.preset, env=e).env
                  for e in lists.get("env", (ConfigFields().env,)))
    axes = dict(env=envs_, estimator=lists.get("estimator", (ConfigFields().estimator,)))
    axes.update({f.name: lists[f.name] for f in dataclasses.fields(ConfigFields)
                 if f.name in lists and len(lists[f.name]) > 1 and f.name not in axes})

    def point_config(values: dict) -> Config:
        return preset_config(args.preset, **{**single, **values})

    static = static_fields()
    cfg = point_config({n: v[0] for n, v in axes.items() if n in static})
    return cfg, axes, point_config


def check_sweep_config(cfg: Config, axes: dict, point_config=None, args=None) -> dict:
    """jaxmvd.sweeps.check_sweep (every point's config, env and memory within --max-memory), as
    a UsageError."""
    from jaxmvd.spec import WeightMemoryError
    from jaxmvd.sweeps import check_sweep

    try:
        return check_sweep(cfg, point_config=point_config,
                           max_weight_bytes=max_weight_bytes(args), **axes)
    except WeightMemoryError as err:
        raise memory_error(err, args, points=math.prod(len(v) for v in axes.values())) \
            from None
    except ValueError as err:
        raise usage_error(err) from None
