"""The reward against each swept value of a `SweepResult` (sensitivity.png)."""
from __future__ import annotations

import numpy as np

from jaxmvd.labels import env_label, estimator_label, runs_text
from jaxmvd.plots.common import FIGSIZE, color, draw_clipped_errorbar, plt, robust_limits, save

_color = color  # the drawing functions below call their line colour `color`


def _log_axis(name: str, values) -> bool:
    """Step sizes (and any positive axis spanning a factor of 20 or more) on a log axis."""
    nums = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if len(nums) != len(values) or not nums or min(nums) <= 0:
        return False
    return name.endswith("_lr") or max(nums) / min(nums) >= 20


def _show_tick(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _dodge(xs, i, count, log, numeric):
    """Shift estimator i's x positions a little, so that error bars at the same value do not
    hide each other."""
    offset = i - (count - 1) / 2
    if not numeric:
        return [x + 0.06 * offset for x in xs]
    if log:
        return [x * 10 ** (0.015 * offset) for x in xs]
    span = (max(xs) - min(xs)) or 1.0
    return [x + 0.008 * span * offset for x in xs]


def plot_sensitivity(result, path, *, last: int = 100, title=None) -> None:
    """The reward (mean of the last `last` epochs, ± 95% CI over seeds) against each swept value
    of a `SweepResult`: a row of panels per env, a panel per swept axis, a line per estimator.

    Along one axis the other swept axes are held at the values of that estimator's best point
    (a profile through the best point). A point where some runs diverged is drawn with a red
    ring (those runs are left out of the mean); one where all did is a red cross at the
    panel's foot. A mean far outside the others (a run that blew up without a NaN) is drawn as
    a triangle at the panel's edge, its value written beside it.
    """
    axes = result.axes
    rows = result.summary(last)
    envs = list(axes.get("env", (result.config.env,)))
    kinds = list(axes.get("estimator", (result.config.estimator,)))
    swept = [n for n, v in axes.items() if n not in ("env", "estimator") and len(v) > 1]
    swept = swept or ["estimator"]
    fig, grid = plt.subplots(len(envs), len(swept), squeeze=False,
                             figsize=(FIGSIZE[0] * (0.75 if len(swept) > 1 else 1.0) * len(swept),
                                      FIGSIZE[1] * (0.85 if len(envs) > 1 else 1.0) * len(envs)))
    marked = set()
    for r, env in enumerate(envs):
        for c, name in enumerate(swept):
            ax = grid[r][c]
            values = list(axes[name]) if name in axes else kinds
            log = _log_axis(name, values)
            numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
            xs = values if numeric else list(range(len(values)))
            drawn = []
            for i, kind in enumerate(kinds):
                mine = [row for row in rows if row.get("env", env) == env
                        and row.get("estimator", kind) == kind]
                ok = [row for row in mine if np.isfinite(row["reward_mean"])]
                if not mine:
                    continue
                best = max(ok, key=lambda row: row["reward_mean"]) if ok else mine[0]
                line = []
                for v in values:
                    want = {n: best[n] for n in swept if n != name and n in axes}
                    want[name] = v
                    hit = [row for row in mine if all(row[k] == w for k, w in want.items())]
                    line.append(hit[0] if hit else None)
                if name == "estimator":
                    line = [row if row is not None and row["estimator"] == kind else None
                            for row in line]
                y = np.array([row["reward_mean"] if row else np.nan for row in line], float)
                h = np.array([row["reward_ci95"] if row else np.nan for row in line], float)
                drawn.append((kind, _color(kind, i), _dodge(xs, i, len(kinds), log, numeric),
                              y, h, line))
            limits = robust_limits([v for d in drawn for v in d[3]],
                                    [v for d in drawn for v in d[4]]) or (-np.inf, np.inf)
            if np.all(np.isfinite(limits)):
                ax.set_ylim(limits)
            for kind, color, at, y, h, line in drawn:
                inside = np.isfinite(y) & (y >= limits[0]) & (y <= limits[1])
                ax.plot(at, np.where(inside, y, np.nan), color=color, marker="o",
                        markersize=4, linewidth=1.5, label=estimator_label(kind))
                if np.all(np.isfinite(limits)):   # bars cut at the axis, points off it marked
                    draw_clipped_errorbar(ax, at, y, h, *limits, color=color, marker=None)
                for x, yy, ins, row in zip(at, y, inside, line):
                    if row is None:
                        continue
                    if row["diverged_runs"] and np.isfinite(yy):
                        ax.plot([x], [yy if ins else float(np.clip(yy, *limits))], marker="o",
                                markersize=12, markerfacecolor="none", markeredgecolor="red",
                                linestyle="none", clip_on=False,
                                label=None if "some" in marked else "some runs diverged")
                        marked.add("some")
                    elif not np.isfinite(yy):
                        ax.plot([x], [0.04], marker="X", markersize=9, color="red",
                                linestyle="none", transform=ax.get_xaxis_transform(),
                                label=None if "all" in marked else "all runs diverged")
                        marked.add("all")
            if log:
                ax.set_xscale("log")
            if numeric:   # a tick at each swept value, labelled; no minor labels to collide
                from matplotlib.ticker import NullFormatter
                ax.set_xticks(values, [_show_tick(v) for v in values])
                ax.xaxis.set_minor_formatter(NullFormatter())
            else:
                ax.set_xticks(xs, [str(v) for v in values])
            ax.set_xlabel(name)
            ax.set_ylabel(f"reward (last {min(last, result.config.epochs)} epochs) ± 95% CI"
                          if c == 0 else "")
            ax.set_title(env_label(env), fontsize="medium")
            ax.grid(alpha=0.3)
            ax.legend(fontsize="small", loc="best")
    first = result.configs.flat[0]
    fig.suptitle(title or f"Sensitivity: {runs_text(first)} per point; other axes at each "
                          f"estimator's best", fontsize="medium")
    save(fig, path)


__all__ = ["plot_sensitivity"]
