"""Summaries with honest 95% confidence intervals.

A run is one (seed, repeat). The paper's intervals are "for 10 runs": each seed's repeats are
averaged first, and the interval is Student-t over the seeds (over the repeats when there is only
one seed). Diverged runs (any NaN or inf) are left out and counted, never averaged in.
"""
from __future__ import annotations

import numpy as np


def t_ci95(samples: np.ndarray, axis: int = 0):
    """(mean, half-width of the 95% Student-t interval) along `axis`; NaN entries are ignored.

    The half-width is NaN where fewer than two finite samples remain.
    """
    from scipy import stats as _scipy_stats  # here, not at import: `import jaxmvd` faster

    x = np.asarray(samples, np.float64)
    n = np.sum(np.isfinite(x), axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"), _quiet():
        mean = np.nanmean(np.where(np.isfinite(x), x, np.nan), axis=axis) if x.size else np.nan
        sd = np.nanstd(np.where(np.isfinite(x), x, np.nan), axis=axis, ddof=1)
        t = _scipy_stats.t.ppf(0.975, np.maximum(n - 1, 1))
        half = np.where(n >= 2, t * sd / np.sqrt(np.maximum(n, 1)), np.nan)
    return mean, half


def per_unit(values: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Collapse (seeds, repeats, ...) to the CI's independent units, excluding runs with ok False.

    Seeds are the units (their finite repeats averaged) unless there is a single seed, in which
    case the repeats are.
    """
    v = np.where(ok.reshape(ok.shape + (1,) * (values.ndim - 2)), values, np.nan)
    if v.shape[0] == 1:
        return v[0]
    with np.errstate(invalid="ignore"), _quiet():
        return np.nanmean(v, axis=1)


def final_units(result, last: int = 100) -> np.ndarray:
    """The CI units of `Result.summary()`: per seed, the mean over healthy repeats of the last
    `last` epochs' returns (the finite ones)."""
    window = result.returns[..., -min(last, result.returns.shape[-1]):].mean(axis=-1)
    units = per_unit(window[..., None], result.diverged_epoch < 0)[..., 0]
    return units[np.isfinite(units)]


def welch(a: np.ndarray, b: np.ndarray) -> dict:
    """mean(a) - mean(b) and Welch's two-sided t-test p-value (NaN with fewer than 2 each)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    diff = float(a.mean() - b.mean()) if a.size and b.size else float("nan")
    p = float("nan")
    if min(a.size, b.size) >= 2:
        from scipy import stats as _scipy_stats
        p = float(_scipy_stats.ttest_ind(a, b, equal_var=False).pvalue)
    return dict(diff=diff, p=p)


class _quiet:
    def __enter__(self):
        import warnings
        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)
