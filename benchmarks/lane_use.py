"""How much of the episode loops' lane-steps do useful work (issue 26, item 1), per paper cell.

    python benchmarks/lane_use.py                 # the four paper cells, 30 runs x 500 epochs
    python benchmarks/lane_use.py --epochs 100 --cells mountaincar:sf

Every run is a `vmap` lane, and a device's lanes run in groups (`jaxmvd.trainer.lane_layout`,
with the runner's `lanes_per_group`: one lane a group for MountainCar on the CPU;
--vmapped counts the executor's vmapped groups instead) whose episode loops step until the
group's longest episode has ended: the training episode in
blocks of `fast_ac.BLOCK` steps, the evaluation episode step by step. A lane whose episode has
ended is stepped and its results thrown away. From `Result.episode_length` and
`Result.eval_length` (the steps of each run's episodes) and the layout this prints, per cell,
the fraction of the loops' lane-steps that belong to a live episode: useful / executed, with
executed = per group and epoch, (the group's longest episode, rounded up to whole blocks for
training) x (the group's lanes). 1 / fraction bounds what removing the idle lane-steps could
buy the loops, were all their time work per lane (the dispatch per loop step, which does not
grow with the lanes, is not idle work). Writes lane_use.md (whole or not at all) to --out.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from benchmark_output import write_whole

HERE = Path(__file__).resolve().parent
CELLS = ("pendulum:sf", "pendulum:mvd", "mountaincar:sf", "mountaincar:mvd")


def fractions(lengths: np.ndarray, per_group: int, block: int = 1):
    """Per epoch, useful / executed lane-steps of lanes (runs, epochs) in consecutive groups of
    per_group lanes, each group's loop running to its longest episode in whole blocks."""
    runs, epochs = lengths.shape
    useful = lengths.sum(axis=0).astype(np.float64)
    executed = np.zeros(epochs)
    for g in range(0, runs, per_group):
        group = lengths[g:g + per_group]
        executed += np.ceil(group.max(axis=0) / block) * block * len(group)
    return useful / executed, useful, executed


def measure(env: str, estimator: str, epochs: int, seed: int, vmapped: bool = False):
    import jax

    import envs
    from jaxmvd import Config, algorithms, train, trainer
    from jaxmvd.algorithms.fast_ac import BLOCK
    cfg = Config.paper(env, estimator, epochs=epochs)
    devices = len(jax.devices())
    if vmapped:
        padded, groups = trainer.lane_layout(cfg.num_runs, cfg.num_runs, devices)
    else:
        padded, groups = trainer.runner_layout(cfg, algorithms.make_runner(cfg, envs.make(env)),
                                               jax.devices())
    if padded != cfg.num_runs:
        raise SystemExit(f"{cfg.num_runs} runs pad to {padded} lanes on {devices} devices: the "
                         "padding lanes' episodes are not reported; choose runs that divide")
    per_group = padded // (devices * groups)
    start = time.perf_counter()
    res = train(cfg, seed)
    wall = time.perf_counter() - start
    rows = {}
    for name, lengths, block in (("training", res.episode_length, BLOCK),
                                 ("evaluation", res.eval_length, 1)):
        x = lengths.reshape(cfg.num_runs, epochs)
        frac, useful, executed = fractions(x, per_group, block)
        rows[name] = dict(frac=useful.sum() / executed.sum(), q=np.quantile(frac, [0.1, 0.5, 0.9]),
                          early=useful[:50].sum() / executed[:50].sum(),
                          late=useful[-100:].sum() / executed[-100:].sum(),
                          mean_len=x.mean(), mean_max=executed.mean() / cfg.num_runs)
    tu = res.episode_length.sum() + res.eval_length.sum()
    te = sum(fractions(getattr(res, f).reshape(cfg.num_runs, epochs), per_group, b)[2].sum()
             for f, b in (("episode_length", BLOCK), ("eval_length", 1)))
    return dict(cell=f"{env} {estimator.upper()}", rows=rows, combined=tu / te,
                per_group=per_group, groups=groups * devices, wall=wall)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--epochs", type=int, default=500, help="epochs per cell (default 500)")
    parser.add_argument("--cells", default=",".join(CELLS),
                        help=f"comma list of env:estimator (default {','.join(CELLS)})")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--vmapped", action="store_true", help="count the lane-steps of the "
                        "executor's vmapped groups, not of the runner's (the results are those "
                        "of the runner's groups either way)")
    parser.add_argument("--out", type=Path, default=HERE / "results")
    args = parser.parse_args(argv)
    cells = [c.split(":") for c in args.cells.split(",")]
    bad = [c for c in cells if len(c) != 2 or c[0] not in ("pendulum", "mountaincar")
           or c[1] not in ("sf", "mvd")]
    if bad or args.epochs < 1:
        parser.error(f"--cells {args.cells!r} must be env:estimator with env pendulum or "
                     "mountaincar and estimator sf or mvd; --epochs >= 1")
    os.environ.setdefault("JAX_NUM_CPU_DEVICES", str(os.cpu_count() or 1))
    import jax
    flag = " --vmapped" if args.vmapped else ""
    lines = [f"Measured by `python benchmarks/lane_use.py --epochs {args.epochs}{flag}` on "
             f"{len(jax.devices())} {jax.devices()[0].platform} device(s), jax {jax.__version__}; "
             "paper preset, 30 runs per cell. Useful fraction = lane-steps of live episodes / "
             "lane-steps the loop executed (groups of lanes run to their longest episode).", "",
             "| cell | loop | useful fraction (all epochs) | per epoch: 10% / median / 90% | "
             "first 50 epochs | last 100 epochs | mean episode steps | mean of the groups' "
             "longest |", "|---|---|---|---|---|---|---|---|"]
    summary = []
    for env, est in cells:
        m = measure(env, est, args.epochs, args.seed, args.vmapped)
        for name, r in m["rows"].items():
            q = " / ".join(f"{v:.3f}" for v in r["q"])
            lines.append(f"| {m['cell']} | {name} | {r['frac']:.3f} | {q} | {r['early']:.3f} | "
                         f"{r['late']:.3f} | {r['mean_len']:.1f} | {r['mean_max']:.1f} |")
        summary.append(f"- {m['cell']}: both loops {m['combined']:.3f} useful (groups of "
                       f"{m['per_group']} lanes, {m['groups']} groups); removing every idle "
                       f"lane-step could make the loops at most {1 / m['combined']:.2f}x faster")
        print(lines[-2], lines[-1], summary[-1], sep="\n", flush=True)
    load = os.getloadavg()
    text = "\n".join(lines + [""] + summary + [
        "", f"Load average (1, 5, 15 min) at the end: {load[0]:.2f}, {load[1]:.2f}, "
        f"{load[2]:.2f}", ""])
    name = "lane_use-vmapped.md" if args.vmapped else "lane_use.md"
    write_whole(args.out / name, text)
    print(f"wrote {args.out / name}")


if __name__ == "__main__":
    sys.exit(main())
