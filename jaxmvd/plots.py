"""The paper's figures: training return per epoch (Figures 1 and 3) and the gradient-estimator
variance per epoch on a log axis (Figures 2 and 4), one line per estimator, overlaid; where sigma
is learned, the learned sigma per epoch beside the returns and the variance of the std's gradient.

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


SWITCH_COLORS = ("tab:cyan", "tab:olive", "tab:brown", "tab:pink", "tab:gray")


def estimator_label(kind: str) -> str:
    """"MVD", or "SF → MVD at epoch 250" for a switch's cell name "sf>mvd@250"."""
    if ">" in kind and "@" in kind:
        first, rest = kind.split(">", 1)
        second, epoch = rest.rsplit("@", 1)
        return f"{estimator_label(first)} → {estimator_label(second)} at epoch {epoch}"
    return ESTIMATOR_LABELS.get(kind, kind)


def learns_sigma(result) -> bool:
    return getattr(result, "sigma_grad_variance", None) is not None


def result_label(result) -> str:
    """The legend's name of a Result: its estimator (or switch), ", learned σ" where it is."""
    return estimator_label(result.config.cell_name) + (", learned σ" * learns_sigma(result))


def _style(result) -> str:
    return "--" if learns_sigma(result) else "-"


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
    if kind in ESTIMATOR_COLORS:
        return ESTIMATOR_COLORS[kind]
    return SWITCH_COLORS[i % len(SWITCH_COLORS)] if ">" in kind else f"C{i % 10}"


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

    results: `Result`s of one environment (one per estimator), drawn in the same axes. Where a
    Result learns sigma, a second panel beside it shows sigma per epoch (`plot_sigma`).
    """
    if any(learns_sigma(r) for r in results):
        fig, (ax, ax_sigma) = plt.subplots(1, 2, figsize=(2 * FIGSIZE[0], FIGSIZE[1]))
        draw_sigma(results, ax_sigma)
    else:
        fig, ax = plt.subplots(figsize=FIGSIZE)
    draw_returns(results, ax, window=window, title=title)
    _save(fig, path)


def draw_returns(results: Sequence, ax, *, window: int = ROLLING_WINDOW, title=None) -> None:
    """The returns panel of `plot_returns`, into the axes `ax`."""
    means, halves = [], []
    for i, res in enumerate(results):
        kind = res.config.cell_name
        color = _color(kind, i)
        mean, half = mean_ci_per_epoch(res.returns, res.diverged_epoch < 0)
        means.append(mean), halves.append(half)
        epochs = np.arange(1, len(mean) + 1)
        w = min(window, len(mean))
        ax.fill_between(epochs, mean - half, mean + half, color=color, alpha=0.2, linewidth=0,
                        label=f"{result_label(res)}: mean ± 95% CI")
        ax.plot(epochs, mean, color=color, alpha=0.45, linewidth=0.8, linestyle=_style(res))
        ax.plot(epochs, rolling_mean(mean, w), color=color, linewidth=2.0, linestyle=_style(res),
                label=f"{result_label(res)}: rolling mean ({w} epochs)")
    cfg = results[0].config
    ax.set_ylim(_limits(means, halves))
    ax.set_title(title or f"{env_label(cfg.env)}: training return\n{runs_text(cfg)}",
                 fontsize="medium")
    ax.set_xlabel("epoch (training episode)")
    ax.set_ylabel("episode return")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="best")


def draw_sigma(results: Sequence, ax, *, title=None) -> None:
    """The policy's std at the start of each epoch (mean ± 95% CI over the CI units), one line per
    Result: learned, or the schedule's."""
    means, halves = [], []
    for i, res in enumerate(results):
        kind = res.config.cell_name
        color = _color(kind, i)
        if res.sigma is None:
            continue
        mean, half = mean_ci_per_epoch(res.sigma, res.diverged_epoch < 0)
        means.append(mean), halves.append(half)
        epochs = np.arange(1, len(mean) + 1)
        how = "learned" if learns_sigma(res) else res.config.sigma_schedule + " schedule"
        ax.fill_between(epochs, mean - half, mean + half, color=color, alpha=0.2, linewidth=0)
        ax.plot(epochs, mean, color=color, linewidth=1.5, linestyle=_style(res),
                label=f"{estimator_label(kind)} ({how}): mean ± 95% CI")
    cfg = results[0].config
    ax.axhline(cfg.sigma_final, color="black", linewidth=0.8, linestyle=":",
               label=f"sigma_final = {cfg.sigma_final:g} (the learned sigma's floor)")
    lims = _limits(means, halves)
    if lims is not None:
        ax.set_ylim(min(lims[0], cfg.sigma_final * 0.9), lims[1])
    ax.set_title(title or f"{env_label(cfg.env)}: policy std σ per epoch\n{runs_text(cfg)}",
                 fontsize="medium")
    ax.set_xlabel("epoch (training episode)")
    ax.set_ylabel("σ at the start of the epoch")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="best")


def plot_grad_variance(results: Sequence, path, *, title=None) -> None:
    """Figures 2 and 4: the variance of the actor-gradient estimate dJ/dmu per epoch, log axis.

    The line is the geometric mean over the CI units, the band its 95% CI (both in log10).
    """
    fig, ax = plt.subplots(figsize=FIGSIZE)
    draw_log_variance(results, ax, "grad_variance", title=title)
    _save(fig, path)


def plot_sigma_grad_variance(results: Sequence, path, *, title=None) -> None:
    """As `plot_grad_variance`, for the estimates of dJ/dsigma of the Results that learn sigma."""
    fig, ax = plt.subplots(figsize=FIGSIZE)
    draw_log_variance(results, ax, "sigma_grad_variance", title=title)
    _save(fig, path)


def draw_log_variance(results: Sequence, ax, attr: str = "grad_variance", *, title=None) -> None:
    """The variance per epoch of `attr` ("grad_variance": dJ/dmu, "sigma_grad_variance":
    dJ/dsigma) on a log axis into `ax`; Results without it are skipped."""
    means, halves = [], []
    for i, res in enumerate(results):
        kind = res.config.cell_name
        color = _color(kind, i)
        values = getattr(res, attr, None)
        if values is None:
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            log_var = np.where(values > 0, np.log10(values), np.nan)
        mean, half = mean_ci_per_epoch(log_var, res.diverged_epoch < 0)
        means.append(mean), halves.append(half)
        epochs = np.arange(1, len(mean) + 1)
        ax.fill_between(epochs, 10 ** (mean - half), 10 ** (mean + half), color=color,
                        alpha=0.2, linewidth=0)
        ax.plot(epochs, 10 ** mean, color=color, linewidth=1.2, linestyle=_style(res),
                label=f"{result_label(res)}: geometric mean ± 95% CI")
    cfg = results[0].config
    which = "μ" if attr == "grad_variance" else "σ"
    ax.set_yscale("log")
    ax.set_ylim(_limits(means, halves, log=True))
    what = "gradient-estimator variance" if which == "μ" else "variance of the dJ/dσ estimator"
    ax.set_title(title or f"{env_label(cfg.env)}: {what}\n{runs_text(cfg)}", fontsize="medium")
    ax.set_xlabel("epoch (training episode)")
    ax.set_ylabel(f"variance of dJ/d{which} ({cfg.grad_variance_samples} estimates)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="best")


__all__ = ["plot_returns", "plot_grad_variance", "plot_sigma_grad_variance", "draw_returns",
           "draw_sigma", "draw_log_variance", "learns_sigma", "result_label", "rolling_mean",
           "mean_ci_per_epoch",
           "estimator_label", "env_label", "runs_text", "plural"]
