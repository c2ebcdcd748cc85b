"""Two sides of one switch, each in its own process, on the four paper cells: their speed,
Table 2's rows and Welch tests of what the runs learn (`small_loops.py`, `lane_groups.py`).

A script gives its sides (name -> environment variables of that side's process), a `prepare`
run in the side's process before anything trains (it sets the switch and returns a line that
says how it is set), and calls `main`. Per paper cell (`Config.paper`, through `jaxmvd.train`):
- ms per run-epoch of the 30-run cell (a second call, compile apart; the best of 3 calls), in
  --rounds rounds of alternating processes (the medians over rounds are shown);
- Table 2's row on each side (root key 0, 10 seeds x 3 repeats: reward ± 95% CI), and whether
  the second side's lies inside the first's interval;
- a Welch test over --runs runs (runs / 3 seeds x 3 repeats, key 0) of the last-100-epoch mean
  training and evaluation return between the two sides.
Prints a Markdown table; --out writes it whole. This module imports no JAX: a side's process
must start its own (XLA reads some switches once, when its backend starts).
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

from benchmark_output import write_whole

ROOT = Path(__file__).resolve().parents[1]
CELLS = (("pendulum", "sf"), ("pendulum", "mvd"), ("mountaincar", "sf"), ("mountaincar", "mvd"))


def side_main(args, prepare) -> None:
    """One side, in this process: time each cell, then its Table 2 row and the many runs."""
    sys.path.insert(0, str(ROOT))
    how = prepare(args.side)
    import numpy as np

    from jaxmvd import Config, train
    out = dict(how=how, cells={})
    for env, est in CELLS:
        cfg = Config.paper(env, est)
        train(cfg, 0)                                     # compile
        best = min(_timed(train, cfg) for _ in range(3))
        row = dict(ms_per_run_epoch=1000 * best / (cfg.num_runs * cfg.epochs))
        if args.learning:
            s = train(cfg, 0).summary()
            many = train(Config.paper(env, est, num_seeds=args.runs // 3, num_repeats=3), 0)
            n = (args.runs // 3) * 3

            def last(x):
                return np.asarray(x).reshape(n, -1)[:, -100:].mean(axis=1).tolist()
            row.update(reward_mean=s["reward_mean"], reward_ci95=s["reward_ci95"],
                       returns=last(many.returns), eval_returns=last(many.eval_returns))
        out["cells"][f"{env}/{est}"] = row
    Path(args.side_out).write_text(json.dumps(out))


def _timed(train, cfg) -> float:
    t = time.perf_counter()
    train(cfg, 0)
    return time.perf_counter() - t


def run_side(script: str, side: str, env_vars: dict, path: Path, args, learning: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), **env_vars)
    cmd = [sys.executable, script, "--side", side, "--side-out", str(path), "--runs",
           str(args.runs)] + (["--learning"] if learning else [])
    proc = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, timeout=3600)
    if proc.returncode != 0:
        sys.exit(f"{Path(script).name}: the {side!r} side failed:\n{proc.stderr[-2000:]}")
    return json.loads(path.read_text())


def table(title: str, names: tuple, results: dict, args, loads) -> str:
    from scipy import stats
    a_name, b_name = names
    first, second = results[a_name][0], results[b_name][0]
    lines = [f"{title}, {os.cpu_count()} cores, {args.rounds} round(s) of alternating processes "
             f"(load average {loads[0]:.2f} at the start, {loads[1]:.2f} at the end); "
             f"\"{a_name}\": {first['how']}; \"{b_name}\": {second['how']}.", "",
             f"| cell | ms per run-epoch, {a_name} | {b_name} | {a_name} / {b_name} | "
             f"Table 2, {a_name} | Table 2, {b_name} | {b_name} inside {a_name}'s 95% CI | "
             "Welch p, training return | Welch p, evaluation return |",
             "|---|---|---|---|---|---|---|---|---|"]
    for env, est in CELLS:
        key = f"{env}/{est}"
        t_a = statistics.median(r["cells"][key]["ms_per_run_epoch"] for r in results[a_name])
        t_b = statistics.median(r["cells"][key]["ms_per_run_epoch"] for r in results[b_name])
        a, b = first["cells"][key], second["cells"][key]
        p = [stats.ttest_ind(a[k], b[k], equal_var=False).pvalue
             for k in ("returns", "eval_returns")]
        inside = abs(b["reward_mean"] - a["reward_mean"]) <= a["reward_ci95"]
        lines.append(f"| {env} {est.upper()} | {t_a:.3f} | {t_b:.3f} | {t_a / t_b:.2f}x | "
                     f"{a['reward_mean']:.1f} ± {a['reward_ci95']:.1f} | {b['reward_mean']:.1f} "
                     f"± {b['reward_ci95']:.1f} | {'yes' if inside else '**no**'} | {p[0]:.3f} "
                     f"| {p[1]:.3f} |")
    lines += ["", f"Welch tests over {(args.runs // 3) * 3} runs a side of the last-100-epoch "
              "mean return; the paper preset, 500 epochs."]
    return "\n".join(lines) + "\n"


def main(argv, *, script: str, doc: str, title: str, sides: dict, prepare, out: str) -> None:
    """The command line of a two-sided benchmark: sides maps the two side names, in the
    table's order, to their processes' environment variables."""
    p = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=300, help="runs a side for the Welch tests "
                   "(a multiple of 3; default 300)")
    p.add_argument("--rounds", type=int, default=2, help="rounds of timing (default 2)")
    p.add_argument("--out", default=out)
    p.add_argument("--side", choices=tuple(sides), help=argparse.SUPPRESS)
    p.add_argument("--side-out", help=argparse.SUPPRESS)
    p.add_argument("--learning", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.runs < 6 or args.runs % 3:
        p.error(f"--runs={args.runs} must be a multiple of 3, at least 6")
    if args.rounds < 1:
        p.error(f"--rounds={args.rounds} must be at least 1")
    if args.side_out:
        return side_main(args, prepare)
    names = tuple(sides)
    load0 = os.getloadavg()[0]
    results: dict = {name: [] for name in names}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for side in (names if r % 2 == 0 else names[::-1]):
                results[side].append(run_side(script, side, sides[side],
                                              Path(tmp) / f"{side}{r}.json", args,
                                              learning=r == 0))
                print(f"round {r + 1} {side}: " + ", ".join(
                    f"{k} {v['ms_per_run_epoch']:.3f} ms" for k, v in
                    results[side][-1]["cells"].items()), flush=True)
    md = table(title, names, results, args, (load0, os.getloadavg()[0]))
    print(md)
    if args.out:
        write_whole(args.out, md)
