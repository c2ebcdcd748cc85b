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
    from scipy import stats as _scipy_stats  # here, not at import: `import jaxmvd` 0.2 s faster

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


class _quiet:
    def __enter__(self):
        import warnings
        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)
