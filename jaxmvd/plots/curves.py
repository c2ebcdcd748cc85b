"""The learning curves: the training return per epoch (Figures 1 and 3) and, where sigma is
learned, sigma per epoch beside it."""
from __future__ import annotations

import warnings
from typing import Sequence

import numpy as np

from jaxmvd.labels import env_label, estimator_label, runs_text
from jaxmvd.plots.common import (FIGSIZE, band, centred_mean, color, learns_sigma, left_out_text,
                                 line_style, mean_ci_per_epoch, mean_limits, plt, result_label,
                                 save, smoothing_window)

_color = color  # the drawing functions below call their line colour `color`


def plot_returns(results: Sequence, path, *, window=None, title=None,
                 env_steps: bool = False) -> None:
    """Figures 1 and 3: the mean training return over runs per epoch and its 95% CI band.

    results: `Result`s of one environment (one per estimator), drawn in the same axes. Where a
    Result learns sigma, a second panel beside it shows sigma per epoch (`plot_sigma`).
    window: the centred average drawn over the per-epoch mean and band (default
    `smoothing_window(epochs)`: 5 epochs for 500; 1 = none), said in the legend.
    env_steps: the x axis counts env steps, branch steps included (`Result.env_steps`, a2c),
    so that estimators compare at the same simulation budget.
    """
    if any(learns_sigma(r) for r in results):
        fig, (ax, ax_sigma) = plt.subplots(1, 2, figsize=(2 * FIGSIZE[0], FIGSIZE[1]))
        draw_sigma(results, ax_sigma)
    else:
        fig, ax = plt.subplots(figsize=FIGSIZE)
    draw_returns(results, ax, window=window, title=title, env_steps=env_steps)
    save(fig, path)


def has_env_steps(results: Sequence) -> bool:
    return all(getattr(r, "env_steps", None) is not None for r in results)


def draw_returns(results: Sequence, ax, *, window=None, title=None,
                 env_steps: bool = False, labels=None, styles=None) -> None:
    """The returns panel of `plot_returns`, into the axes `ax`: per epoch, the mean over the CI
    units (each seed's repeats averaged, diverged runs left out) and its 95% band, both under a
    short centred average (`window` epochs, default `smoothing_window`), which does not lag.
    `labels` and `styles` (one per result) replace the legend's names and the line styles."""
    labels = list(labels) if labels is not None else [result_label(r) for r in results]
    styles = list(styles) if styles is not None else [line_style(r) for r in results]
    means, halves, w, drawn = [], [], window, []
    for i, res in enumerate(results):
        kind = res.config.cell_name
        color = _color(kind, i)
        ok = res.diverged_epoch < 0
        mean, half = mean_ci_per_epoch(res.returns, ok)
        w = smoothing_window(len(mean)) if window is None else max(1, int(window))
        mean_s, lo, hi = (centred_mean(v, w) for v in (mean, mean - half, mean + half))
        means.append(mean_s), halves.append((hi - lo) / 2)
        epochs = res.env_steps[0, 0] if env_steps else np.arange(1, len(mean) + 1)
        drawn.append((res, color, epochs, mean_s, lo, hi, labels[i], styles[i]))
    cfg = results[0].config
    limits = mean_limits(means, halves)
    ax.set_ylim(limits)
    beyond = []   # the estimators whose band leaves every healthy run's (smoothed) returns
    for res, color, epochs, mean_s, lo, hi, label, style in drawn:
        band(ax, epochs, lo, hi, color, limits=limits)
        ax.plot(epochs, mean_s, color=color, linewidth=1.8, linestyle=style, label=label)
        runs = res.returns[res.diverged_epoch < 0].reshape(-1, len(mean_s))
        if len(runs):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                top, foot = (centred_mean(f(runs, axis=0), 1) for f in (np.nanmax, np.nanmin))
            with np.errstate(invalid="ignore"):
                if np.any(hi > top + 1e-9 * np.abs(top)) or np.any(lo < foot - 1e-9 * np.abs(foot)):
                    beyond.append(label)
    ax.set_title(title or f"{env_label(cfg.env)}: training return\n{runs_text(cfg)}",
                 fontsize="medium")
    ax.set_xlabel("env steps of training (branch steps included)" if env_steps else
                  "epoch (a2c: ceil(L / rollout_length) updates)" if cfg.algorithm == "a2c"
                  else "epoch (training episode)")
    ax.set_ylabel("episode return")
    ax.grid(alpha=0.3)
    smooth = f", centred {w}-epoch average" if w and w > 1 else ""
    caption = f"line: mean over runs per epoch{smooth}\nband: its 95% CI over seeds"
    if beyond:
        caption += ("\n" + ", ".join(beyond) + ": band beyond every run's return at some "
                    f"epochs\n(a t interval over {cfg.num_seeds} seeds; not a range of returns)")
    caption += left_out_text(results)
    ax.legend(fontsize="small", loc="best", title_fontsize="x-small", title=caption)


def draw_sigma(results: Sequence, ax, *, title=None) -> None:
    """The policy's std at the start of each epoch (mean ± 95% CI over the CI units), one line per
    Result that learns it; Results on the same schedule share one line (their sigma is the
    same), labelled with all their estimators."""
    means, halves, schedules, bands = [], [], [], []   # schedules: [mean, name, [labels]]
    for i, res in enumerate(results):
        kind = res.config.cell_name
        color = _color(kind, i)
        if res.sigma is None:
            continue
        mean, half = mean_ci_per_epoch(res.sigma, res.diverged_epoch < 0)
        if not learns_sigma(res):
            name = res.config.sigma_schedule
            same = next((s for s in schedules if s[1] == name and s[0].shape == mean.shape
                         and np.allclose(s[0], mean, equal_nan=True)), None)
            if same is None:
                schedules.append([mean, name, [estimator_label(kind)]])
                means.append(mean), halves.append(np.zeros_like(mean))
            else:
                same[2].append(estimator_label(kind))
            continue
        means.append(mean), halves.append(half)
        bands.append((res, kind, color, mean, half))
    cfg = results[0].config
    lims = mean_limits(means, halves)
    if lims is not None:
        lims = (min(lims[0], cfg.sigma_final * 0.9), lims[1])
        ax.set_ylim(lims)
    for res, kind, color, mean, half in bands:
        epochs = np.arange(1, len(mean) + 1)
        band(ax, epochs, mean - half, mean + half, color, limits=lims)
        ax.plot(epochs, mean, color=color, linewidth=1.5, linestyle=line_style(res),
                label=f"{estimator_label(kind)} (learned): mean ± 95% CI")
    for j, (mean, name, labels) in enumerate(schedules):
        epochs = np.arange(1, len(mean) + 1)
        ax.plot(epochs, mean, color="black" if j == 0 else f"C{7 + j}", linewidth=1.5,
                label=f"{name} schedule ({', '.join(labels)})")
    ax.axhline(cfg.sigma_final, color="black", linewidth=0.8, linestyle=":",
               label=f"sigma_final = {cfg.sigma_final:g} (the learned sigma's floor)")
    ax.set_title(title or f"{env_label(cfg.env)}: policy std σ per epoch\n{runs_text(cfg)}",
                 fontsize="medium")
    ax.set_xlabel("epoch (training episode)")
    ax.set_ylabel("σ at the start of the epoch")
    ax.grid(alpha=0.3)
    note = left_out_text([r for r in results if r.sigma is not None])
    ax.legend(fontsize="small", loc="best", title=note.strip() or None,
              title_fontsize="x-small")


__all__ = ["plot_returns", "has_env_steps", "draw_returns", "draw_sigma"]
