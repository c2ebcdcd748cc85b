"""`python -m jaxmvd.grid`: a grid of settings as one computation (`jaxmvd.sweep`), one folder.

    python -m jaxmvd.grid --env pendulum --estimator sf,mvd --actor-lr 1e-5,3e-5,1e-4,3e-4,1e-3
    python -m jaxmvd.grid --env pendulum,mountaincar --estimator sf,mvd --critic-lr 1e-3,5e-3 \\
        --seeds 5 --repeats 1 --epochs 200

Every `Config` flag takes one value (it overrides the preset) or a comma list (an axis of the
grid); `--preset paper` (default), `authors` or `none` as for `python -m jaxmvd.run`: each
point is the config `python -m jaxmvd.run` makes of the same flags. All points use the
same root key (--seed): they differ only by their settings. Progress goes to stderr; stdout gets
one line per point (reward ± 95% CI, diverged runs; '*' marks each env and estimator's best) and
the folder's name. The folder appears whole, or not at all:

- config.json: the base config, the axes, seed, preset, versions, device, machine, command;
- sweep.csv: one row per point (axis values and `Result.summary()`'s fields);
- results.npz: every Result array with the grid's axes in front, "axis/<name>" the values;
- summary.json: {"axes", "points": the rows, "best": {"<env>/<estimator>": row}};
- sensitivity.png: the reward ± 95% CI against each swept value, a line per estimator.

Several processes or hosts: the --distributed / --coordinator flags of `python -m jaxmvd.run`
(docs/distributed.md); process 0 writes the folder and prints, the others print only errors.

Exit status: 0 done; 1 the processes of a multi-process launch did not meet; 2 a usage error
(one line on stderr naming the flag); 130 interrupted.
"""
from __future__ import annotations

import sys

from jaxmvd.cli import (UsageError, check_args, check_out, check_sweep_config, command_parser,
                        default_out, max_weight_bytes, parse_command, report, run_command,
                        start_library, sweep_plan, sweep_table, train_sweep, usage_exit)


def build_parser():
    return command_parser(
        "python -m jaxmvd.grid",
        "Train a grid of settings (the product of every comma list given) as one computation "
        "per combination of static fields, and write a folder with the sensitivity figure.",
        "Output folder: config.json, sweep.csv, results.npz, summary.json, sensitivity.png. "
        "Exit status 2: usage error; 130: interrupted (nothing written).",
        "runs/sweep-<env>-<estimators>-<time>", lists=True)


def main(argv=None) -> int:
    args, prog = parse_command(build_parser, argv)
    command = prog.split() + list(sys.argv[1:] if argv is None else argv)
    try:
        check_args(args)   # the flags alone, before JAX is imported
    except UsageError as err:
        return usage_exit(prog, err)
    start_library(args)
    from jaxmvd.output import write_sweep

    try:
        cfg, axes, point_config = sweep_plan(args)
        axes = check_sweep_config(cfg, axes, point_config, args)
        out = check_out(args.out or default_out("sweep", "+".join(axes["env"]),
                                                "+".join(axes["estimator"])))
    except UsageError as err:
        return usage_exit(prog, err)

    def write(folder, result):
        write_sweep(folder, result, seed=args.seed, preset=args.preset, command=command)

    status, result, main_process = run_command(
        args, prog, out, lambda: train_sweep(cfg, axes, args.seed, args.chunk_epochs,
                                         point_config=point_config,
                                         max_weight_bytes=max_weight_bytes(args)), write)
    return report(status, main_process, lambda: sweep_table(result), out)


if __name__ == "__main__":
    sys.exit(main())
