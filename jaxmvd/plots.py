"""The paper's figures: training return per epoch (Figures 1 and 3) and the gradient-estimator
variance per epoch on a log axis (Figures 2 and 4), one line per estimator, overlaid.

Bands are Student-t 95% intervals across the independent units of `jaxmvd.stats.per_unit`
(each seed's repeats averaged, interval over seeds), computed per epoch; diverged runs are left
out. The variance is averaged in log space (a geometric mean), so its band stays positive.
"""
from __future__ import annotations

import os
import warnings
from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # files only; never a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxmvd.stats import per_unit, t_ci95  # noqa: E402

FIGSIZE = (6.4, 4.0)
DPI = 140
ROLLING_WINDOW = 100

ESTIMATOR_LABELS = {"sf": "SF", "sf-nobaseline": "SF (no baseline)", "mvd": "MVD",
                    "mvd-uncoupled": "MVD (uncoupled)", "pathwise": "pathwise"}
ESTIMATOR_COLORS = {"sf": "tab:blue", "mvd": "tab:orange", "sf-nobaseline": "tab:purple",
                    "mvd-uncoupled": "tab:red", "pathwise": "tab:green"}
ENV_LABELS = {"pendulum-v0": "Pendulum-v0", "Pendulum-v0": "Pendulum-v0",
              "pendulum": "Pendulum-v1", "Pendulum-v1": "Pendulum-v1",
              "mountaincar": "MountainCarContinuous-v0",
              "MountainCarContinuous-v0": "MountainCarContinuous-v0"}


def estimator_label(kind: str) -> str:
    return ESTIMATOR_LABELS.get(kind, kind)


def env_label(name: str) -> str:
    return ENV_LABELS.get(name, name)


def mean_ci_per_epoch(values: np.ndarray, ok: np.ndarray):
    """(mean, 95% half-width) per epoch of (seeds, repeats, epochs) values, over the CI units;
    NaN where an epoch has no finite value (half-width: fewer than two)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return t_ci95(per_unit(values, ok), axis=0)


def _limits(means, halves, log=False):
    """y-limits around the mean lines, widened by 1.5 typical band half-widths, so that the
    wide bands of a few seeds (t quantile 12.7 for two) do not flatten the lines."""
    lines = np.concatenate([np.ravel(m) for m in means])
    bands = np.concatenate([np.ravel(h) for h in halves])
    lines, bands = lines[np.isfinite(lines)], bands[np.isfinite(bands)]
    if not lines.size:
        return None
    lo, hi = lines.min(), lines.max()
    pad = max(1.5 * np.median(bands) if bands.size else 0.0, 0.05 * (hi - lo),
              0.5 if log else 1e-6 * max(abs(lo), abs(hi), 1.0))
    lo, hi = lo - pad, hi + pad
    return (10.0 ** lo, 10.0 ** hi) if log else (lo, hi)


def rolling_mean(x: np.ndarray, window: int = ROLLING_WINDOW) -> np.ndarray:
    """Trailing mean over the last `window` epochs, NaNs skipped (shorter windows at the start)."""
    x = np.asarray(x, np.float64)
    finite = np.isfinite(x)
    sums = np.concatenate([[0.0], np.cumsum(np.where(finite, x, 0.0))])
    counts = np.concatenate([[0], np.cumsum(finite)])
    hi = np.arange(1, len(x) + 1)
    lo = np.maximum(hi - window, 0)
    n = counts[hi] - counts[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (sums[hi] - sums[lo]) / np.maximum(n, 1), np.nan)


def _color(kind, i):
    return ESTIMATOR_COLORS.get(kind, f"C{i % 10}")


def plural(n: int, word: str) -> str:
    return f"{n} {word}{'s' * (n != 1)}"


def runs_text(cfg) -> str:
    """'10 seeds x 3 repeats x 500 epochs'."""
    return (f"{plural(cfg.num_seeds, 'seed')} x {plural(cfg.num_repeats, 'repeat')} x "
            f"{plural(cfg.epochs, 'epoch')}")


def _save(fig, path) -> None:
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=DPI)
    plt.close(fig)


def plot_returns(results: Sequence, path, *, window: int = ROLLING_WINDOW, title=None) -> None:
    """Figures 1 and 3: the mean training return per epoch, its 95% CI band and the rolling mean.

    results: `Result`s of one environment (one per estimator), drawn in the same axes.
    """
    fig, ax = plt.subplots(figsize=FIGSIZE)
    means, halves = [], []
    for i, res in enumerate(results):
        kind, color = res.config.estimator, _color(res.config.estimator, i)
        mean, half = mean_ci_per_epoch(res.returns, res.diverged_epoch < 0)
        means.append(mean), halves.append(half)
        epochs = np.arange(1, len(mean) + 1)
        w = min(window, len(mean))
        ax.fill_between(epochs, mean - half, mean + half, color=color, alpha=0.2, linewidth=0,
                        label=f"{estimator_label(kind)}: mean ± 95% CI")
        ax.plot(epochs, mean, color=color, alpha=0.45, linewidth=0.8)
        ax.plot(epochs, rolling_mean(mean, w), color=color, linewidth=2.0,
                label=f"{estimator_label(kind)}: rolling mean ({w} epochs)")
    cfg = results[0].config
    ax.set_ylim(_limits(means, halves))
    ax.set_title(title or f"{env_label(cfg.env)}: training return\n{runs_text(cfg)}",
                 fontsize="medium")
    ax.set_xlabel("epoch (training episode)")
    ax.set_ylabel("episode return")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    _save(fig, path)


def plot_grad_variance(results: Sequence, path, *, title=None, labels=None) -> None:
    """Figures 2 and 4: the variance of the actor-gradient estimate dJ/dmu per epoch, log axis.

    The line is the geometric mean over the CI units, the band its 95% CI (both in log10).
    labels: one legend label per result (default: the estimator's); a result whose config has
    probe "mixed" is drawn dashed, so both probes of one estimator can share the axis.
    """
    fig, ax = plt.subplots(figsize=FIGSIZE)
    means, halves = [], []
    for i, res in enumerate(results):
        kind, color = res.config.estimator, _color(res.config.estimator, i)
        label = estimator_label(kind) if labels is None else labels[i]
        style = "--" if getattr(res.config, "probe", "frozen") == "mixed" else "-"
        with np.errstate(divide="ignore", invalid="ignore"):
            log_var = np.where(res.grad_variance > 0, np.log10(res.grad_variance), np.nan)
        mean, half = mean_ci_per_epoch(log_var, res.diverged_epoch < 0)
        means.append(mean), halves.append(half)
        epochs = np.arange(1, len(mean) + 1)
        ax.fill_between(epochs, 10 ** (mean - half), 10 ** (mean + half), color=color,
                        alpha=0.2, linewidth=0)
        ax.plot(epochs, 10 ** mean, color=color, linewidth=1.2, linestyle=style,
                label=f"{label}: geometric mean ± 95% CI")
    cfg = results[0].config
    ax.set_yscale("log")
    ax.set_ylim(_limits(means, halves, log=True))
    ax.set_title(title or f"{env_label(cfg.env)}: gradient-estimator variance\n"
                          f"{runs_text(cfg)}", fontsize="medium")
    ax.set_xlabel("epoch (training episode)")
    ax.set_ylabel(f"variance of dJ/dμ ({cfg.grad_variance_samples} estimates)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    _save(fig, path)


__all__ = ["plot_returns", "plot_grad_variance", "rolling_mean", "mean_ci_per_epoch",
           "estimator_label", "env_label", "runs_text", "plural"]
