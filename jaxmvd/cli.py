"""The command-line plumbing shared by `jaxmvd.run`, `jaxmvd.reproduce` (and every other
`python -m jaxmvd.*` command): one flag per `Config` field, presets, usage errors as one line with
exit status 2, progress on stderr, Ctrl-C that stops at the next chunk, the Table-2 lines.

Each command is a thin module over this one; no command imports another.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import os
import re
import signal
import sys
import tempfile
import threading
import time
import typing
import warnings
from pathlib import Path

from jaxmvd import distributed
from jaxmvd.config import (ACTIVATIONS, ALGORITHMS, BRANCH_STATES, MAX_WEIGHT_BYTES, OPTIMIZERS,
                           PARAMETRISATIONS, PROBES, SIGMA_SCHEDULES, Config)
from jaxmvd.distributed import DEFAULT_AUTO_TIMEOUT, DEFAULT_TIMEOUT, parse_address
from jaxmvd.estimators import ESTIMATORS, check_kind
from jaxmvd.plots import plural, runs_text

PRESETS = ("paper", "authors", "a2c", "none")
# Flags whose name is not the field's name with dashes.
FLAG_NAMES = {"num_seeds": "seeds", "num_repeats": "repeats"}
FIELD_HELP = {
    "env": "environment (an envs.make name); with --preset paper, 'pendulum' and "
           "'Pendulum-v1' mean the paper's Pendulum-v0",
    "estimator": f"actor-gradient estimator, or a comma list of them to compare "
                 f"({', '.join(ESTIMATORS)})",
    "num_seeds": "independent seeds (the units of the 95%% CI)",
    "num_repeats": "repeats of each seed",
    "epochs": "training episodes per run",
    "episode_length": "steps per episode; none = the env's registered time limit",
    "gamma": "discount factor",
    "actor_lr": "actor SGD step size",
    "critic_lr": "critic SGD step size",
    "max_grad_norm": "clip each update to this global norm; none = no clipping",
    "sigma_init": "policy std at the first epoch",
    "sigma_final": "policy std at the last epoch; with --sigma-schedule learn, its floor",
    "sigma_schedule": "anneal sigma ('std') or sigma^2 ('variance') linearly, or learn it "
                      "('learn': the estimator's gradient for the std, step --sigma-lr on "
                      "log sigma)",
    "sigma_lr": "SGD step size of log sigma (--sigma-schedule learn only)",
    "switch_estimator": "estimator used from --switch-epoch on (none = no switch; one of "
                        f"{', '.join(ESTIMATORS)})",
    "switch_epoch": "first epoch of --switch-estimator, in 1..epochs-1 (none = no switch)",
    "rbf_per_dim": "RBF centres per observation dimension",
    "rbf_width": "RBF kernel width sigma_r",
    "mvd_constant": "scale the MVD update by c = 1/(sqrt(2 pi) sigma), as the paper writes",
    "bootstrap_on_truncation": "bootstrap V(s') when the time limit ends an episode",
    "critic_first": "MVD branches use the critic already updated this step (authors' code)",
    "grad_variance_samples": "gradient estimates per epoch for the variance probe",
    "mvd_branch_state": "where the MVD/pathwise branches a+- are stepped from: 'current' = s_t "
                        "(Algorithm 2) or 'next' = s_{t+1} (the authors' code); not for SF",
    "probe": "variance probe: 'frozen' = everything at the epoch's first state (the paper) or "
             "'mixed' = env stepped from the previous episode's last state (the authors' code)",
    "policy": "parametrisation of the policy's mean: 'rbf' (the paper's), 'linear' (raw "
              "observation plus bias) or 'mlp' (--hidden, --activation)",
    "critic": "parametrisation of the critic V(s): 'rbf', 'linear' or 'mlp'",
    "hidden": "the MLP's hidden layer sizes, e.g. 64,64 (in a sweep: 64x64,32 sweeps two "
              "shapes)",
    "activation": "the MLP's activation",
    "actor_optimizer": "optax optimiser of the actor (and of a learned log sigma), scaled by "
                       "--actor-lr",
    "critic_optimizer": "optax optimiser of the critic, scaled by --critic-lr",
    "algorithm": "'ac', the paper's one-sample online actor-critic (an epoch is an episode), "
                 "or 'a2c', the batched advantage actor-critic (jaxmvd.algorithms.a2c; --preset a2c "
                 "gives its usual settings)",
    "num_envs": "a2c: envs stepped side by side in each run",
    "rollout_length": "a2c: steps of each env per update",
    "gae_lambda": "a2c: GAE(lambda) of the critic's targets and SF's advantages (0 = one-step "
                  "TD target, 1 = the return)",
    "normalize_advantage": "a2c: normalise SF's advantages (and MVD's Q+ - Q-) over the batch",
    "branch_horizon": "a2c: steps each MVD branch runs under the policy before it bootstraps",
}
# str fields with a fixed set of values: the flag offers exactly these
CHOICES = {"sigma_schedule": SIGMA_SCHEDULES, "mvd_branch_state": BRANCH_STATES,
           "probe": PROBES, "algorithm": ALGORITHMS}
# the general path's fields (`jaxmvd.algorithms.ac_general`): str choices, and the MLP's layer sizes
GENERAL_CHOICES = {"policy": PARAMETRISATIONS, "critic": PARAMETRISATIONS,
                   "activation": ACTIVATIONS, "actor_optimizer": OPTIMIZERS,
                   "critic_optimizer": OPTIMIZERS}
CHOICES.update(GENERAL_CHOICES)
TARGET_CHUNKS = 50        # jitted chunks per cell: a chunk costs one dispatch, nothing more
PROGRESS_SECONDS = 2.0    # at most one progress line this often (the first and last always)
EXIT_ERROR, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130


class UsageError(Exception):
    """A bad flag or value: `flag` and a one-line message of what is allowed."""

    def __init__(self, flag: str, message: str):
        super().__init__(f"argument {flag}: {message}" if flag else message)


class Parser(argparse.ArgumentParser):
    """argparse whose errors are one line on stderr and exit status 2 (no usage block)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {_one_line(message)} (see --help)\n")


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def flag_of(name: str) -> str:
    return "--" + FLAG_NAMES.get(name, name).replace("_", "-")


# ----------------------------------------------------------------------------------------------
# Flags: one per Config field, their defaults those of the preset
# ----------------------------------------------------------------------------------------------
def _parse_int(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def _parse_float(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def _parse_gib(text):
    x = _parse_float(text)
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a number of GiB > 0")
    return x


def max_weight_bytes(args) -> int:
    """--max-memory GiB as the library's max_weight_bytes (default MAX_WEIGHT_BYTES)."""
    gib = getattr(args, "max_memory", None)
    return MAX_WEIGHT_BYTES if gib is None else max(1, int(gib * 2**30))


def _optional(parse):
    def parse_or_none(text):
        return None if text.lower() == "none" else parse(text)
    return parse_or_none


def parse_estimator(text: str) -> str:
    try:
        check_kind(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{err} or none") from None
    return text


def parse_estimators(text: str) -> tuple:
    kinds = tuple(k.strip() for k in text.split(","))
    for k in kinds:
        try:
            check_kind(k)
        except ValueError as err:
            raise argparse.ArgumentTypeError(f"{err} (or a comma list such as sf,mvd)") from None
    if len(set(kinds)) != len(kinds):
        raise argparse.ArgumentTypeError(f"{text!r} lists an estimator twice")
    return kinds


def _show(value) -> str:
    """A default as it is typed on the command line: none, true, 0.0001."""
    if value is None or isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, tuple):  # hidden
        return ",".join(map(str, value))
    return str(value)


def _parse_bool(text):
    if text.lower() in ("true", "yes", "1"):
        return True
    if text.lower() in ("false", "no", "0"):
        return False
    raise argparse.ArgumentTypeError(f"{text!r} is not true or false")


def _choice(choices):
    def parse(text):
        if text not in choices:
            raise argparse.ArgumentTypeError(f"{text!r} is not one of {', '.join(choices)}")
        return text
    return parse


def parse_hidden(text: str, sep: str = ",") -> tuple:
    """'64,64' (or '64x64') -> (64, 64): the MLP's hidden layer sizes, each >= 1."""
    try:
        sizes = tuple(int(x) for x in text.replace("x", sep).split(sep))
        assert sizes and all(n >= 1 for n in sizes)
    except (ValueError, AssertionError):
        raise argparse.ArgumentTypeError(
            f"{text!r} must be layer sizes >= 1 separated by {sep!r}, e.g. 64{sep}64") from None
    return sizes


def _parse_hidden_list(text: str) -> tuple:
    """A sweep's hidden axis: '64x64,32' -> ((64, 64), (32,))."""
    return tuple(parse_hidden(item, "x") for item in text.split(","))


def _env_name(text):
    """An env name: one of envs.NAMES or "gymnax:ID" / "brax:ID" (the id is checked when the
    env is made, before anything compiles)."""
    import envs
    try:
        envs.check_name(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def _comma_list(parse):
    """A flag's value as a comma list of values, each parsed by `parse`: a tuple."""
    def parse_list(text):
        items = [t.strip() for t in text.split(",")]
        if any(not t for t in items):
            raise argparse.ArgumentTypeError(f"{text!r} has an empty item")
        values = tuple(parse(t) for t in items)
        if len(set(map(repr, values))) != len(values):
            raise argparse.ArgumentTypeError(f"{text!r} lists a value twice")
        return values
    return parse_list


def add_config_flags(parser: argparse.ArgumentParser, exclude=(), lists: bool = False) -> None:
    """A flag for every Config field (all default None: 'take the preset's value'). lists: every
    flag takes a comma list of values (a tuple), booleans as true/false (for sweeps)."""
    import envs

    hints = typing.get_type_hints(Config)
    paper, plain = Config.paper(), Config()
    group = parser.add_argument_group("configuration (one flag per Config field" +
                                      ("; a comma list of values sweeps it)" if lists else ")"))
    for f in dataclasses.fields(Config):
        if f.name in exclude:
            continue
        hint = hints[f.name]
        optional = type(None) in typing.get_args(hint)
        base = next((a for a in typing.get_args(hint) if a is not type(None)), hint)
        default = _show(getattr(plain if f.name == "env" else paper, f.name))
        if f.name != "env" and getattr(paper, f.name) != getattr(plain, f.name):
            default += f"; --preset none: {_show(getattr(plain, f.name))}"
        help_text = f"{FIELD_HELP.get(f.name, f.name)} (default: {default})"
        kw = dict(dest=f.name, default=None, help=help_text)
        if lists:
            if f.name == "estimator":
                kw.update(type=parse_estimators, metavar="KIND[,KIND...]")
            else:
                if f.name == "env":
                    parse, meta = _env_name, "NAME"
                elif f.name in CHOICES:
                    parse, meta = _choice(CHOICES[f.name]), "NAME"
                elif f.name in GENERAL_CHOICES:
                    parse, meta = _choice(GENERAL_CHOICES[f.name]), "NAME"
                elif f.name == "hidden":
                    group.add_argument(flag_of(f.name), type=_parse_hidden_list,
                                       metavar="NxN[,NxN...]", **kw)
                    continue
                elif f.name == "switch_estimator":
                    parse, meta = _optional(parse_estimator), "KIND|none"
                elif base is str:   # a str field without a fixed set: taken as written
                    parse, meta = str, "TEXT"
                elif base is bool:
                    parse, meta = _parse_bool, "BOOL"
                else:
                    parse = _parse_int if base is int else _parse_float
                    meta = ("N" if base is int else "X") + ("|none" if optional else "")
                    parse = _optional(parse) if optional else parse
                kw.update(type=_comma_list(parse), metavar=f"{meta}[,{meta}...]")
            group.add_argument(flag_of(f.name), **kw)
            continue
        if f.name == "estimator":
            kw.update(type=parse_estimators, metavar="KIND[,KIND...]")
        elif f.name == "switch_estimator":
            kw.update(type=_optional(parse_estimator), metavar="KIND|none")
        elif f.name == "env":
            kw.update(type=_env_name, metavar="NAME")
            kw["help"] += (f"; one of {', '.join(envs.NAMES)}, or gymnax:ID / brax:ID for any "
                           "id gymnax or brax registers")
        elif f.name in CHOICES:
            kw.update(choices=CHOICES[f.name])
        elif f.name == "hidden":
            kw.update(type=parse_hidden, metavar="N[,N...]")
        elif base is bool:
            kw.update(action=argparse.BooleanOptionalAction)
        elif base in (int, float):
            parse = _parse_int if base is int else _parse_float
            kw.update(type=_optional(parse) if optional else parse,
                      metavar=("N" if base is int else "X") + ("|none" if optional else ""))
        group.add_argument(flag_of(f.name), **kw)


def add_common_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", choices=PRESETS, default=None,
                        help="defaults for the flags not given: the paper's Table 2 settings "
                             "(Config.paper), the authors' public code with its slips "
                             "(Config.authors_code), the batched actor-critic's usual settings "
                             "(Config.a2c) or Config's own (default: paper, or a2c when "
                             "--algorithm a2c is given)")
    parser.add_argument("--seed", type=_parse_int, default=0,
                        help="root PRNG seed; run (seed i, repeat j) uses "
                             "fold_in(fold_in(key, i), j) (default: 0)")
    parser.add_argument("--max-memory", type=_parse_gib, default=None, metavar="GIB",
                        help="the most the runs' float32 weights (actor and critic) of one "
                             "computation may take, in GiB; --seeds x --repeats (x a sweep's "
                             "points, which run in groups that fit) x the features "
                             "(--rbf-per-dim ** observation dims) x 8 bytes (default: "
                             f"{MAX_WEIGHT_BYTES / 2**30:g})")
    parser.add_argument("--chunk-epochs", type=_parse_int, default=None, metavar="N",
                        help="epochs per jitted chunk, i.e. per progress update; results do not "
                             f"depend on it (default: about epochs/{TARGET_CHUNKS})")


def add_distributed_flags(parser: argparse.ArgumentParser) -> None:
    """--distributed, or --coordinator/--num-processes/--process-id: one program over several
    processes and hosts (jax.distributed; docs/distributed.md)."""
    group = parser.add_argument_group(
        "several processes or hosts (jax.distributed; see docs/distributed.md)")
    group.add_argument("--distributed", action="store_true",
                       help="join a multi-process run whose processes JAX finds itself (a SLURM "
                            "or Open MPI job: start one process per host or GPU with srun / "
                            "mpirun); the runs are sharded over the devices of all processes, "
                            "process 0 writes the folder and prints")
    group.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                       help="an explicit multi-process launch: the address of process 0, where "
                            "it listens (with --num-processes and --process-id)")
    group.add_argument("--num-processes", type=_parse_int, default=None, metavar="N",
                       help="processes in an explicit launch (with --coordinator)")
    group.add_argument("--process-id", type=_parse_int, default=None, metavar="I",
                       help="this process's id in 0..N-1 in an explicit launch; 0 is the "
                            "coordinator (with --coordinator)")
    group.add_argument("--distributed-timeout", type=_parse_int, default=None, metavar="SECONDS",
                       help="give up, with one line naming the address, when the processes "
                            "have not all met within this time (default: "
                            f"{DEFAULT_TIMEOUT} with --coordinator, {DEFAULT_AUTO_TIMEOUT} "
                            "with --distributed)")


def preset_config(preset: str, **fields) -> Config:
    """The Config a --preset makes of the given fields (env and estimator among them): every
    command builds its cells here, so one preset means one config everywhere."""
    if preset == "authors":
        return Config.authors_code(**fields)
    if preset == "a2c":
        return Config.a2c(**fields)
    return Config.paper(**fields) if preset == "paper" else Config(**fields)


def resolve_preset(args) -> str:
    """args.preset, where it was not given: "a2c" with --algorithm a2c (its usual settings come
    with it), else "paper". Sets it on args and returns it."""
    if args.preset is None:
        algorithm = getattr(args, "algorithm", None)
        algorithms = algorithm if isinstance(algorithm, tuple) else (algorithm,)
        args.preset = "a2c" if "a2c" in algorithms else "paper"
    return args.preset


def make_config(args, env=None, estimator=None) -> Config:
    """The Config of one cell: the preset, overridden by the flags that were given."""
    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(Config)
             if getattr(args, f.name, None) is not None}
    given["env"] = env or given.get("env") or Config().env
    given["estimator"] = estimator or Config().estimator
    return preset_config(resolve_preset(args), **given)


def check_args(args) -> None:
    if not 0 <= args.seed < 2**32:
        raise UsageError("--seed", f"seed={args.seed} must be an integer in [0, 2**32)")
    if args.chunk_epochs is not None and args.chunk_epochs < 1:
        raise UsageError("--chunk-epochs", f"chunk_epochs={args.chunk_epochs} must be >= 1")
    check_distributed_args(args)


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
    from jaxmvd.trainer import WeightMemoryError, check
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
    message = _one_line(err)
    names = [f.name for f in dataclasses.fields(Config)]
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
# Training with progress on stderr, stopping at the next chunk on Ctrl-C
# ----------------------------------------------------------------------------------------------
@contextlib.contextmanager
def terminate_as_interrupt():
    """SIGTERM raises KeyboardInterrupt, so that a killed run too leaves no half-written folder."""
    def handler(signum, frame):
        raise KeyboardInterrupt("terminated")

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def stop_at_next_chunk(stream=None):
    """The first Ctrl-C asks the training to stop at the end of the current chunk (a
    KeyboardInterrupt from the progress callback); a second one interrupts at once."""
    state, stream = {"requested": False}, stream or sys.stderr

    def handler(signum, frame):
        state["requested"] = True
        signal.signal(signal.SIGINT, signal.default_int_handler)
        print("interrupt: stopping after the current chunk (Ctrl-C again to stop now)",
              file=stream, flush=True)

    if threading.current_thread() is not threading.main_thread():
        yield state
        return
    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield state
    finally:
        signal.signal(signal.SIGINT, previous)


def auto_chunk(epochs: int, target_chunks: int = TARGET_CHUNKS) -> int:
    """About epochs/target_chunks epochs per chunk; a divisor of epochs where one is near,
    since a shorter last chunk is compiled again."""
    size = max(1, math.ceil(epochs / target_chunks))
    divisor = max(d for d in range(1, size + 1) if epochs % d == 0)
    return divisor if 4 * divisor >= size else size


def _fmt_seconds(s) -> str:
    if s is None:
        return "--"
    s = int(round(s))
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class Progress:
    """train's callback: a line on `stream` after the first chunk, then at most every
    PROGRESS_SECONDS, and after the last; raises KeyboardInterrupt once a stop is requested."""

    def __init__(self, label: str, stop: dict, stream=None, every=PROGRESS_SECONDS):
        self.label, self.stop, self.every = label, stop, every
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.first = self.printed = None
        self.epochs_done = 0

    def __call__(self, info: dict) -> None:
        now, done, total = time.perf_counter(), info["epochs_done"], info["epochs"]
        self.epochs_done = done
        if self.stop["requested"]:
            raise KeyboardInterrupt
        eta = None
        if self.first is None:
            self.first = (now, done)
        if info.get("run_seconds") and done:  # training time so far, compile time left out
            eta = info["run_seconds"] / done * (total - done)
        elif done > self.first[1]:
            eta = (now - self.first[0]) / (done - self.first[1]) * (total - done)
        if self.printed is None or done == total or now - self.printed >= self.every:
            self.printed = now
            width = len(str(total))
            print(f"{self.label}: epoch {done:>{width}}/{total}  return {info['mean_return']:9.2f}"
                  f"  elapsed {_fmt_seconds(now - self.start):>6}  ETA {_fmt_seconds(eta):>6}",
                  file=self.stream, flush=True)


def cell_label(cfg: Config) -> str:
    return f"{cfg.env} {cfg.cell_name}"


def train_cells(cfgs, seed: int, chunk_epochs=None, stream=None, prefix=lambda i: "",
                max_weight_bytes: int = MAX_WEIGHT_BYTES):
    """Train each Config in turn with progress lines; KeyboardInterrupt after a Ctrl-C.

    Returns the Results. On an interrupt, the message names the cell and epoch reached.
    """
    import jax

    from jaxmvd import train

    results, stream = [], stream or info_stream()
    with stop_at_next_chunk(stream) as stop:
        for i, cfg in enumerate(cfgs):
            label = prefix(i) + cell_label(cfg)
            chunk = chunk_epochs or auto_chunk(cfg.epochs)
            print(f"{label}: {runs_text(cfg)}; compiling, then chunks of "
                  f"{plural(min(chunk, cfg.epochs), 'epoch')}",
                  file=stream, flush=True)
            progress = Progress(label, stop, stream)
            try:
                results.append(train(cfg, jax.random.key(seed), chunk_epochs=chunk,
                                     callback=progress, max_weight_bytes=max_weight_bytes))
            except KeyboardInterrupt:
                raise KeyboardInterrupt(f"{label} at epoch {progress.epochs_done}/{cfg.epochs}")
            report_diverged(results[-1], stream)
    return results


def report_diverged(result, stream=None) -> None:
    from jaxmvd.trainer import DIVERGENCE_BOUND
    for run in result.diverged_runs():
        print(f"warning: {cell_label(result.config)}: seed {run['seed']} repeat {run['repeat']} "
              f"diverged (NaN, inf or a return or weight beyond |x| > {DIVERGENCE_BOUND:g}) in "
              f"epoch {run['epoch'] + 1} of {result.config.epochs} "
              f"(diverged_epoch={run['epoch']}); left out of the summary",
              file=stream or info_stream(), flush=True)


def quiet_nan_statistics() -> None:
    """Silence NumPy's warnings about all-NaN slices: diverged runs are NaN on purpose, are
    reported on their own, and leave a NaN (written as null) only where no run is left."""
    warnings.filterwarnings("ignore", message="Mean of empty slice", category=RuntimeWarning)
    warnings.filterwarnings("ignore", message="Degrees of freedom <= 0", category=RuntimeWarning)


def table_header(last: int = 100) -> str:
    return (f"{'env':<12} {'estimator':<14} {f'reward (last {last}) ± 95% CI':>28}  "
            f"{'CPU s/epoch':>11}  {'compile s':>9}  {'diverged':>8}")


NO_CI = "n/a"
NO_CI_NOTE = ("± n/a: a 95% CI needs at least 2 seeds (or, with --seeds 1, 2 repeats) whose "
              "runs did not diverge")


def _ci(x) -> str:
    """A CI half-width, or 'n/a' where there is none (fewer than 2 seeds: NO_CI_NOTE says why)."""
    return f"{x:.1f}" if math.isfinite(x) else NO_CI


def table_line(result) -> str:
    s = result.summary()
    reward = f"{s['reward_mean']:.1f} ± {_ci(s['reward_ci95'])}"
    return (f"{s['env']:<12} {s['estimator']:<14} {reward:>28}  "
            f"{s['cpu_seconds_per_epoch']:>11.4f}  {s['compile_seconds']:>9.1f}  "
            f"{len(s['diverged_runs']):>4}/{s['num_runs']:<3}")


def usage_exit(prog: str, err: UsageError) -> int:
    print(f"{prog}: error: {_one_line(err)} (see --help)", file=sys.stderr)
    return EXIT_USAGE


def interrupted_exit(prog: str, err: KeyboardInterrupt) -> int:
    where = f" ({err})" if str(err) else ""
    print(f"{prog}: interrupted{where}; no output folder written", file=sys.stderr, flush=True)
    return EXIT_INTERRUPTED


# ----------------------------------------------------------------------------------------------
# Sweeps: comma lists of values as the axes of jaxmvd.sweep
# ----------------------------------------------------------------------------------------------
def sweep_plan(args):
    """(base Config, axes, point_config) from flags that take comma lists: a flag with one value
    overrides the preset, one with several is an axis. env and estimator are always axes (one
    value or more), so that every row names them; an env name means what the preset makes of
    it ('pendulum' is the paper's Pendulum-v0 under paper and authors). point_config(static
    values) is the preset's Config of that combination (`preset_config`, as `jaxmvd.run` makes it: with
    --preset authors, MVD branches from s_{t+1} and SF from s_t), the flags with one value
    overriding it; the sweep then replaces its leaf axes."""
    resolve_preset(args)
    lists = {f.name: getattr(args, f.name) for f in dataclasses.fields(Config)
             if getattr(args, f.name, None) is not None}
    single = {k: v[0] for k, v in lists.items() if len(v) == 1 and k not in ("env", "estimator")}
    envs_ = tuple(preset_config(args.preset, env=e).env
                  for e in lists.get("env", (Config().env,)))
    axes = dict(env=envs_, estimator=lists.get("estimator", (Config().estimator,)))
    axes.update({f.name: lists[f.name] for f in dataclasses.fields(Config)
                 if f.name in lists and len(lists[f.name]) > 1 and f.name not in axes})

    def point_config(values: dict) -> Config:
        return preset_config(args.preset, **{**single, **values})

    cfg = point_config({n: v[0] for n, v in axes.items() if n in _static_fields()})
    return cfg, axes, point_config


def _static_fields():
    return tuple(f.name for f in dataclasses.fields(Config) if f.metadata.get("static"))


def check_sweep_config(cfg: Config, axes: dict, point_config=None, args=None) -> dict:
    """jaxmvd.sweeps.check_sweep (every point's config, env and memory within --max-memory), as
    a UsageError."""
    from jaxmvd.sweeps import check_sweep
    from jaxmvd.trainer import WeightMemoryError
    try:
        return check_sweep(cfg, point_config=point_config,
                           max_weight_bytes=max_weight_bytes(args), **axes)
    except WeightMemoryError as err:
        raise memory_error(err, args, points=math.prod(len(v) for v in axes.values())) \
            from None
    except ValueError as err:
        raise usage_error(err) from None


def _show_value(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return _show(v)


class SweepProgress:
    """sweep's callback: a Progress per computation, labelled [i/n] env estimator."""

    def __init__(self, stop: dict, stream=None):
        self.stop, self.stream = stop, stream or sys.stderr
        self.current, self.progress, self.where = None, None, ""

    def __call__(self, info: dict) -> None:
        if info["computation"] != self.current:
            self.current = info["computation"]
            label = f"[{info['computation']}/{info['computations']}] {info['label']}"
            self.progress = Progress(label, self.stop, self.stream)
        self.where = (f"computation {info['computation']}/{info['computations']} "
                      f"({info['label']}) at epoch {info['epochs_done']}/{info['epochs']}")
        self.progress(info)


def train_sweep(cfg: Config, axes: dict, seed: int, chunk_epochs=None, stream=None,
                point_config=None, max_weight_bytes: int = MAX_WEIGHT_BYTES):
    """jaxmvd.sweep with progress lines on `stream`; KeyboardInterrupt after a Ctrl-C."""
    import jax

    from jaxmvd.sweeps import _plan, sweep

    stream = stream or info_stream()
    points = math.prod(len(v) for v in axes.values())
    computations = sum(len(plan[3]) for plan in _plan(cfg, axes, None, max_weight_bytes,
                                                      point_config)[1])
    chunk = chunk_epochs or auto_chunk(cfg.epochs)
    shape = " x ".join(f"{k} {len(v)}" for k, v in axes.items() if len(v) > 1) or "1 point"
    print(f"sweep: {plural(points, 'point')} ({shape}) x {runs_text(cfg)} in "
          f"{plural(computations, 'computation')}; compiling, then chunks of "
          f"{plural(min(chunk, cfg.epochs), 'epoch')}", file=stream, flush=True)
    with stop_at_next_chunk(stream) as stop:
        progress = SweepProgress(stop, stream)
        try:
            result = sweep(cfg, jax.random.key(seed), chunk_epochs=chunk, callback=progress,
                           point_config=point_config, max_weight_bytes=max_weight_bytes,
                           **axes)
        except KeyboardInterrupt:
            raise KeyboardInterrupt(progress.where or "while compiling")
    for _, point in result.points():
        report_diverged(point, stream)
    return result


def _fmt_reward(x) -> str:
    """One decimal, or three significant digits for a number too large to read that way."""
    return f"{x:.1f}" if not math.isfinite(x) or abs(x) < 1e6 else f"{x:.3g}"


def sweep_table(result, last: int = 100) -> list[str]:
    """One line per point: the axis values, reward ± 95% CI, diverged runs; '*' marks the best
    point of each (env, estimator)."""
    rows = result.summary(last)
    names = list(result.axes)
    best = set()
    for key in {(r["env"], r["estimator"]) for r in rows}:
        ok = [i for i, r in enumerate(rows) if (r["env"], r["estimator"]) == key
              and math.isfinite(r["reward_mean"])]
        if ok:
            best.add(max(ok, key=lambda i: rows[i]["reward_mean"]))
    cells = [[_show_value(r[n]) for n in names] for r in rows]
    widths = [max([len(n)] + [len(c[j]) for c in cells]) for j, n in enumerate(names)]
    reward_head = f"reward (last {min(last, result.config.epochs)}) ± 95% CI"
    lines = ["  ".join(n.ljust(w) for n, w in zip(names, widths)) +
             f"  {reward_head:>28}  {'diverged':>8}  best"]
    for i, (r, c) in enumerate(zip(rows, cells)):
        ci = _fmt_reward(r['reward_ci95']) if math.isfinite(r['reward_ci95']) else NO_CI
        reward = f"{_fmt_reward(r['reward_mean'])} ± {ci}"
        lines.append("  ".join(x.ljust(w) for x, w in zip(c, widths)) +
                     f"  {reward:>28}  {len(r['diverged_runs']):>4}/{r['num_runs']:<3}"
                     f"  {'*' if i in best else ''}".rstrip())
    if any(not math.isfinite(r["reward_ci95"]) and math.isfinite(r["reward_mean"])
           for r in rows):
        lines.append(NO_CI_NOTE)
    return lines


# ----------------------------------------------------------------------------------------------
# Starting a command
# ----------------------------------------------------------------------------------------------
def command_parser(prog: str, description: str, epilog: str, out_default: str,
                   exclude=(), lists: bool = False) -> Parser:
    """The flags every command shares: every Config field (less `exclude`; comma lists of
    values if `lists`), --preset, --seed, --chunk-epochs, --no-compile-cache, --out and the
    multi-process flags."""
    parser = Parser(prog=prog, allow_abbrev=False, description=description, epilog=epilog)
    add_config_flags(parser, exclude=exclude, lists=lists)
    add_common_flags(parser)
    add_compile_cache_flag(parser)
    parser.add_argument("--out", default=None, metavar="DIR",
                        help=f"output folder, which must not exist (default: {out_default}); "
                             "with several processes, process 0 writes it")
    add_distributed_flags(parser)
    return parser


def add_compile_cache_flag(parser: argparse.ArgumentParser) -> None:
    from jaxmvd.backend import NO_CACHE_VARIABLE, default_cache_dir
    parser.add_argument("--no-compile-cache", action="store_true",
                        help="do not use JAX's persistent compilation cache (default: on, in "
                             f"{default_cache_dir()}; {NO_CACHE_VARIABLE}=1 turns it off too)")


def use_compile_cache(args) -> None:
    """JAX's persistent compilation cache in the per-user folder, unless --no-compile-cache or
    JAXMVD_NO_COMPILE_CACHE: a second invocation loads the executables the first compiled. A
    cache folder that cannot be created only costs the compile time."""
    from jaxmvd import backend
    if getattr(args, "no_compile_cache", False) or backend.compile_cache_disabled_by_env():
        return
    try:
        backend.enable_compilation_cache()
    except OSError as err:
        print(f"warning: no compilation cache ({_one_line(err)})", file=sys.stderr)


# ----------------------------------------------------------------------------------------------
# Several processes: join, and let only process 0 speak
# ----------------------------------------------------------------------------------------------
class _Null:
    def write(self, text):
        return len(text)

    def flush(self):
        pass


def info_stream():
    """Where progress and warnings go: stderr in process 0 (or a single process), nowhere in the
    others, which print only errors."""
    return sys.stderr if distributed.is_main_process() else _Null()


def join_processes(args, prog: str) -> bool:
    """With --distributed or --coordinator: join the multi-process runtime (bounded by
    --distributed-timeout; one line naming the address and exit status 1 past it) and keep the
    stdout of process 0 for our own lines. Returns whether this process writes and prints.
    Raises DistributedError (one line) when JAX refuses to start."""
    if not (getattr(args, "distributed", False) or getattr(args, "coordinator", None)):
        return True
    distributed.initialize(args.coordinator, args.num_processes, args.process_id,
                           timeout=args.distributed_timeout)
    main = distributed.is_main_process()
    _own_stdout(main)
    return main


def _own_stdout(main: bool) -> None:
    """Gloo, the CPU collectives, writes '[Gloo] Rank 0 is connected to 1 peer ranks...' straight
    to file descriptor 1. Process 0: descriptor 1 now goes to stderr, and Python's sys.stdout to
    the real stdout, which thus holds only our table. Other processes: descriptor 1 goes to
    /dev/null (they print nothing but errors, on stderr)."""
    sys.stdout.flush()
    if main:
        real = os.dup(1)
        os.dup2(2, 1)
        sys.stdout = os.fdopen(real, "w", encoding=sys.stdout.encoding,
                               errors=sys.stdout.errors, buffering=1)
    else:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.close(null)


def leave_processes() -> None:
    """The end of a multi-process command: a barrier with the other processes, so that process 0
    (which hosts the coordinator) is not gone while another still needs it."""
    distributed.shutdown()


def distributed_exit(prog: str, err: Exception) -> int:
    print(f"{prog}: error: {_one_line(err)}", file=sys.stderr, flush=True)
    return EXIT_ERROR


def run_command(args, prog: str, out, work, write):
    """What every command does once its arguments are checked: join the processes (with
    --distributed or --coordinator), run `work()` with Ctrl-C and SIGTERM as a clean stop, and
    in process 0 write its result into `out`, whole or not at all, with `write(folder, result)`.

    Returns (exit status, result, main): status is None when all went well (the caller then
    prints, in the main process only), else the code to exit with, after one line on stderr."""
    try:
        main = join_processes(args, prog)
    except distributed.DistributedError as err:
        return distributed_exit(prog, err), None, False
    try:
        with terminate_as_interrupt():
            result = work()
            if main:
                from jaxmvd.output import atomic_folder
                with atomic_folder(out) as tmp:
                    write(tmp, result)
    except KeyboardInterrupt as err:
        return interrupted_exit(prog, err), None, main
    finally:
        leave_processes()
    return None, result, main


def shown_command(prog: str, argv=None) -> list:
    """The command as it was typed, less --out DIR (no path of this machine in a generated
    document)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    shown, skip = [], False
    for a in argv:
        if skip or a.startswith("--out="):
            skip = False
            continue
        if a == "--out":
            skip = True
            continue
        shown.append(a)
    return prog.split() + shown


def start_command(build, argv):
    """What every command does first: parse argv with the parser `build()` makes, quiet the NaN
    statistics warnings, turn on the persistent compilation cache. (One CPU device per core is `import jaxmvd`'s doing:
    `jaxmvd.backend.use_all_cores`.) Returns (args, prog)."""
    parser = build()
    args = parser.parse_args(argv)
    if hasattr(args, "preset"):
        resolve_preset(args)
    quiet_nan_statistics()
    use_compile_cache(args)
    return args, parser.prog
