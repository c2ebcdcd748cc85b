"""The lines a command prints on stdout: the run table (one Table-2 style line per cell) and the
sweep table (one line per point). Columns are as wide as their longest entry."""
from __future__ import annotations

import math

from jaxmvd.cli.flags import show


NO_CI = "n/a"
NO_CI_NOTE = ("± n/a: a 95% CI needs at least 2 seeds (or, with --seeds 1, 2 repeats) whose "
              "runs did not diverge")
ENV_WIDTH, ESTIMATOR_WIDTH = 12, 14   # the run table's narrowest env and estimator columns


def ci_text(x) -> str:
    """A CI half-width, or 'n/a' where there is none (fewer than 2 seeds: NO_CI_NOTE says why)."""
    return f"{x:.1f}" if math.isfinite(x) else NO_CI


def run_widths(results) -> tuple:
    """(env, estimator) column widths of the run table: the longest name, at least ENV_WIDTH and
    ESTIMATOR_WIDTH."""
    return (max([ENV_WIDTH] + [len(r.config.env) for r in results]),
            max([ESTIMATOR_WIDTH] + [len(r.config.cell_name) for r in results]))


def table_header(last: int = 100, widths=(ENV_WIDTH, ESTIMATOR_WIDTH)) -> str:
    env_w, kind_w = widths
    return (f"{'env':<{env_w}} {'estimator':<{kind_w}} {f'reward (last {last}) ± 95% CI':>28}  "
            f"{'CPU s/epoch':>11}  {'compile s':>9}  {'diverged':>8}")


def table_line(result, widths=(ENV_WIDTH, ESTIMATOR_WIDTH)) -> str:
    env_w, kind_w = widths
    s = result.summary()
    reward = f"{s['reward_mean']:.1f} ± {ci_text(s['reward_ci95'])}"
    return (f"{s['env']:<{env_w}} {s['estimator']:<{kind_w}} {reward:>28}  "
            f"{s['cpu_seconds_per_epoch']:>11.4f}  {s['compile_seconds']:>9.1f}  "
            f"{len(s['diverged_runs']):>4}/{s['num_runs']:<3}")


def run_table(results) -> list[str]:
    """The run table: a header and one line per Result, the env and estimator columns sized to
    the names (a long id such as "gymnax:Reacher-misc" keeps the columns aligned), and the note
    on "n/a" where a CI is missing."""
    widths = run_widths(results)
    lines = [table_header(results[0].summary()["last_epochs"], widths)]
    lines += [table_line(r, widths) for r in results]
    if any(not math.isfinite(r.summary()["reward_ci95"]) for r in results):
        lines.append(NO_CI_NOTE)
    return lines


def show_value(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return show(v)


def fmt_reward(x) -> str:
    """One decimal, or three significant digits for a number too large to read that way."""
    return f"{x:.1f}" if not math.isfinite(x) or abs(x) < 1e6 else f"{x:.3g}"


def sweep_table(result, last: int = 100) -> list[str]:
    """One line per point: the axis values, reward ± 95% CI, diverged runs; '*' marks the best
    point of each (env, estimator)."""
    rows = result.summary(last)
    names = list(result.axes)
    best = set()
    for key in {(r["env"], r["estimator"]) for r in rows}:
        ok = [i for i, r in enumerate(rows) if (r["env"], r["estimator"]) == key
              and math.isfinite(r["reward_mean"])]
        if ok:
            best.add(max(ok, key=lambda i: rows[i]["reward_mean"]))
    cells = [[show_value(r[n]) for n in names] for r in rows]
    widths = [max([len(n)] + [len(c[j]) for c in cells]) for j, n in enumerate(names)]
    reward_head = f"reward (last {min(last, result.config.epochs)}) ± 95% CI"
    lines = ["  ".join(n.ljust(w) for n, w in zip(names, widths)) +
             f"  {reward_head:>28}  {'diverged':>8}  best"]
    for i, (r, c) in enumerate(zip(rows, cells)):
        ci = fmt_reward(r['reward_ci95']) if math.isfinite(r['reward_ci95']) else NO_CI
        reward = f"{fmt_reward(r['reward_mean'])} ± {ci}"
        lines.append("  ".join(x.ljust(w) for x, w in zip(c, widths)) +
                     f"  {reward:>28}  {len(r['diverged_runs']):>4}/{r['num_runs']:<3}"
                     f"  {'*' if i in best else ''}".rstrip())
    if any(not math.isfinite(r["reward_ci95"]) and math.isfinite(r["reward_mean"])
           for r in rows):
        lines.append(NO_CI_NOTE)
    return lines
