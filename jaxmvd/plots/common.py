"""What every figure shares: the size and resolution, the estimators' colours and line styles,
the per-epoch means and 95% intervals (`mean_ci_per_epoch`), the y-limits (`mean_limits`,
`robust_limits`), the bands and intervals cut at the axis with a marker (`band`,
`draw_clipped_errorbar`), the smoothing, the note on diverged runs, and `save`.

matplotlib is set to the Agg backend here (files only; never a window).
"""
from __future__ import annotations

import os
import warnings
from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # files only; never a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxmvd.labels import estimator_label  # noqa: E402
from jaxmvd.stats import per_unit, t_ci95  # noqa: E402

FIGSIZE = (6.4, 4.0)
DPI = 140
ROLLING_WINDOW = 100
ESTIMATOR_COLORS = {"sf": "tab:blue", "mvd": "tab:orange", "sf-nobaseline": "tab:purple",
                    "mvd-uncoupled": "tab:red", "pathwise": "tab:green"}
SWITCH_COLORS = ("tab:cyan", "tab:olive", "tab:brown", "tab:pink", "tab:gray")


def learns_sigma(result) -> bool:
    if getattr(result, "sigma_grad_variance", None) is not None:
        return True
    return probe_off(result) and getattr(result.config, "sigma_schedule", None) == "learn"


def probe_off(result) -> bool:
    """Whether the Result's variance probe was off (grad_variance_samples=0: its arrays None)."""
    return getattr(result, "grad_variance", 0) is None


def result_label(result) -> str:
    """The legend's name of a Result: its estimator (or switch), ", learned σ" where it is."""
    return estimator_label(result.config.cell_name) + (", learned σ" * learns_sigma(result))


def line_style(result) -> str:
    return "--" if learns_sigma(result) else "-"


def mean_ci_per_epoch(values: np.ndarray, ok: np.ndarray):
    """(mean, 95% half-width) per epoch of (seeds, repeats, epochs) values, over the CI units;
    NaN where an epoch has no finite value (half-width: fewer than two)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return t_ci95(per_unit(values, ok), axis=0)


def mean_limits(means, halves, log=False):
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


def band(ax, epochs, lo, hi, color, alpha=0.15, edge_alpha=0.75, limits=None):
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
                mark_off_axis(ax, np.asarray(epochs)[i], limits[1] if above else limits[0],
                               above, color, f"{ends[i]:.3g}")
        lo, hi = np.clip(lo, *limits), np.clip(hi, *limits)
    ax.fill_between(epochs, lo, hi, facecolor=to_rgba(color, alpha),
                    edgecolor=to_rgba(color, edge_alpha), linewidth=0.6)


def mark_off_axis(ax, x, edge, above: bool, color, text, size=7, vertical=False) -> None:
    """A triangle at the y range's edge `edge` (data coordinates), pointing out of the axes,
    with `text` beside it: what lies beyond the axis there. `vertical`: the text runs down
    (up) from the edge, so that marks at neighbouring x (a bar chart's bars) do not overlap."""
    ax.plot([x], [edge], marker="^" if above else "v", markersize=size, color=color,
            linestyle="none", clip_on=False, zorder=4)
    if vertical:
        ax.annotate(text, (x, edge), xytext=(2, -6 if above else 6), textcoords="offset points",
                    ha="left", va="top" if above else "bottom", rotation=90,
                    fontsize="x-small", color=color, annotation_clip=False)
        return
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
            mark_off_axis(ax, xi, hi if yi > hi else lo, yi > hi, color, f"{yi:.3g}",
                          size=9, vertical=True)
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
                mark_off_axis(ax, xi, hi if above else lo, above, color, f"±{hi_:.3g}",
                              vertical=True)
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


__all__ = ["plt", "FIGSIZE", "DPI", "ROLLING_WINDOW", "ESTIMATOR_COLORS", "SWITCH_COLORS",
           "learns_sigma", "probe_off", "result_label", "line_style", "mean_ci_per_epoch", "mean_limits",
           "robust_limits", "rolling_mean", "color", "save", "smoothing_window", "centred_mean",
           "band", "mark_off_axis", "draw_clipped_errorbar", "left_out_text"]
