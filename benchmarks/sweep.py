"""Sweeps as one computation: `jaxmvd.sweep` against a Python loop of `train`, the cost per
run-epoch against the number of runs, and the compile time of a second CLI invocation.

    python benchmarks/sweep.py                      # about 11 min on 2 cores
    python benchmarks/sweep.py --epochs 100 --repeats 1 --runs 30,300 --skip cli   # a quick look

Sections (each can be skipped with --skip NAME[,NAME...]):
- sweep: the 5-point actor_lr sweep of the Pendulum MVD paper cell (5 points x 30 runs = 150
  runs, --epochs 500) through `jaxmvd.sweep`, beside the same 5 points as a Python loop of
  `train`: (a) every call compiling (the in-process cache cleared before each, as before the
  cache existed), (b) the loop as it runs now (the first call compiles, the other four reuse
  it). All three include their compile time and start with the in-process cache cleared; they
  run alternately, --repeats times, and the medians are reported.
- scaling: Pendulum MVD (paper preset) ms per run-epoch against the number of runs (--runs,
  --scaling-epochs epochs each), with the lanes in groups (`jaxmvd.trainer.GROUP_LANES`) and,
  alternately, as one vmap per device (the trainer before grouping), --repeats times, medians.
- groups: (only with --group-lanes 16,32,64) the same at --group-runs runs per group size.
- cli: `python -m jaxmvd.run --env pendulum --estimator mvd` (paper preset, --cli-epochs
  epochs) twice in fresh processes with an empty persistent compilation cache
  (XDG_CACHE_HOME in a temporary folder): the compile seconds of the first and the second.
- readme: the README's library call, `train(Config.paper("pendulum", "mvd"), jax.random.key(0))`,
  in a fresh Python exactly as written (no XLA_FLAGS): wall seconds including import.

Prints the figures and writes sweep.json and sweep.md into --out. The persistent compilation
cache is off in this process (the library's default), so compile times are real.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SECTIONS = ("sweep", "scaling", "groups", "cli", "readme")
LRS = (3e-5, 1e-4, 3e-4, 1e-3, 3e-3)


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--epochs", type=int, default=500, help="epochs of the sweep section (500)")
    p.add_argument("--repeats", type=int, default=3,
                   help="alternating repeats of the sweep and scaling sections; medians (3)")
    p.add_argument("--runs", default="30,300,1000,3000", help="runs of the scaling section")
    p.add_argument("--scaling-epochs", type=int, default=20, help="epochs per scaling point (20)")
    p.add_argument("--group-lanes", default="", help="group sizes to compare, e.g. 16,32,64")
    p.add_argument("--group-runs", type=int, default=1000, help="runs of the groups section")
    p.add_argument("--cli-epochs", type=int, default=20, help="epochs of the CLI runs (20)")
    p.add_argument("--skip", default="", help=f"sections to skip: {','.join(SECTIONS)}")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results"),
                   help="folder for sweep.json and sweep.md")
    args = p.parse_args(argv)
    args.skip = {s for s in args.skip.split(",") if s}
    unknown = args.skip - set(SECTIONS)
    if unknown:
        p.error(f"--skip {','.join(sorted(unknown))}: sections are {', '.join(SECTIONS)}")
    return args


def median(xs):
    return statistics.median(xs)


def bench_sweep(args, log):
    import jax

    import jaxmvd
    from jaxmvd import Config, sweep, train

    cfg = Config.paper("pendulum", "mvd", epochs=args.epochs)
    key = jax.random.key(0)

    def run_sweep():
        jaxmvd.clear_compile_cache()
        t0 = time.perf_counter()
        g = sweep(cfg, key, actor_lr=list(LRS))
        return time.perf_counter() - t0, g.timings["compile_seconds"], g.timings["run_seconds"]

    def run_loop(recompile):
        jaxmvd.clear_compile_cache()
        t0, compile_s, run_s = time.perf_counter(), 0.0, 0.0
        for lr in LRS:
            if recompile:
                jaxmvd.clear_compile_cache()
            t = train(cfg.replace(actor_lr=lr), key).timings
            compile_s, run_s = compile_s + t["compile_seconds"], run_s + t["run_seconds"]
        return time.perf_counter() - t0, compile_s, run_s

    kinds = dict(sweep=run_sweep, loop_recompiling=lambda: run_loop(True),
                 loop_cached=lambda: run_loop(False))
    out = {k: dict(wall=[], compile=[], run=[]) for k in kinds}
    for rep in range(args.repeats):
        for name, fn in kinds.items():
            wall, comp, run = fn()
            out[name]["wall"].append(wall)
            out[name]["compile"].append(comp)
            out[name]["run"].append(run)
            log(f"sweep section, repeat {rep + 1}: {name}: {wall:.1f} s wall "
                f"({comp:.1f} s compiling, {run:.1f} s training)")
    med = {k: dict(wall_s=median(v["wall"]), compile_s=median(v["compile"]),
                   run_s=median(v["run"]), walls=v["wall"]) for k, v in out.items()}
    # The least a sweep can take against the recompiling loop if it compiles once (as long as
    # one train compile, C) and trains at train's cost per run (the loop's training, T):
    # (C + T) / (points C + T). Below it only by compiling or training faster than train does.
    c, t = med["loop_cached"]["compile_s"], med["loop_cached"]["run_s"]
    med["ratio_floor_recompiling"] = (c + t) / (len(LRS) * c + t)
    med["ratio_sweep_to_loop_recompiling"] = med["sweep"]["wall_s"] / med[
        "loop_recompiling"]["wall_s"]
    med["ratio_sweep_to_loop_cached"] = med["sweep"]["wall_s"] / med["loop_cached"]["wall_s"]
    # Paired: each repeat's sweep against the same repeat's loop (they run back to back), the
    # median over repeats; a slow spell of a shared machine then moves one pair, not a median.
    for loop in ("loop_recompiling", "loop_cached"):
        med[f"paired_ratio_sweep_to_{loop}"] = median(
            a / b for a, b in zip(out["sweep"]["wall"], out[loop]["wall"]))
    med["config"] = dict(points=len(LRS), actor_lr=list(LRS), runs_per_point=cfg.num_runs,
                         epochs=cfg.epochs)
    return med


def per_run_epoch(n, epochs, group_lanes):
    import jax

    from jaxmvd import Config, train
    from jaxmvd import trainer

    trainer.GROUP_LANES = group_lanes
    cfg = Config.paper("pendulum", "mvd", num_seeds=n, num_repeats=1, epochs=epochs)
    r = train(cfg, jax.random.key(0))  # compiled once per (runs, groups), then reused
    return r.timings["run_seconds"] / (n * epochs) * 1e3


def bench_scaling(args, log):
    from jaxmvd import trainer

    grouped, single = trainer.GROUP_LANES, 10**9
    runs = [int(x) for x in args.runs.split(",")]
    # Repeats outermost, so that a slow spell of a shared machine (tens of seconds) falls on
    # one repeat of every point rather than on every repeat of one point.
    times = {n: dict(grouped=[], one_vmap=[]) for n in runs}
    for rep in range(args.repeats):
        for n in runs:
            for name, g in (("grouped", grouped), ("one_vmap", single)):
                times[n][name].append(per_run_epoch(n, args.scaling_epochs, g))
                log(f"scaling {n} runs, repeat {rep + 1}: {name}: {times[n][name][-1]:.4f} "
                    f"ms per run-epoch")
    out = {n: {k: median(v) for k, v in times[n].items()} for n in runs}
    trainer.GROUP_LANES = grouped
    for n in runs:  # paired: against the first row of the same repeat, median over repeats
        out[n]["grouped_vs_first"] = median(
            a / b for a, b in zip(times[n]["grouped"], times[runs[0]]["grouped"]))
        out[n]["repeats"] = times[n]
    return dict(group_lanes=grouped, epochs=args.scaling_epochs, points=out)


def bench_groups(args, log):
    from jaxmvd import trainer

    sizes = [int(x) for x in args.group_lanes.split(",") if x]
    before = trainer.GROUP_LANES
    times = {g: [] for g in sizes}
    for rep in range(args.repeats):
        for g in sizes:
            times[g].append(per_run_epoch(args.group_runs, args.scaling_epochs, g))
            log(f"groups of {g} at {args.group_runs} runs, repeat {rep + 1}: "
                f"{times[g][-1]:.4f} ms per run-epoch")
    trainer.GROUP_LANES = before
    return dict(runs=args.group_runs, points={g: median(v) for g, v in times.items()})


def bench_cli(args, log):
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, XDG_CACHE_HOME=str(Path(tmp) / "xdg"),
                   PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
        env.pop("JAXMVD_NO_COMPILE_CACHE", None)
        for name in ("first", "second"):
            folder = Path(tmp) / name
            command = [sys.executable, "-m", "jaxmvd.run", "--env", "pendulum", "--estimator",
                       "mvd", "--epochs", str(args.cli_epochs), "--out", str(folder)]
            t0 = time.perf_counter()
            proc = subprocess.run(command, capture_output=True, text=True, env=env, cwd=tmp)
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                raise SystemExit(f"{' '.join(command)} failed:\n{proc.stderr[-2000:]}")
            summary = json.loads((folder / "summary.json").read_text())
            out[name] = dict(compile_s=summary["compile_seconds"], process_wall_s=wall)
            log(f"cli {name} invocation: {summary['compile_seconds']:.2f} s compiling, "
                f"{wall:.1f} s for the whole process")
        out["command"] = " ".join(command[1:-2])
    return out


README_CALL = """
import time
t0 = time.perf_counter()
import jax
from jaxmvd import Config, train
cfg = Config.paper("pendulum", "mvd")
result = train(cfg, jax.random.key(0))
print(time.perf_counter() - t0, result.timings["compile_seconds"], len(jax.devices()))
"""


def bench_readme(args, log):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for name in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES", "JAX_PLATFORMS"):
        env.pop(name, None)
    walls = []
    for rep in range(args.repeats):
        proc = subprocess.run([sys.executable, "-c", README_CALL], capture_output=True,
                              text=True, env=env, cwd=tempfile.gettempdir())
        if proc.returncode != 0:
            raise SystemExit(f"the README call failed:\n{proc.stderr[-2000:]}")
        wall, comp, devices = proc.stdout.split()[-3:]
        walls.append(float(wall))
        log(f"README library call, fresh Python {rep + 1}: {float(wall):.1f} s incl. import "
            f"({float(comp):.1f} s compiling, {devices} devices)")
    return dict(wall_s=median(walls), walls=walls, devices=int(devices))


def markdown(res) -> str:
    from jaxmvd.output import cpu_model
    lines = ["# Sweeps: benchmark", "",
             f"Machine: {cpu_model()}, {os.cpu_count()} cores; jax devices: "
             f"{res['devices']}. Command: `{res['command']}`.",
             "Load average (1, 5, 15 min) at the start "
             f"{', '.join(f'{x:.1f}' for x in res['load_average_start'])}, at the end "
             f"{', '.join(f'{x:.1f}' for x in res['load_average_end'])}: figures taken on a busy "
             "machine are slower and noisier than a quiet one's.", ""]
    if "sweep" in res:
        s = res["sweep"]
        c = s["config"]
        lines += [f"## {c['points']}-point actor_lr sweep, Pendulum MVD paper cell "
                  f"({c['points']} x {c['runs_per_point']} runs x {c['epochs']} epochs)", "",
                  f"Medians of {len(s['sweep']['walls'])} alternating repeats.", "",
                  "| how | wall s (incl. compile) | of which compiling | of which training |",
                  "|---|---|---|---|"]
        for name, label in (("sweep", "`jaxmvd.sweep`, one computation"),
                            ("loop_recompiling", "loop of `train`, every call compiling"),
                            ("loop_cached", "loop of `train`, first call compiling")):
            lines.append(f"| {label} | {s[name]['wall_s']:.1f} | {s[name]['compile_s']:.1f} | "
                         f"{s[name]['run_s']:.1f} |")
        lines += ["", f"sweep / loop recompiling: {s['ratio_sweep_to_loop_recompiling']:.2f} "
                  f"(target <= 0.6); sweep / loop cached: {s['ratio_sweep_to_loop_cached']:.2f} "
                  "(target <= 1).",
                  f"Paired (each repeat's sweep over the same repeat's loop, median): "
                  f"{s['paired_ratio_sweep_to_loop_recompiling']:.2f} and "
                  f"{s['paired_ratio_sweep_to_loop_cached']:.2f}. Every repeat (wall s): "
                  + "; ".join(f"{n} " + ", ".join(f"{w:.1f}" for w in s[n]["walls"])
                              for n in ("sweep", "loop_recompiling", "loop_cached")) + ".", "",
                  f"The least any sweep that compiles once (one `train` compile, C) and "
                  f"trains at `train`'s cost per run (T) can take against the recompiling "
                  f"loop is (C + T) / ({c['points']} C + T) = "
                  f"{s['ratio_floor_recompiling']:.2f}, from the cached loop's C and T.", ""]
    if "scaling" in res:
        sc = res["scaling"]
        lines += [f"## ms per run-epoch against runs (Pendulum MVD, paper preset, "
                  f"{sc['epochs']} epochs)", "",
                  "Medians over repeats; the last column is paired: each repeat's grouped figure "
                  "over the same repeat's first row, median over repeats.", "",
                  f"| runs | groups of <= {sc['group_lanes']} lanes | one vmap per device "
                  "(before) | grouped / first row |", "|---|---|---|---|"]
        for n, p in sc["points"].items():
            lines.append(f"| {n} | {p['grouped']:.4f} | {p['one_vmap']:.4f} | "
                         f"{p['grouped_vs_first']:.2f} |")
        lines.append("")
    if "groups" in res:
        g = res["groups"]
        lines += [f"## group size at {g['runs']} runs", "", "| lanes per group | ms per run-epoch |",
                  "|---|---|"] + [f"| {k} | {v:.4f} |" for k, v in g["points"].items()] + [""]
    if "cli" in res:
        c = res["cli"]
        lines += ["## Persistent compilation cache: the same CLI command twice", "",
                  f"`{c['command']}`", "", "| invocation | compile s | process wall s |",
                  "|---|---|---|",
                  f"| first (empty cache) | {c['first']['compile_s']:.2f} | "
                  f"{c['first']['process_wall_s']:.1f} |",
                  f"| second | {c['second']['compile_s']:.2f} | "
                  f"{c['second']['process_wall_s']:.1f} |", ""]
    if "readme" in res:
        r = res["readme"]
        lines += ["## The README's library call in a fresh Python", "",
                  f"`train(Config.paper(\"pendulum\", \"mvd\"), jax.random.key(0))`: "
                  f"{r['wall_s']:.1f} s including import and compile (median of "
                  f"{len(r['walls'])}), {r['devices']} devices.", ""]
    return "\n".join(lines)


def main(argv=None):
    args = parse(argv)
    import jax

    import jaxmvd  # noqa: F401  (one CPU device per core)

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    res = dict(devices=len(jax.devices()), load_average_start=list(os.getloadavg()),
               command="python benchmarks/sweep.py " + " ".join(sys.argv[1:] if argv is None
                                                                 else argv))
    if "sweep" not in args.skip:
        res["sweep"] = bench_sweep(args, log)
    if "scaling" not in args.skip:
        res["scaling"] = bench_scaling(args, log)
    if "groups" not in args.skip and args.group_lanes:
        res["groups"] = bench_groups(args, log)
    if "cli" not in args.skip:
        res["cli"] = bench_cli(args, log)
    if "readme" not in args.skip:
        res["readme"] = bench_readme(args, log)
    res["load_average_end"] = list(os.getloadavg())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(res, indent=2) + "\n")
    md = markdown(res)
    (out / "sweep.md").write_text(md + "\n")
    print(md)


if __name__ == "__main__":
    main()
