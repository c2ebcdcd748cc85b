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

from jaxmvd.labels import (ENV_LABELS, ESTIMATOR_LABELS, env_label, estimator_label,  # noqa: E402,F401,E501
                           plural, runs_text)
from jaxmvd.stats import per_unit, t_ci95  # noqa: E402

FIGSIZE = (6.4, 4.0)
DPI = 140
ROLLING_WINDOW = 100

ESTIMATOR_COLORS = {"sf": "tab:blue", "mvd": "tab:orange", "sf-nobaseline": "tab:purple",
                    "mvd-uncoupled": "tab:red", "pathwise": "tab:green"}
SWITCH_COLORS = ("tab:cyan", "tab:olive", "tab:brown", "tab:pink", "tab:gray")


def learns_sigma(result) -> bool:
    return getattr(result, "sigma_grad_variance", None) is not None


def result_label(result) -> str:
    """The legend's name of a Result: its estimator (or switch), ", learned σ" where it is."""
    return estimator_label(result.config.cell_name) + (", learned σ" * learns_sigma(result))


def _style(result) -> str:
    return "--" if learns_sigma(result) else "-"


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
    """Trailing mean over the last `window` epochs, NaNs skipped (shorter windows at the start).
    Not drawn any more (it lags a rising curve by up to `window` epochs; the figures use
    `centred_mean`); kept for callers."""
    x = np.asarray(x, np.float64)
    finite = np.isfinite(x)
    sums = np.concatenate([[0.0], np.cumsum(np.where(finite, x, 0.0))])
    counts = np.concatenate([[0], np.cumsum(finite)])
    hi = np.arange(1, len(x) + 1)
    lo = np.maximum(hi - window, 0)
    n = counts[hi] - counts[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (sums[hi] - sums[lo]) / np.maximum(n, 1), np.nan)


def color(kind, i):
    if kind in ESTIMATOR_COLORS:
        return ESTIMATOR_COLORS[kind]
    return SWITCH_COLORS[i % len(SWITCH_COLORS)] if ">" in kind else f"C{i % 10}"


_color = color  # the drawing functions below call their line colour `color`


def save(fig, path) -> None:
    fig.tight_layout()
    fig.savefig(os.fspath(path), dpi=DPI)
    plt.close(fig)


def smoothing_window(epochs: int) -> int:
    """The centred average drawn over the per-epoch mean: 5 epochs for the paper's 500, 3 for
    200 to 399, none (1) below 200; always odd, so that it does not shift the curve."""
    return max(1, 2 * (int(epochs) // 200) + 1)


def centred_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over `window` (odd) epochs, NaNs skipped; near the ends the window
    shrinks symmetrically (epoch 1 is itself), so the curve never lags or leads."""
    x = np.asarray(x, np.float64)
    n, h = len(x), max(int(window), 1) // 2
    if h == 0 or n == 0:
        return x.copy()
    finite = np.isfinite(x)
    sums = np.concatenate([[0.0], np.cumsum(np.where(finite, x, 0.0))])
    counts = np.concatenate([[0], np.cumsum(finite)])
    i = np.arange(n)
    half = np.minimum(h, np.minimum(i, n - 1 - i))
    lo, hi = i - half, i + half + 1
    k = counts[hi] - counts[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(k > 0, (sums[hi] - sums[lo]) / np.maximum(k, 1), np.nan)
    return np.where(finite, out, np.nan)   # an epoch with no value stays a gap


def _band(ax, epochs, lo, hi, color, alpha=0.15, edge_alpha=0.75, limits=None):
    """A 95% band: a light fill with an outline in the colour, so that where two estimators'
    bands overlap both edges stay visible (not one blended colour). limits: the axis' y range;
    the band is cut at it, and where it leaves it a triangle at the edge (as
    `draw_clipped_errorbar`'s) marks the epoch of its furthest end, that end's value written."""
    from matplotlib.colors import to_rgba
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if limits is not None:
        for ends, above in ((hi, True), (lo, False)):
            beyond = (ends > limits[1]) if above else (ends < limits[0])
            beyond &= np.isfinite(ends)
            if beyond.any():
                i = int(np.nanargmax(np.where(beyond, ends if above else -ends, -np.inf)))
                _mark_off_axis(ax, np.asarray(epochs)[i], limits[1] if above else limits[0],
                               above, color, f"{ends[i]:.3g}")
        lo, hi = np.clip(lo, *limits), np.clip(hi, *limits)
    ax.fill_between(epochs, lo, hi, facecolor=to_rgba(color, alpha),
                    edgecolor=to_rgba(color, edge_alpha), linewidth=0.6)


def _mark_off_axis(ax, x, edge, above: bool, color, text, size=7) -> None:
    """A triangle at the y range's edge `edge` (data coordinates), pointing out of the axes,
    with `text` beside it: what lies beyond the axis there."""
    ax.plot([x], [edge], marker="^" if above else "v", markersize=size, color=color,
            linestyle="none", clip_on=False, zorder=4)
    ax.annotate(text, (x, edge), xytext=(4, -9 if above else 3), textcoords="offset points",
                ha="left", fontsize="x-small", color=color, annotation_clip=False)


def draw_clipped_errorbar(ax, x, y, half, lo=None, hi=None, *, color, marker="o",
                          markersize=4, capsize=3, linewidth=1.5, label=None):
    """Error bars y ± half at x that never leave the y range [lo, hi] (default: the axes'
    current range, which is then fixed). A bar end beyond the range stops at its edge under a
    triangle pointing out, its half-width written ("±2.98e+03"); a point beyond the range is a
    larger triangle at the edge with its value written. Ends inside have caps. marker=None
    draws no point inside the range (a bar chart's bar, or the caller's line, shows it).
    Non-finite y is skipped, a non-finite half draws no bar. Returns the mask of the points
    inside the range."""
    from matplotlib.collections import LineCollection
    if lo is None or hi is None:
        cur = ax.get_ylim()
        lo, hi = cur[0] if lo is None else lo, cur[1] if hi is None else hi
    ax.set_ylim(lo, hi)
    x, y = np.atleast_1d(np.asarray(x, float)), np.atleast_1d(np.asarray(y, float))
    half = np.broadcast_to(np.asarray(half, float), y.shape)
    inside = np.isfinite(y) & (y >= lo) & (y <= hi)
    segments, caps = [], []
    for xi, yi, hi_, ins in zip(x, y, half, inside):
        if not np.isfinite(yi):
            continue
        if not ins:
            _mark_off_axis(ax, xi, hi if yi > hi else lo, yi > hi, color, f"{yi:.3g}",
                           size=9)
        if not (np.isfinite(hi_) and hi_ > 0):
            continue
        a, b = yi - hi_, yi + hi_
        if b < lo or a > hi:
            continue
        segments.append([(xi, max(a, lo)), (xi, min(b, hi))])
        for end, beyond, above in ((a, a < lo, False), (b, b > hi, True)):
            if not beyond:
                caps.append((xi, end))
            elif ins or above != (yi > hi):   # (not at the edge where the point's mark is)
                _mark_off_axis(ax, xi, hi if above else lo, above, color, f"±{hi_:.3g}")
    if segments:
        ax.add_collection(LineCollection(segments, colors=[color], linewidths=linewidth,
                                         zorder=3), autolim=False)
    for cx, cy in caps if capsize else ():   # one artist per cap: no line joins two points
        ax.plot([cx], [cy], marker="_", linestyle="none", markersize=2 * capsize,
                markeredgewidth=linewidth, color=color, zorder=3)
    if marker is not None:   # (an empty line where none is inside: the legend still has it)
        ax.plot(x[inside], y[inside], marker=marker, markersize=markersize, linestyle="none",
                color=color, label=label, zorder=4)
    return inside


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
                 env_steps: bool = False) -> None:
    """The returns panel of `plot_returns`, into the axes `ax`: per epoch, the mean over the CI
    units (each seed's repeats averaged, diverged runs left out) and its 95% band, both under a
    short centred average (`window` epochs, default `smoothing_window`), which does not lag."""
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
        drawn.append((res, color, epochs, mean_s, lo, hi))
    cfg = results[0].config
    limits = _limits(means, halves)
    ax.set_ylim(limits)
    beyond = []   # the estimators whose band leaves every healthy run's (smoothed) returns
    for res, color, epochs, mean_s, lo, hi in drawn:
        _band(ax, epochs, lo, hi, color, limits=limits)
        ax.plot(epochs, mean_s, color=color, linewidth=1.8, linestyle=_style(res),
                label=result_label(res))
        runs = res.returns[res.diverged_epoch < 0].reshape(-1, len(mean_s))
        if len(runs):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                top, foot = (centred_mean(f(runs, axis=0), 1) for f in (np.nanmax, np.nanmin))
            with np.errstate(invalid="ignore"):
                if np.any(hi > top + 1e-9 * np.abs(top)) or np.any(lo < foot - 1e-9 * np.abs(foot)):
                    beyond.append(result_label(res))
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


def left_out_text(results: Sequence, labels=None) -> str:
    """'\\nSF: 1 of 6 runs left out (diverged)' per Result with diverged runs (a line each), ''
    if none: the figures' means and bands are over the healthy runs only."""
    parts = []
    for i, res in enumerate(results):
        k, n = int(np.sum(res.diverged_epoch >= 0)), int(np.size(res.diverged_epoch))
        if k:
            label = result_label(res) if labels is None else labels[i]
            parts.append(f"\n{label}: {k} of {n} runs left out (diverged)")
    return "".join(parts)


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
    lims = _limits(means, halves)
    if lims is not None:
        lims = (min(lims[0], cfg.sigma_final * 0.9), lims[1])
        ax.set_ylim(lims)
    for res, kind, color, mean, half in bands:
        epochs = np.arange(1, len(mean) + 1)
        _band(ax, epochs, mean - half, mean + half, color, limits=lims)
        ax.plot(epochs, mean, color=color, linewidth=1.5, linestyle=_style(res),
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


def plot_grad_variance(results: Sequence, path, *, title=None, labels=None) -> None:
    """Figures 2 and 4: the variance of the actor-gradient estimate dJ/dmu per epoch, log axis.

    The line is the geometric mean over the CI units, the band its 95% CI (both in log10).
    labels: one legend label per result (default: the estimator's); a result whose config has
    probe "mixed" is drawn dashed, so both probes of one estimator can share the axis. The
    axis' range comes from the bulk of each line (`bulk_log_limits`); the legend, below the
    axes, says which epochs fall outside it.
    """
    fig, ax = plt.subplots(figsize=FIGSIZE)
    draw_log_variance(results, ax, "grad_variance", title=title, labels=labels)
    save(fig, path)


def plot_sigma_grad_variance(results: Sequence, path, *, title=None) -> None:
    """As `plot_grad_variance`, for the estimates of dJ/dsigma of the Results that learn sigma."""
    fig, ax = plt.subplots(figsize=FIGSIZE)
    draw_log_variance(results, ax, "sigma_grad_variance", title=title)
    save(fig, path)


BULK_PERCENTILES = (1.0, 99.0)   # each line's values that set a log axis' range
BULK_PAD = 0.3                   # decades of margin around them


def bulk_log_limits(log_means, log_halves=()):
    """(lo, hi) in log10 from the bulk of each line: its 1st to 99th percentile over epochs, with
    a margin of BULK_PAD decades (or 1.5 typical band half-widths). A few extreme epochs (MVD's
    first ones, when theta is still near 0) then do not stretch the axis by decades."""
    los, his = [], []
    for m in log_means:
        m = np.asarray(m, float)
        m = m[np.isfinite(m)]
        if m.size:
            lo, hi = np.percentile(m, BULK_PERCENTILES)
            los.append(lo), his.append(hi)
    if not los:
        return None
    bands = np.concatenate([np.ravel(h) for h in log_halves]) if len(log_halves) else \
        np.array([])
    bands = bands[np.isfinite(bands)]
    pad = max(BULK_PAD, 1.5 * float(np.median(bands)) if bands.size else 0.0)
    return min(los) - pad, max(his) + pad


def _epoch_ranges(epochs: np.ndarray, most: int = 3) -> str:
    """[1, 2, 3, 7, 9, 10] -> 'epochs 1-3, 7, 9-10' (at most `most` ranges, then '...')."""
    runs, start = [], None
    for i, e in enumerate(epochs):
        if start is None:
            start = e
        if i + 1 == len(epochs) or epochs[i + 1] != e + 1:
            runs.append(f"{start}" if start == e else f"{start}-{e}")
            start = None
    text = ", ".join(runs[:most]) + (", ..." if len(runs) > most else "")
    return f"epoch{'s' * (len(epochs) > 1)} {text}"


def clipped_text(labels, log_means, limits) -> str:
    """Which epochs of each line lie outside the axis' range (lo, hi), in words; '' if none."""
    parts = []
    for label, m in zip(labels, log_means):
        m = np.asarray(m, float)
        for side, mask in (("below", m < limits[0]), ("above", m > limits[1])):
            where = np.flatnonzero(mask & np.isfinite(m)) + 1
            if where.size:
                parts.append(f"{label}: {_epoch_ranges(where)} {side}")
    return "; ".join(parts)


def plot_grad_snr(results: Sequence, path, *, title=None) -> None:
    """The variance probe's signal-to-noise ratio |mean| / std of its dJ/dmu estimates per
    epoch (`Result.grad_snr`), drawn as `plot_grad_variance` draws the variance (log axis,
    geometric mean and its 95% CI)."""
    fig, ax = plt.subplots(figsize=FIGSIZE)
    draw_log_variance(results, ax, "grad_snr", title=title)
    save(fig, path)


def plot_unbiased_grad_variance(results: Sequence, path, *, title=None) -> None:
    """As `plot_grad_variance`, for the variance of the unbiased estimates of dJ/dmu
    (`Result.unbiased_grad_variance`: with c, where an MVD signal leaves it out)."""
    fig, ax = plt.subplots(figsize=FIGSIZE)
    draw_log_variance(results, ax, "unbiased_grad_variance", title=title)
    save(fig, path)


def has_truth(result) -> bool:
    """Whether the Result carries the gradient-truth diagnostics (an env with exact_gradient)."""
    return getattr(result, "probe_cosine", None) is not None


def plot_gradient_truth(results: Sequence, path, *, title=None) -> None:
    """Gradient truth per epoch (the Results with it; `Result.probe_cosine` etc.): left, the
    cosine similarity with the true dJ/d(K, b) on a linear axis in [-1, 1], of the probe's mean
    whole-episode estimate (solid) and of the training episode's summed direction (dotted); right,
    the probe's SNR ||mean|| / sqrt(tr Cov) (`grad_snr_norm`) on a log axis. Lines: mean over the
    CI units (geometric for the SNR), bands their 95% CI."""
    from matplotlib.ticker import MaxNLocator
    truth = [r for r in results if has_truth(r)]
    fig, (left, right) = plt.subplots(1, 2, figsize=(2 * FIGSIZE[0], FIGSIZE[1] + 1.0))
    undefined = []   # lines whose first epochs have no value: the estimate was the zero vector
    for i, res in enumerate(truth):
        color, label = _color(res.config.cell_name, i), result_label(res)
        ok = res.diverged_epoch < 0
        for attr, style, what in (("probe_cosine", "-", "probe mean"),
                                  ("grad_cosine", ":", "training episode")):
            mean, half = mean_ci_per_epoch(getattr(res, attr), ok)
            epochs = np.arange(1, len(mean) + 1)
            if style == "-":   # a cosine lies in [-1, 1]: its band is cut there, inside the axis
                left.fill_between(epochs, np.clip(mean - half, -1, 1),
                                  np.clip(mean + half, -1, 1), color=color, alpha=0.2,
                                  linewidth=0)
            left.plot(epochs, mean, color=color, linestyle=style, linewidth=1.2,
                      label=f"{label}: {what}")
            finite = np.flatnonzero(np.isfinite(mean))
            if finite.size and finite[0] > 0:
                undefined.append(f"{label} {what}: {_epoch_ranges(np.arange(1, finite[0] + 1))}")
    cfg = results[0].config
    left.axhline(0.0, color="black", linewidth=0.6)
    left.set_ylim(-1.05, 1.05)
    left.set_xlabel("epoch (training episode)")
    left.set_ylabel("cosine with the true dJ/d(K, b)")
    left.set_title(f"{env_label(cfg.env)}: direction against the truth\n{runs_text(cfg)}",
                   fontsize="medium")
    left.grid(alpha=0.3)
    caption = ("line: mean over runs per epoch; band: its 95% CI over seeds (probe mean; "
               "cut at ±1)")
    if undefined:
        import textwrap
        caption += "\n" + textwrap.fill(
            "undefined (zero direction: the estimate is exactly 0, e.g. MVD at V = 0, μ = 0, "
            "where Q+ - Q- = 0): " + "; ".join(undefined), 95)
    caption += left_out_text(truth)
    left.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.16),
                ncol=2 if len(truth) > 1 else 1, title=caption, title_fontsize="x-small",
                frameon=False)
    draw_log_variance(truth, right, "grad_snr_norm",
                      title=f"signal-to-noise ratio of the episode estimates\n{runs_text(cfg)}")
    for ax in (left, right):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if title:
        fig.suptitle(title)
    save(fig, path)


def differs_from_signal(result) -> bool:
    """Whether the unbiased estimates' variance differs from grad_variance (the logged signal):
    an MVD estimator whose signal leaves c out (mvd_constant=False)."""
    from jaxmvd.estimators import MVD_KINDS
    cfg = result.config
    kinds = {cfg.estimator, cfg.switch_estimator} - {None}
    return (getattr(result, "unbiased_grad_variance", None) is not None
            and not cfg.mvd_constant and bool(kinds & set(MVD_KINDS)))


# What each per-epoch array drawn on a log axis is: (the title's words, the y label's quantity).
LOG_LINES = {
    "grad_variance": ("gradient-estimator variance", "variance of dJ/dμ"),
    "sigma_grad_variance": ("variance of the dJ/dσ estimator", "variance of dJ/dσ"),
    "grad_snr": ("signal-to-noise ratio of the gradient estimator", "|mean| / std of dJ/dμ"),
    "unbiased_grad_variance": ("variance of the unbiased dJ/dμ estimates (with c)",
                               "variance of dJ/dμ, with c"),
    "grad_snr_norm": ("signal-to-noise ratio of the episode estimates",
                      "||mean|| / sqrt(tr Cov)"),
}


def draw_log_variance(results: Sequence, ax, attr: str = "grad_variance", *, title=None,
                      labels=None) -> None:
    """The variance per epoch of `attr` ("grad_variance": dJ/dmu, "sigma_grad_variance":
    dJ/dsigma) on a log axis into `ax`; Results without it are skipped. labels: as for
    `plot_grad_variance`. The y range is the lines' bulk (`bulk_log_limits`): the data is all
    drawn, and the legend's title names the epochs that fall outside the range."""
    means, halves, names, drawn = [], [], [], []
    for i, res in enumerate(results):
        kind = res.config.cell_name
        color = _color(kind, i)
        values = getattr(res, attr, None)
        if values is None:
            continue
        label = result_label(res) if labels is None else labels[i]
        mixed = getattr(res.config, "probe", "frozen") == "mixed"
        style = "--" if mixed else _style(res)
        with np.errstate(divide="ignore", invalid="ignore"):
            log_var = np.where(values > 0, np.log10(values), np.nan)
        mean, half = mean_ci_per_epoch(log_var, res.diverged_epoch < 0)
        means.append(mean), halves.append(half), names.append(label)
        drawn.append((res, color, style, label, mean, half))
    cfg = results[0].config
    what, quantity = LOG_LINES[attr]
    ax.set_yscale("log")
    limits = bulk_log_limits(means, halves)
    if limits is not None:
        ax.set_ylim(10.0 ** limits[0], 10.0 ** limits[1])
    for res, color, style, label, mean, half in drawn:
        epochs = np.arange(1, len(mean) + 1)
        _band(ax, epochs, 10 ** (mean - half), 10 ** (mean + half), color, edge_alpha=0.4,
              limits=None if limits is None else (10.0 ** limits[0], 10.0 ** limits[1]))
        ax.plot(epochs, 10 ** mean, color=color, linewidth=1.2, linestyle=style, label=label)
    caption = "line: geometric mean over runs per epoch; band: its 95% CI over seeds"
    caption += left_out_text([r for r, *_ in drawn], [d[3] for d in drawn])
    if limits is not None:
        clipped = clipped_text(names, means, limits)
        if clipped:
            import textwrap
            caption += "\n" + textwrap.fill(
                f"y range from the bulk of each line; outside it: {clipped}", 95)
    ax.set_title(title or f"{env_label(cfg.env)}: {what}\n{runs_text(cfg)}", fontsize="medium")
    ax.set_xlabel("epoch (training episode)")
    ax.set_ylabel(f"{quantity} ({cfg.grad_variance_samples} {'episode ' * (attr == 'grad_snr_norm')}"
                  "estimates)")
    ax.grid(alpha=0.3)
    # below the axes, so that it covers no curve
    ax.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.16),
              ncol=2 if len(names) > 1 else 1, title=caption, title_fontsize="x-small",
              frameon=False)


def _log_axis(name: str, values) -> bool:
    """Step sizes (and any positive axis spanning a factor of 20 or more) on a log axis."""
    nums = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if len(nums) != len(values) or not nums or min(nums) <= 0:
        return False
    return name.endswith("_lr") or max(nums) / min(nums) >= 20


def robust_limits(values, halves):
    """y-limits that hold the typical points and their bands: means beyond 5 interquartile
    ranges of the middle half (a run that blew up to 1e31 without a NaN) are left outside and
    drawn at the edge, and so are bands wider than the kept means' range plus that margin."""
    v, h = np.asarray(values, float), np.asarray(halves, float)
    ok = np.isfinite(v)
    if not ok.any():
        return None
    q1, q3 = np.percentile(v[ok], [25, 75])
    spread = max(q3 - q1, 1e-6 * max(abs(q1), abs(q3), 1.0))
    kept = ok & (v >= q1 - 5 * spread) & (v <= q3 + 5 * spread)
    lo, hi = v[kept].min(), v[kept].max()
    bands = kept & np.isfinite(h) & (h <= (hi - lo) + 5 * spread)
    if bands.any():
        lo, hi = min(lo, (v - h)[bands].min()), max(hi, (v + h)[bands].max())
    pad = max(0.05 * (hi - lo), 1e-6 * max(abs(lo), abs(hi), 1.0))
    return lo - pad, hi + pad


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


__all__ = ["plot_returns", "plot_grad_variance", "plot_sigma_grad_variance", "plot_grad_snr",
           "plot_gradient_truth", "draw_clipped_errorbar", "left_out_text",
           "plot_unbiased_grad_variance", "plot_sensitivity",
           "draw_returns", "draw_sigma", "draw_log_variance", "learns_sigma", "result_label",
           "rolling_mean", "centred_mean", "smoothing_window", "mean_ci_per_epoch",
           "bulk_log_limits", "clipped_text", "save", "color",
           "estimator_label", "env_label", "runs_text", "plural"]
