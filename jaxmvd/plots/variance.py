"""The per-epoch quantities drawn on a log axis: the gradient-estimator variance (Figures 2 and
4), that of the std's gradient, the probe's signal-to-noise ratio, and the gradient truth (cosine
with the exact gradient, and the episode estimates' SNR)."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from jaxmvd.labels import env_label, runs_text
from jaxmvd.plots.common import (FIGSIZE, band, color, left_out_text, line_style,
                                 mean_ci_per_epoch, plt, probe_off, result_label, save)

_color = color  # the drawing functions below call their line colour `color`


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
    dJ/dsigma) on a log axis into `ax`; Results without it are skipped (those whose variance
    probe was off, grad_variance_samples=0, named in the caption; the axes say so where none is
    left). labels: as for `plot_grad_variance`. The y range is the lines' bulk
    (`bulk_log_limits`): the data is all drawn, and the legend's title names the epochs that
    fall outside the range."""
    means, halves, names, drawn = [], [], [], []
    for i, res in enumerate(results):
        kind = res.config.cell_name
        color = _color(kind, i)
        values = getattr(res, attr, None)
        if values is None:
            continue
        label = result_label(res) if labels is None else labels[i]
        mixed = getattr(res.config, "probe", "frozen") == "mixed"
        style = "--" if mixed else line_style(res)
        with np.errstate(divide="ignore", invalid="ignore"):
            log_var = np.where(values > 0, np.log10(values), np.nan)
        mean, half = mean_ci_per_epoch(log_var, res.diverged_epoch < 0)
        means.append(mean), halves.append(half), names.append(label)
        drawn.append((res, color, style, label, mean, half))
    cfg = (drawn[0][0] if drawn else results[0]).config
    what, quantity = LOG_LINES[attr]
    off = [result_label(r) if labels is None else labels[i] for i, r in enumerate(results)
           if probe_off(r) and attr != "grad_snr_norm"]
    ax.set_yscale("log")
    limits = bulk_log_limits(means, halves)
    if limits is not None:
        ax.set_ylim(10.0 ** limits[0], 10.0 ** limits[1])
    for res, color, style, label, mean, half in drawn:
        epochs = np.arange(1, len(mean) + 1)
        band(ax, epochs, 10 ** (mean - half), 10 ** (mean + half), color, edge_alpha=0.4,
              limits=None if limits is None else (10.0 ** limits[0], 10.0 ** limits[1]))
        ax.plot(epochs, 10 ** mean, color=color, linewidth=1.2, linestyle=style, label=label)
    caption = "line: geometric mean over runs per epoch; band: its 95% CI over seeds"
    caption += left_out_text([r for r, *_ in drawn], [d[3] for d in drawn])
    if off:
        caption += f"\nvariance probe off (grad_variance_samples=0), not drawn: {', '.join(off)}"
    if not drawn and off:
        ax.text(0.5, 0.5, "the variance probe was off (grad_variance_samples=0)",
                transform=ax.transAxes, ha="center", va="center")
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
    if attr == "grad_snr" and drawn:   # what a zero-mean estimator reads: not a signal
        sigma = drawn[0][0].sigma     # (seed, repeat, epoch[, D]): D action coordinates
        dim = 1 if sigma is None or np.ndim(sigma) == 3 else int(np.shape(sigma)[-1])
        floor = zero_mean_snr(cfg.grad_variance_samples, dim)
        ax.axhline(floor, color="0.35", linestyle=":", linewidth=1.0,
                   label=f"a zero-mean estimator's level, {floor:.2f} (Gaussian draws, "
                         f"N = {cfg.grad_variance_samples})")
    if drawn:  # below the axes, so that it covers no curve
        ax.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.16),
                  ncol=2 if len(names) > 1 else 1, title=caption, title_fontsize="x-small",
                  frameon=False)
    else:      # no line to name: the caption alone, where the legend would be
        ax.text(0.5, -0.16, caption, transform=ax.transAxes, ha="center", va="top",
                fontsize="x-small")


def zero_mean_snr(n: int, dim: int = 1, repeats: int = 20000) -> float:
    """The geometric mean over runs (as the SNR lines are drawn) of ||mean|| / sqrt(tr Cov)
    from n draws of a zero-mean estimator (isotropic Gaussian draws in dim coordinates; for one
    coordinate |mean| / std): the level an SNR line reads with no signal at all, about
    0.53 sqrt(dim) / sqrt(n) for large n, not 0. Monte Carlo, a fixed seed."""
    x = np.random.default_rng(0).standard_normal((repeats, n, dim))
    ratio = np.linalg.norm(x.mean(axis=1), axis=-1) / np.sqrt(x.var(axis=1, ddof=1).sum(-1))
    return float(np.exp(np.mean(np.log(ratio))))


__all__ = ["plot_grad_variance", "plot_sigma_grad_variance", "zero_mean_snr", "BULK_PERCENTILES", "BULK_PAD",
           "bulk_log_limits", "clipped_text", "plot_grad_snr", "plot_unbiased_grad_variance",
           "has_truth", "plot_gradient_truth", "differs_from_signal", "LOG_LINES",
           "draw_log_variance"]
