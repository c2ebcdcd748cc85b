"""XLA's small-loop kernels (`jaxmvd.backend.use_small_loop_kernels`) on and off: the speed of
the four paper cells, and whether they learn alike.

    python benchmarks/small_loops.py [--runs 300] [--rounds 2]
                                     [--out benchmarks/results/small_loops.md]

XLA reads the threshold once, when its backend starts, so each side runs in its own process:
"off" with JAXMVD_SMALL_LOOP_BYTES=0 (XLA's default), "on" with jaxmvd's default. The kernels
compute the same operations in another order in places, so the results differ in their last
bits, and after many chaotic steps in their runs; what must not change is what the runs learn.
Per paper cell (`Config.paper`, through `jaxmvd.train`):
- ms per run-epoch of the 30-run cell (a second call, compile apart; the best of 3 calls), on
  and off, in --rounds rounds of alternating processes (the medians over rounds are shown);
- Table 2's row on each side (root key 0, 10 seeds x 3 repeats: reward ± 95% CI), and whether
  "on" lies inside "off"'s interval;
- a Welch test over --runs runs (runs / 3 seeds x 3 repeats, key 0) of the last-100-epoch mean
  training and evaluation return between the two sides.
Prints a Markdown table; --out writes it whole.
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
SIDES = {"off": "0", "on": ""}


def side_main(args) -> None:
    """One side, in this process: time each cell, then its Table 2 row and the many runs."""
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from jaxmvd import Config, backend, train
    out = dict(small_loops=backend.small_loop_kernels_on(), cells={})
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


def run_side(side: str, path: Path, args, learning: bool) -> dict:
    env = dict(os.environ, JAXMVD_SMALL_LOOP_BYTES=SIDES[side], PYTHONPATH=str(ROOT))
    cmd = [sys.executable, __file__, "--side-out", str(path), "--runs", str(args.runs)]
    cmd += ["--learning"] if learning else []
    proc = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, timeout=3600)
    if proc.returncode != 0:
        sys.exit(f"small_loops.py: the {side!r} side failed:\n{proc.stderr[-2000:]}")
    return json.loads(path.read_text())


def table(results: dict, args, loads) -> str:
    from scipy import stats
    on, off = results["on"][0], results["off"][0]
    lines = [f"XLA's small-loop kernels on and off, {os.cpu_count()} cores, {args.rounds} "
             f"round(s) of alternating processes (load average {loads[0]:.2f} at the start, "
             f"{loads[1]:.2f} at the end); \"on\" used jaxmvd's threshold: "
             f"{on['small_loops']}, \"off\": {off['small_loops']}.", "",
             "| cell | ms per run-epoch, off | on | off / on | Table 2, off | Table 2, on | "
             "on inside off's 95% CI | Welch p, training return | Welch p, evaluation return |",
             "|---|---|---|---|---|---|---|---|---|"]
    for env, est in CELLS:
        key = f"{env}/{est}"
        t_off = statistics.median(r["cells"][key]["ms_per_run_epoch"] for r in results["off"])
        t_on = statistics.median(r["cells"][key]["ms_per_run_epoch"] for r in results["on"])
        a, b = off["cells"][key], on["cells"][key]
        p = [stats.ttest_ind(a[k], b[k], equal_var=False).pvalue
             for k in ("returns", "eval_returns")]
        inside = abs(b["reward_mean"] - a["reward_mean"]) <= a["reward_ci95"]
        lines.append(f"| {env} {est.upper()} | {t_off:.3f} | {t_on:.3f} | {t_off / t_on:.2f}x | "
                     f"{a['reward_mean']:.1f} ± {a['reward_ci95']:.1f} | {b['reward_mean']:.1f} "
                     f"± {b['reward_ci95']:.1f} | {'yes' if inside else '**no**'} | {p[0]:.3f} "
                     f"| {p[1]:.3f} |")
    lines += ["", f"Welch tests over {(args.runs // 3) * 3} runs a side of the last-100-epoch "
              "mean return; the paper preset, 500 epochs."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=300, help="runs a side for the Welch tests "
                   "(a multiple of 3; default 300)")
    p.add_argument("--rounds", type=int, default=2, help="rounds of timing (default 2)")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "small_loops.md"))
    p.add_argument("--side-out", help=argparse.SUPPRESS)
    p.add_argument("--learning", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.runs < 6 or args.runs % 3:
        p.error(f"--runs={args.runs} must be a multiple of 3, at least 6")
    if args.rounds < 1:
        p.error(f"--rounds={args.rounds} must be at least 1")
    if args.side_out:
        return side_main(args)
    load0 = os.getloadavg()[0]
    results = {"off": [], "on": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for side in (("off", "on") if r % 2 == 0 else ("on", "off")):
                results[side].append(run_side(side, Path(tmp) / f"{side}{r}.json", args,
                                              learning=r == 0))
                print(f"round {r + 1} {side}: " + ", ".join(
                    f"{k} {v['ms_per_run_epoch']:.3f} ms" for k, v in
                    results[side][-1]["cells"].items()), flush=True)
    md = table(results, args, (load0, os.getloadavg()[0]))
    print(md)
    if args.out:
        write_whole(args.out, md)


if __name__ == "__main__":
    main()
