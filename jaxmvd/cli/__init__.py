"""The command-line plumbing shared by `jaxmvd.run`, `jaxmvd.grid`, `jaxmvd.reproduce` (and
every other `python -m jaxmvd.*` command), one job per module:

- `flags`: one flag per `Config` field (help from the field's metadata, choices from the
  registries), the shared flags, value parsers; `UsageError` and `Parser` (one line, exit 2);
- `configs`: presets (`jaxmvd.config.PRESETS`), one cell's Config, a sweep's plan, the checks
  that run before anything compiles, as usage errors;
- `progress`: Ctrl-C at the next chunk, SIGTERM as an interrupt, progress lines, training the
  cells and a sweep, diverged runs reported;
- `tables`: the run table and the sweep table on stdout;
- `launch`: starting a command, joining the processes, the output folder, exit statuses.

Each command is a thin module over this package; no command imports another. Nothing here
imports matplotlib. `flags`, `configs`, `tables` and `launch` import no JAX: a command parses
and checks its flags with them first; `progress`'s names (which train) are imported from it on
first use (PEP 562).
"""
from __future__ import annotations

from jaxmvd.cli.configs import (DEFAULT_PRESET, check_args, check_config, check_distributed_args,
                                check_field_values, check_out, check_sweep_config,
                                check_variance_probe, default_out, given_fields, make_config, max_weight_bytes, memory_error,
                                preset_config, resolve_preset, static_fields, sweep_plan,
                                usage_error)
from jaxmvd.cli.flags import (EXIT_ERROR, EXIT_INTERRUPTED, EXIT_USAGE, FLAG_NAMES,
                              TARGET_CHUNKS, Parser, UsageError, add_common_flags,
                              add_compile_cache_flag, add_config_flags, add_distributed_flags,
                              choice, choices, comma_list, command_parser, env_name, field_help,
                              flag_of, one_line, optional, parse_bool, parse_estimator,
                              parse_estimators, parse_float, parse_gib, parse_hidden,
                              parse_hidden_list, parse_int, show)
from jaxmvd.cli.launch import (answer_usage_first, distributed_exit, interrupted_exit, join_processes,
                               leave_processes, parse_command, report, run_command, shown_command,
                               start_command, start_library, usage_exit, use_compile_cache)
from jaxmvd.cli.tables import (NO_CI, NO_CI_NOTE, ci_text, fmt_reward, run_table, run_widths,
                               show_value, sweep_table, table_header, table_line)

# The preset names --preset offers (`jaxmvd.config.PRESETS` is the registry).
from jaxmvd.fields import PRESET_METHODS as _PRESET_METHODS  # noqa: E402

PRESETS = tuple(_PRESET_METHODS)

# jaxmvd.cli.progress's names, imported on first use (it imports the trainer, hence JAX)
_PROGRESS = ("PROGRESS_SECONDS", "Progress", "SweepProgress", "auto_chunk", "cell_label",
             "fmt_seconds", "info_stream", "quiet_nan_statistics", "report_diverged",
             "stop_at_next_chunk", "terminate_as_interrupt")


def train_cells(*args, **kwargs):
    """`jaxmvd.cli.progress.train_cells`, imported when called (a command imports this name
    before JAX; it stays a module attribute of the command)."""
    from jaxmvd.cli import progress
    return progress.train_cells(*args, **kwargs)


def train_sweep(*args, **kwargs):
    """`jaxmvd.cli.progress.train_sweep`, imported when called (as `train_cells`)."""
    from jaxmvd.cli import progress
    return progress.train_sweep(*args, **kwargs)


def __getattr__(name):
    if name in _PROGRESS:
        from jaxmvd.cli import progress
        return getattr(progress, name)
    raise AttributeError(f"module 'jaxmvd.cli' has no attribute {name!r}")


__all__ = sorted({name for name in dir() if not name.startswith("_") and name != "annotations"}
                 | set(_PROGRESS))
