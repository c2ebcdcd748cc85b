"""The flags: one per `Config` field (its help from the field's metadata, its choices from the
registries when the parser is built), the commands' shared flags, and the value parsers.

A bad flag or value is one line on stderr and exit status 2 (`Parser`, `UsageError`). Nothing
here imports JAX: the flags are parsed and checked before it is (`jaxmvd.fields`).
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import typing

import envs
from jaxmvd.backend import NO_CACHE_VARIABLE, default_cache_dir
from jaxmvd.distributed import DEFAULT_AUTO_TIMEOUT, DEFAULT_TIMEOUT
from jaxmvd.fields import (BRANCH_STATES, MAX_WEIGHT_BYTES, PROBES, Q_SOURCES,
                           SIGMA_SCHEDULES, ConfigFields, check_estimator, registered)


# Flags whose name is not the field's name with dashes.
FLAG_NAMES = {"num_seeds": "seeds", "num_repeats": "repeats"}
TARGET_CHUNKS = 50        # jitted chunks per cell: a chunk costs one dispatch, nothing more
EXIT_ERROR, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130


class UsageError(Exception):
    """A bad flag or value: `flag` and a one-line message of what is allowed."""

    def __init__(self, flag: str, message: str):
        super().__init__(f"argument {flag}: {message}" if flag else message)


def one_line(text) -> str:
    return " ".join(str(text).split())


class Parser(argparse.ArgumentParser):
    """argparse whose errors are one line on stderr and exit status 2 (no usage block)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {one_line(message)} (see --help)\n")


def flag_of(name: str) -> str:
    return "--" + FLAG_NAMES.get(name, name).replace("_", "-")


def choices() -> dict:
    """The str fields with a fixed set of values: the flag offers exactly these. Read from the
    registries when called, so that an algorithm registered at run time is offered."""
    shapes = registered("parametrisation")
    optimisers = registered("optimizer")
    return {"sigma_schedule": SIGMA_SCHEDULES, "mvd_branch_state": BRANCH_STATES,
            "probe": PROBES, "q_source": Q_SOURCES, "algorithm": registered("algorithm"),
            "policy": shapes, "critic": shapes, "activation": registered("activation"),
            "actor_optimizer": optimisers, "critic_optimizer": optimisers}


def field_help(f: dataclasses.Field) -> str:
    """A Config field's help text (its metadata's), escaped for argparse."""
    return f.metadata.get("help", f.name).replace("%", "%%")


# ----------------------------------------------------------------------------------------------
# Parsers of values
# ----------------------------------------------------------------------------------------------
def parse_int(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def parse_float(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def parse_gib(text):
    x = parse_float(text)
    if not (math.isfinite(x) and x > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a number of GiB > 0")
    return x


def optional(parse):
    def parse_or_none(text):
        return None if text.lower() == "none" else parse(text)
    return parse_or_none


def parse_estimator(text: str) -> str:
    try:
        check_estimator(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{err} or none") from None
    return text


def parse_estimators(text: str) -> tuple:
    kinds = tuple(k.strip() for k in text.split(","))
    for k in kinds:
        try:
            check_estimator(k)
        except ValueError as err:
            raise argparse.ArgumentTypeError(f"{err} (or a comma list such as sf,mvd)") from None
    if len(set(kinds)) != len(kinds):
        raise argparse.ArgumentTypeError(f"{text!r} lists an estimator twice")
    return kinds


def show(value) -> str:
    """A value as it is typed on the command line: none, true, 0.0001, 64,64."""
    if value is None or isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, tuple):  # hidden
        return ",".join(map(str, value))
    return str(value)


def parse_bool(text):
    if text.lower() in ("true", "yes", "1"):
        return True
    if text.lower() in ("false", "no", "0"):
        return False
    raise argparse.ArgumentTypeError(f"{text!r} is not true or false")


def choice(allowed):
    def parse(text):
        if text not in allowed:
            raise argparse.ArgumentTypeError(f"{text!r} is not one of {', '.join(allowed)}")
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


def parse_hidden_list(text: str) -> tuple:
    """A sweep's hidden axis: '64x64,32' -> ((64, 64), (32,))."""
    return tuple(parse_hidden(item, "x") for item in text.split(","))


def env_name(text):
    """An env name: one of envs.NAMES or "gymnax:ID" / "brax:ID" (the id is checked when the
    env is made, before anything compiles)."""
    try:
        envs.check_name(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def comma_list(parse):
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


# ----------------------------------------------------------------------------------------------
# Flags: one per Config field, their defaults those of the preset
# ----------------------------------------------------------------------------------------------
def _list_flag(f, base, optional_, fixed: dict) -> dict:
    """A sweep's flag of field f: its parser of a comma list and metavar."""
    if f.name == "estimator":
        return dict(type=parse_estimators, metavar="KIND[,KIND...]")
    if f.name == "hidden":
        return dict(type=parse_hidden_list, metavar="NxN[,NxN...]")
    if f.name == "env":
        parse, meta = env_name, "NAME"
    elif f.name in fixed:
        parse, meta = choice(fixed[f.name]), "NAME"
    elif f.name == "switch_estimator":
        parse, meta = optional(parse_estimator), "KIND|none"
    elif base is str:   # a str field without a fixed set: taken as written
        parse, meta = str, "TEXT"
    elif base is bool:
        parse, meta = parse_bool, "BOOL"
    else:
        parse = parse_int if base is int else parse_float
        meta = ("N" if base is int else "X") + ("|none" if optional_ else "")
        parse = optional(parse) if optional_ else parse
    return dict(type=comma_list(parse), metavar=f"{meta}[,{meta}...]")


def _single_flag(f, base, optional_, fixed: dict) -> dict:
    """A run's flag of field f: its parser (or choices, or a boolean action) and metavar."""
    if f.name == "estimator":
        return dict(type=parse_estimators, metavar="KIND[,KIND...]")
    if f.name == "switch_estimator":
        return dict(type=optional(parse_estimator), metavar="KIND|none")
    if f.name == "env":
        return dict(type=env_name, metavar="NAME")
    if f.name in fixed:
        return dict(choices=fixed[f.name])
    if f.name == "hidden":
        return dict(type=parse_hidden, metavar="N[,N...]")
    if base is bool:
        return dict(action=argparse.BooleanOptionalAction)
    if base in (int, float):
        parse = parse_int if base is int else parse_float
        return dict(type=optional(parse) if optional_ else parse,
                    metavar=("N" if base is int else "X") + ("|none" if optional_ else ""))
    return {}


def add_config_flags(parser: argparse.ArgumentParser, exclude=(), lists: bool = False) -> None:
    """A flag for every Config field (all default None: 'take the preset's value'). lists: every
    flag takes a comma list of values (a tuple), booleans as true/false (for sweeps)."""
    hints = typing.get_type_hints(ConfigFields)
    paper, plain = ConfigFields.paper(), ConfigFields()
    fixed = choices()
    group = parser.add_argument_group("configuration (one flag per Config field" +
                                      ("; a comma list of values sweeps it)" if lists else ")"))
    for f in dataclasses.fields(ConfigFields):
        if f.name in exclude:
            continue
        hint = hints[f.name]
        optional_ = type(None) in typing.get_args(hint)
        base = next((a for a in typing.get_args(hint) if a is not type(None)), hint)
        default = show(getattr(plain if f.name == "env" else paper, f.name))
        if f.name != "env" and getattr(paper, f.name) != getattr(plain, f.name):
            default += f"; --preset none: {show(getattr(plain, f.name))}"
        kw = dict(dest=f.name, default=None, help=f"{field_help(f)} (default: {default})")
        kw.update((_list_flag if lists else _single_flag)(f, base, optional_, fixed))
        if f.name == "env" and not lists:
            kw["help"] += (f"; one of {', '.join(envs.NAMES)}, or gymnax:ID / brax:ID for any "
                           "id gymnax or brax registers")
        group.add_argument(flag_of(f.name), **kw)


def add_common_flags(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", choices=registered("preset"), default=None,
                        help="defaults for the flags not given: the paper's Table 2 settings "
                             "(Config.paper), the authors' public code with its slips "
                             "(Config.authors_code), the batched actor-critic's usual settings "
                             "(Config.a2c) or Config's own (default: paper, or the preset named "
                             "as the algorithm where there is one, e.g. a2c with --algorithm "
                             "a2c)")
    parser.add_argument("--seed", type=parse_int, default=0,
                        help="root PRNG seed; run (seed i, repeat j) uses "
                             "fold_in(fold_in(key, i), j) (default: 0)")
    parser.add_argument("--max-memory", type=parse_gib, default=None, metavar="GIB",
                        help="the most the runs of one computation may hold, in GiB: "
                             "--seeds x --repeats (x a sweep's points, which run in groups that "
                             "fit) x what one run holds, its float32 weights (actor and critic; "
                             "the features: --rbf-per-dim ** observation dims) and what its "
                             "algorithm holds beside them (a2c: --num-envs x --rollout-length "
                             "batches; the probes' draws) (default: "
                             f"{MAX_WEIGHT_BYTES / 2**30:g})")
    parser.add_argument("--chunk-epochs", type=parse_int, default=None, metavar="N",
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
    group.add_argument("--num-processes", type=parse_int, default=None, metavar="N",
                       help="processes in an explicit launch (with --coordinator)")
    group.add_argument("--process-id", type=parse_int, default=None, metavar="I",
                       help="this process's id in 0..N-1 in an explicit launch; 0 is the "
                            "coordinator (with --coordinator)")
    group.add_argument("--distributed-timeout", type=parse_int, default=None, metavar="SECONDS",
                       help="give up, with one line naming the address, when the processes "
                            "have not all met within this time (default: "
                            f"{DEFAULT_TIMEOUT} with --coordinator, {DEFAULT_AUTO_TIMEOUT} "
                            "with --distributed)")


def add_compile_cache_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-compile-cache", action="store_true",
                        help="do not use JAX's persistent compilation cache (default: on, in "
                             f"{default_cache_dir()}; {NO_CACHE_VARIABLE}=1 turns it off too)")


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
