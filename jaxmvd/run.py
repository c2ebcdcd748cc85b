"""`python -m jaxmvd.run`: train one cell of the paper's experiment per estimator, write a folder.

    python -m jaxmvd.run --env pendulum --estimator sf,mvd
    python -m jaxmvd.run --env mountaincar --estimator mvd --seeds 2 --repeats 1 --epochs 50

Every `Config` field has a flag (`--seeds`, `--repeats`, `--epochs`, `--actor-lr`, ...); fields
not given come from the paper preset (`Config.paper`, the default) or from `Config`'s defaults
(`--preset none`). Progress goes to stderr; stdout gets one Table-2 style line per estimator and
the output folder's name. The folder (`jaxmvd.output`) appears whole when everything is written,
or not at all.

Several processes or hosts (`--distributed` under SLURM or Open MPI, or `--coordinator HOST:PORT
--num-processes N --process-id I`; docs/distributed.md): the runs are sharded over the devices
of all processes; process 0 writes the folder and prints, the others print only errors.

Exit status: 0 done; 1 the processes could not meet (one line naming the coordinator's address);
2 a usage error (one line on stderr naming the flag); 130 interrupted.
"""
from __future__ import annotations

import sys

from jaxmvd.cli import (UsageError, check_args, check_config, check_out, command_parser,
                        default_out, make_config, max_weight_bytes, parse_command, report,
                        run_command, run_table, start_library, train_cells, usage_exit)
from jaxmvd.fields import ConfigFields


def build_parser():
    return command_parser(
        "python -m jaxmvd.run",
        "Train the paper's actor-critic on one environment with one or more "
        "actor-gradient estimators and write an output folder.",
        "Output folder: config.json, results.npz, summary.json, returns.png, "
        "grad_variance.png (see jaxmvd.output; with several estimators the npz keys are "
        "prefixed 'sf/', 'mvd/', ... and summary.json maps estimator -> summary). "
        "Exit status 1: the processes of a multi-process launch did not meet; 2: usage error; "
        "130: interrupted (nothing written).",
        "runs/<env>-<estimators>-<time>")


def main(argv=None) -> int:
    args, prog = parse_command(build_parser, argv)
    kinds = args.estimator or (ConfigFields().estimator,)
    try:
        check_args(args)   # the flags alone, before JAX is imported
    except UsageError as err:
        return usage_exit(prog, err)
    start_library(args)
    from jaxmvd.output import write_run

    try:
        cfgs = [make_config(args, estimator=k) for k in kinds]
        for cfg in cfgs:
            check_config(cfg, args)
        out = check_out(args.out or default_out(cfgs[0].env, "+".join(kinds)))
    except UsageError as err:
        return usage_exit(prog, err)

    def write(folder, results):
        write_run(folder, results, seed=args.seed,
                  command=prog.split() + list(sys.argv[1:] if argv is None else argv))

    status, results, main_process = run_command(
        args, prog, out, lambda: train_cells(cfgs, args.seed, args.chunk_epochs,
                                           max_weight_bytes=max_weight_bytes(args)), write)
    return report(status, main_process, lambda: run_table(results), out)


if __name__ == "__main__":
    sys.exit(main())
