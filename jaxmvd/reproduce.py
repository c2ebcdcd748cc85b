"""`python -m jaxmvd.reproduce`: the paper's Table 2 and Figures 1-4 in one folder.

    python -m jaxmvd.reproduce                       # 4 cells x 10 seeds x 3 repeats x 500 epochs
    python -m jaxmvd.reproduce --seeds 2 --repeats 1 --epochs 3 --rbf-per-dim 5   # a quick check

Trains Pendulum-v0 and MountainCarContinuous-v0 with SF and MVD (the paper preset, overridden by
any Config flag of `python -m jaxmvd.run`) and writes, atomically (`jaxmvd.output`):

- REPRODUCTION.md: our Table 2 beside the paper's, the machine, the figures;
- fig1_pendulum_returns.png, fig2_pendulum_grad_variance.png, fig3_mountaincar_returns.png,
  fig4_mountaincar_grad_variance.png (SF and MVD overlaid, 95% CI bands, variance on a log axis);
- summary.json: {"<env>/<estimator>": summary, with the paper's numbers};
- pendulum/ and mountaincar/: each a complete `jaxmvd.run` output folder of the two estimators.
"""
from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

from jaxmvd.cli import (Parser, UsageError, check_args, check_config, check_out, command_parser,
                        default_out, distributed_exit, interrupted_exit, join_processes,
                        leave_processes, make_config, start_command, terminate_as_interrupt,
                        train_cells, usage_exit)
from jaxmvd.config import Config
from jaxmvd.distributed import DistributedError
from jaxmvd.plots import env_label, runs_text

ENVS = ("pendulum", "mountaincar")
PAPER_ESTIMATORS = ("sf", "mvd")
# The paper's Table 2: reward mean, its 95% CI, CPU seconds for 500 epochs of one run.
PAPER_TABLE2 = {
    ("pendulum", "sf"): (-194, 16, 76), ("pendulum", "mvd"): (-167, 11, 200),
    ("mountaincar", "sf"): (88, 1, 25), ("mountaincar", "mvd"): (92, 0, 75),
}
PAPER_MACHINE = "Intel Core i7-5600U (2 cores, 4 threads; a Dell Latitude E7450 laptop)"
PAPER_EPOCHS = 500
FIGURES = {"pendulum": ("fig1_pendulum_returns.png", "fig2_pendulum_grad_variance.png"),
           "mountaincar": ("fig3_mountaincar_returns.png", "fig4_mountaincar_grad_variance.png")}
ENV_TITLES = {"pendulum": "Pendulum", "mountaincar": "MountainCar"}


def build_parser() -> Parser:
    return command_parser(
        "python -m jaxmvd.reproduce",
        "Reproduce the paper's Table 2 and Figures 1-4: Pendulum and MountainCar, "
        "SF and MVD, with the paper preset (each flag below overrides it).",
        "Writes REPRODUCTION.md, fig1..fig4 PNGs, summary.json and one jaxmvd.run "
        "folder per environment. Exit status 1: the processes of a multi-process launch "
        "did not meet; 2: usage error; 130: interrupted (nothing written).",
        "runs/reproduce-<time>", exclude=("env", "estimator"))


def _deviations(cfg: Config, env: str) -> dict:
    """The fields of cfg that differ from the paper preset of its cell."""
    paper = Config.paper(env, cfg.estimator).to_dict()
    return {k: v for k, v in cfg.to_dict().items() if paper[k] != v}


def _fmt(x, digits=0) -> str:
    return "n/a" if x is None or x != x else f"{x:.{digits}f}"


def reproduction_md(cells: dict, *, seed: int, command: list, total_wall: float,
                    preset: str = "paper") -> str:
    """REPRODUCTION.md: cells maps (env, estimator) -> Result."""
    from jaxmvd.output import device_info, machine_info, versions

    first = next(iter(cells.values())).config
    epochs = first.epochs
    machine, vers, dev = machine_info(), versions(), device_info()
    deviations = {f"{env}/{kind}": _deviations(r.config, env) for (env, kind), r in cells.items()}
    changed = sorted({k for d in deviations.values() for k in d})

    lines = ["# Reproduction of Table 2 and Figures 1-4", ""]
    base = "the paper preset `Config.paper`" if preset == "paper" else "`Config()` (--preset none)"
    lines += [f"Command: `{' '.join(command)}`  ", f"Date: {time.strftime('%Y-%m-%d %H:%M:%S')}  ",
              f"Settings: {base}, root seed {seed}, {runs_text(first)} per cell."]
    if changed:
        shown = ", ".join(f"{k}={next(d[k] for d in deviations.values() if k in d)!r}"
                          for k in changed)
        lines += ["", f"**Changed from the paper preset: {shown}. These numbers are a quick check, "
                      "not comparable to the paper's.**"]
    lines += ["", "## Table 2", "",
              f"| Environment | Gradient | Reward ± 95% CI (ours) | Reward ± 95% CI (paper) "
              f"| CPU s per run of {epochs} epochs (ours) "
              f"| CPU s per run of {PAPER_EPOCHS} epochs (paper) | Wall s, cell (ours) "
              f"| Compile s (ours) | Diverged runs |",
              "|---|---|---|---|---|---|---|---|---|"]
    for (env, kind), r in cells.items():
        s = r.summary()
        p_mean, p_ci, p_cpu = PAPER_TABLE2[(env, kind)]
        cpu_per_run = s["cpu_seconds"] / s["num_runs"]
        lines.append(
            f"| {ENV_TITLES[env]} | {kind.upper()} | {_fmt(s['reward_mean'])} ± "
            f"{_fmt(s['reward_ci95'])} | {p_mean} ± {p_ci} | {_fmt(cpu_per_run, 2)} | {p_cpu} "
            f"| {_fmt(s['wall_seconds'], 1)} | {_fmt(s['compile_seconds'], 1)} "
            f"| {len(s['diverged_runs'])}/{s['num_runs']} |")
    lines += [
        "",
        f"Reward: the mean training-episode return over the last {min(100, epochs)} epochs of "
        f"each run; each seed's repeats are averaged and the 95% interval is Student-t over the "
        f"{first.num_seeds} seeds (the paper's \"10 runs\"). Diverged runs are left out.  ",
        "Environments: " + "; ".join(
            f"{ENV_TITLES[env]} = {env_label(r.config.env)}, "
            f"{r.env_info['episode_length']} steps per episode"
            for (env, kind), r in cells.items() if kind == PAPER_ESTIMATORS[0]) + ".  ",
        "CPU s per run: the process CPU time of the cell (all runs trained as one vectorised, "
        "jitted computation, compilation excluded) divided by its number of runs; the paper "
        "timed one run after another. Wall s: the cell's training time, compilation excluded. "
        f"All four cells together took {total_wall:.0f} s of wall time, compilation included.",
        "",
        "## Machines", "",
        f"- Ours: {machine['cpu_model']}, {machine['cpu_count']} logical CPUs "
        f"({machine['usable_cpus']} usable by this process), {machine['platform']}, "
        f"Python {machine['python']}, jax {vers['jax']}, jaxlib {vers['jaxlib']}, "
        f"jaxmvd {vers['jaxmvd']}, {dev['count']} {dev['platform']} device(s), the runs "
        f"sharded over them.",
        f"- Paper: {PAPER_MACHINE}.",
        "",
        "## Figures", "",
    ]
    captions = {"pendulum": ("Figure 1: epoch reward, Pendulum", "Figure 2: variance of the "
                             "gradient estimator, Pendulum"),
                "mountaincar": ("Figure 3: epoch reward, MountainCar", "Figure 4: variance of "
                                "the gradient estimator, MountainCar")}
    for env, names in FIGURES.items():
        for caption, name in zip(captions[env], names):
            lines += [f"### {caption}", "", f"![{caption}]({name})", ""]
    lines += ["The per-environment folders (`pendulum/`, `mountaincar/`) hold each cell's "
              "config.json, results.npz and summary.json (see `jaxmvd.output`)."]
    return "\n".join(lines) + "\n"


def write_reproduction(folder, cells: dict, *, seed: int, command: list, total_wall: float,
                       preset: str = "paper") -> None:
    """Fill `folder`: one jaxmvd.run folder per environment, the figures, the table."""
    from jaxmvd.output import write_json, write_run

    folder = Path(folder)
    summaries = {}
    for env, (returns_png, variance_png) in FIGURES.items():
        results = [cells[(env, kind)] for kind in PAPER_ESTIMATORS]
        write_run(folder / env, results, seed=seed, command=command)
        shutil.copyfile(folder / env / "returns.png", folder / returns_png)
        shutil.copyfile(folder / env / "grad_variance.png", folder / variance_png)
        for r in results:
            mean, ci, cpu = PAPER_TABLE2[(env, r.config.estimator)]
            summaries[f"{env}/{r.config.estimator}"] = dict(
                r.summary(), paper=dict(reward_mean=mean, reward_ci95=ci,
                                        cpu_seconds_per_run_500_epochs=cpu))
    write_json(folder / "summary.json", summaries)
    (folder / "REPRODUCTION.md").write_text(
        reproduction_md(cells, seed=seed, command=command, total_wall=total_wall,
                        preset=preset))


def main(argv=None) -> int:
    args, prog = start_command(build_parser, argv)
    command = prog.split() + list(sys.argv[1:] if argv is None else argv)
    keys = [(env, kind) for env in ENVS for kind in PAPER_ESTIMATORS]
    try:
        check_args(args)
        cfgs = [make_config(args, env=env, estimator=kind) for env, kind in keys]
        for cfg in cfgs:
            check_config(cfg)
        out = check_out(args.out or default_out("reproduce"))
    except UsageError as err:
        return usage_exit(prog, err)

    try:
        main_process = join_processes(args, prog)
    except DistributedError as err:
        return distributed_exit(prog, err)
    start = time.perf_counter()
    try:
        with terminate_as_interrupt():
            results = train_cells(cfgs, args.seed, args.chunk_epochs,
                                  prefix=lambda i: f"[{i + 1}/{len(cfgs)}] ")
            if main_process:
                from jaxmvd.output import atomic_folder
                with atomic_folder(out) as tmp:
                    write_reproduction(tmp, dict(zip(keys, results)), seed=args.seed,
                                       command=command, total_wall=time.perf_counter() - start,
                                       preset=args.preset)
    except KeyboardInterrupt as err:
        return interrupted_exit(prog, err)
    finally:
        leave_processes()
    if not main_process:
        return 0

    print((out / "REPRODUCTION.md").read_text().split("## Machines")[0].rstrip())
    print(f"\nresults: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
