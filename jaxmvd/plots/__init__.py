"""The paper's figures: training return per epoch (Figures 1 and 3) and the gradient-estimator
variance per epoch on a log axis (Figures 2 and 4), one line per estimator, overlaid; where sigma
is learned, the learned sigma per epoch beside the returns and the variance of the std's gradient.

Bands are Student-t 95% intervals across the independent units of `jaxmvd.stats.per_unit`
(each seed's repeats averaged, interval over seeds), computed per epoch; diverged runs are left
out. The variance is averaged in log space (a geometric mean), so its band stays positive.

One module per job, every name importable from here: `common` (sizes, colours, line styles,
limits, bands and intervals cut at the axis, smoothing, `save`), `curves` (returns and sigma),
`variance` (the log-axis quantities: variance, SNR, gradient truth), `sensitivity` (a sweep's
reward against its swept values).
"""
from __future__ import annotations

from jaxmvd.labels import (ENV_LABELS, ESTIMATOR_LABELS, env_label, estimator_label, plural,
                           runs_text)
from jaxmvd.plots.common import (DPI, ESTIMATOR_COLORS, FIGSIZE, ROLLING_WINDOW, SWITCH_COLORS,
                                 band, centred_mean, color, draw_clipped_errorbar,
                                 learns_sigma, left_out_text, line_style, mark_off_axis,
                                 mean_ci_per_epoch, mean_limits, plt, result_label,
                                 robust_limits, rolling_mean, save, smoothing_window)
from jaxmvd.plots.curves import draw_returns, draw_sigma, has_env_steps, plot_returns
from jaxmvd.plots.sensitivity import plot_sensitivity
from jaxmvd.plots.variance import (BULK_PAD, BULK_PERCENTILES, LOG_LINES, bulk_log_limits,
                                   clipped_text, differs_from_signal, draw_log_variance,
                                   has_truth, plot_grad_snr, plot_grad_variance,
                                   plot_gradient_truth, plot_sigma_grad_variance,
                                   plot_unbiased_grad_variance)

__all__ = ["plot_returns", "plot_grad_variance", "plot_sigma_grad_variance", "plot_grad_snr",
           "plot_gradient_truth", "draw_clipped_errorbar", "left_out_text",
           "plot_unbiased_grad_variance", "plot_sensitivity",
           "draw_returns", "draw_sigma", "draw_log_variance", "learns_sigma", "result_label",
           "rolling_mean", "centred_mean", "smoothing_window", "mean_ci_per_epoch",
           "bulk_log_limits", "clipped_text", "save", "color",
           "estimator_label", "env_label", "runs_text", "plural",
           # beside the above, as before the split (plots.py): what other modules and the
           # tests take from here
           "plt", "FIGSIZE", "DPI", "ROLLING_WINDOW", "ESTIMATOR_COLORS", "SWITCH_COLORS",
           "ENV_LABELS", "ESTIMATOR_LABELS", "robust_limits", "has_env_steps", "has_truth",
           "differs_from_signal", "BULK_PERCENTILES", "BULK_PAD", "LOG_LINES",
           "band", "line_style", "mean_limits", "mark_off_axis"]
