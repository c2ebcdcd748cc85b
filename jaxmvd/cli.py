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

from jaxmvd.config import BRANCH_STATES, PROBES, SIGMA_SCHEDULES, Config
from jaxmvd.estimators import ESTIMATORS, check_kind
from jaxmvd.plots import plural, runs_text

PRESETS = ("paper", "authors", "none")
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
    "sigma_final": "policy std at the last epoch",
    "sigma_schedule": "anneal sigma ('std') or sigma^2 ('variance') linearly",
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
}
# str fields with a fixed set of values: the flag offers exactly these
CHOICES = {"sigma_schedule": SIGMA_SCHEDULES, "mvd_branch_state": BRANCH_STATES,
           "probe": PROBES}
TARGET_CHUNKS = 50        # jitted chunks per cell: a chunk costs one dispatch, nothing more
PROGRESS_SECONDS = 2.0    # at most one progress line this often (the first and last always)
EXIT_USAGE, EXIT_INTERRUPTED = 2, 130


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


def _optional(parse):
    def parse_or_none(text):
        return None if text.lower() == "none" else parse(text)
    return parse_or_none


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
    return str(value)


def add_config_flags(parser: argparse.ArgumentParser, exclude=()) -> None:
    """A flag for every Config field (all default None: 'take the preset's value')."""
    import envs

    hints = typing.get_type_hints(Config)
    paper, plain = Config.paper(), Config()
    group = parser.add_argument_group("configuration (one flag per Config field)")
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
        if f.name == "estimator":
            kw.update(type=parse_estimators, metavar="KIND[,KIND...]")
        elif f.name == "env":
            kw.update(choices=envs.NAMES, metavar="NAME")
            kw["help"] += f"; one of {', '.join(envs.NAMES)}"
        elif f.name in CHOICES:
            kw.update(choices=CHOICES[f.name])
        elif base is bool:
            kw.update(action=argparse.BooleanOptionalAction)
        elif base in (int, float):
            parse = _parse_int if base is int else _parse_float
            kw.update(type=_optional(parse) if optional else parse,
                      metavar=("N" if base is int else "X") + ("|none" if optional else ""))
        group.add_argument(flag_of(f.name), **kw)


def add_common_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", choices=PRESETS, default="paper",
                        help="defaults for the flags not given: the paper's Table 2 settings "
                             "(Config.paper), the authors' public code with its slips "
                             "(Config.authors_code) or Config's own (default: paper)")
    parser.add_argument("--seed", type=_parse_int, default=0,
                        help="root PRNG seed; run (seed i, repeat j) uses "
                             "fold_in(fold_in(key, i), j) (default: 0)")
    parser.add_argument("--chunk-epochs", type=_parse_int, default=None, metavar="N",
                        help="epochs per jitted chunk, i.e. per progress update; results do not "
                             f"depend on it (default: about epochs/{TARGET_CHUNKS})")


def make_config(args, env=None, estimator=None) -> Config:
    """The Config of one cell: the preset, overridden by the flags that were given."""
    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(Config)
             if getattr(args, f.name, None) is not None}
    given["env"] = env or given.get("env") or Config().env
    given["estimator"] = estimator or Config().estimator
    if args.preset == "authors":
        return Config.authors_code(**given)
    return Config.paper(**given) if args.preset == "paper" else Config(**given)


def check_args(args) -> None:
    if not 0 <= args.seed < 2**32:
        raise UsageError("--seed", f"seed={args.seed} must be an integer in [0, 2**32)")
    if args.chunk_epochs is not None and args.chunk_epochs < 1:
        raise UsageError("--chunk-epochs", f"chunk_epochs={args.chunk_epochs} must be >= 1")


def check_config(cfg: Config) -> None:
    """cfg.validate() and the trainer's set-up checks, as a UsageError naming the flag."""
    try:
        cfg.validate()
        _check_env_spec(cfg)
    except ValueError as err:
        message = _one_line(err)
        names = [f.name for f in dataclasses.fields(Config)]
        hits = [(m.start(), n) for n in names
                if (m := re.search(rf"(?<![\w-]){re.escape(n)}(?![\w-])", message))]
        raise UsageError(flag_of(min(hits)[1]) if hits else "", message) from None


def _check_env_spec(cfg: Config) -> None:
    """The trainer's checks of env and feature sizes (they run before compiling; cheap)."""
    from jaxmvd.trainer import check
    check(cfg)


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
    return f"{cfg.env} {cfg.estimator}"


def train_cells(cfgs, seed: int, chunk_epochs=None, stream=None, prefix=lambda i: ""):
    """Train each Config in turn with progress lines; KeyboardInterrupt after a Ctrl-C.

    Returns the Results. On an interrupt, the message names the cell and epoch reached.
    """
    import jax

    from jaxmvd import train

    results, stream = [], stream or sys.stderr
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
                                     callback=progress))
            except KeyboardInterrupt:
                raise KeyboardInterrupt(f"{label} at epoch {progress.epochs_done}/{cfg.epochs}")
            report_diverged(results[-1], stream)
    return results


def report_diverged(result, stream=None) -> None:
    for run in result.diverged_runs():
        print(f"warning: {cell_label(result.config)}: seed {run['seed']} repeat {run['repeat']} "
              f"diverged (NaN or inf) in epoch {run['epoch'] + 1} of {result.config.epochs} "
              f"(diverged_epoch={run['epoch']}); left out of the summary",
              file=stream or sys.stderr, flush=True)


def quiet_nan_statistics() -> None:
    """Silence NumPy's warnings about all-NaN slices: diverged runs are NaN on purpose, are
    reported on their own, and leave a NaN (written as null) only where no run is left."""
    warnings.filterwarnings("ignore", message="Mean of empty slice", category=RuntimeWarning)
    warnings.filterwarnings("ignore", message="Degrees of freedom <= 0", category=RuntimeWarning)


def table_header(last: int = 100) -> str:
    return (f"{'env':<12} {'estimator':<14} {f'reward (last {last}) ± 95% CI':>28}  "
            f"{'CPU s/epoch':>11}  {'compile s':>9}  {'diverged':>8}")


def table_line(result) -> str:
    s = result.summary()
    reward = f"{s['reward_mean']:.1f} ± {s['reward_ci95']:.1f}"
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
# Starting a command
# ----------------------------------------------------------------------------------------------
def command_parser(prog: str, description: str, epilog: str, out_default: str,
                   exclude=()) -> Parser:
    """The flags jaxmvd.run and jaxmvd.reproduce share: every Config field (less `exclude`),
    --preset, --seed, --chunk-epochs and --out."""
    parser = Parser(prog=prog, allow_abbrev=False, description=description, epilog=epilog)
    add_config_flags(parser, exclude=exclude)
    add_common_flags(parser)
    parser.add_argument("--out", default=None, metavar="DIR",
                        help=f"output folder, which must not exist (default: {out_default})")
    return parser


def use_all_cores() -> None:
    """Ask XLA for one CPU device per core, unless XLA_FLAGS already sets a count: the trainer
    shards its runs over the devices, so every core works (measured on 2 cores: Pendulum MVD,
    30 runs, 42 -> 17 ms per epoch). It has no effect once JAX has started its backends, and
    none on an accelerator, whose devices are used as they are."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={cores or 1}"


def start_command(build, argv):
    """What `jaxmvd.run` and `jaxmvd.reproduce` do first: one CPU device per core (before JAX
    starts), parse argv with the parser `build()` makes, quiet the NaN statistics warnings.
    Returns (args, prog)."""
    use_all_cores()
    parser = build()
    args = parser.parse_args(argv)
    quiet_nan_statistics()
    return args, parser.prog
