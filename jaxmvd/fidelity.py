"""How close each preset comes to the paper's Table 2, Figures 2 and 4: the paper's reported
figures, the presets compared with them, and summaries pooled over several root keys.

A preset's figure is pooled over root keys (each key trains num_seeds x num_repeats runs; the
seeds of all keys are the CI's units), so that the key-to-key noise of the chaotic Pendulum
(several points of return) is not mistaken for a difference between presets.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable, Sequence

import numpy as np

from jaxmvd.config import Config
from jaxmvd.estimators import SF_KINDS
from jaxmvd.stats import per_unit, t_ci95

# The paper's Table 2: reward mean, its 95% CI, CPU seconds for 500 epochs of one run.
PAPER_TABLE2 = {
    ("pendulum", "sf"): (-194, 16, 76), ("pendulum", "mvd"): (-167, 11, 200),
    ("mountaincar", "sf"): (88, 1, 25), ("mountaincar", "mvd"): (92, 0, 75),
}
# The paper's Section 6 on Figures 2 and 4: each estimator's variance at the end of the run,
# and in words.
PAPER_VARIANCE = {
    ("pendulum", "sf"): (1e5, "around 1e5"),
    ("pendulum", "mvd"): (1e-1, "around 1, decreasing to 1e-1 after 500 epochs"),
    ("mountaincar", "sf"): (1e5, "around 1e5"),
    ("mountaincar", "mvd"): (1e-2, "around 1e-2"),
}
# The paper reports whole numbers: a mean is "inside" if within the interval widened by the
# rounding of both its ends (so 92 ± 0 means [91.5, 92.5]).
PAPER_ROUNDING = 0.5
# Epoch ranges of the variance summary, as fractions of the run: with 500 epochs, 0-100,
# 200-300 and 400-500.
VARIANCE_RANGES = ((0.0, 0.2), (0.4, 0.6), (0.8, 1.0))
ROOT_KEYS = (0, 1, 2)


@dataclasses.dataclass(frozen=True)
class Preset:
    """A named way to build a cell's Config: make(env, estimator, **overrides)."""

    name: str
    label: str
    make: Callable[..., Config]
    mvd_only: bool = False  # differs from another preset only for the MVD family


def _text(env, estimator, **overrides):
    return Config(env=env, estimator=estimator, **overrides)


def _c(factory, on):
    return lambda env, estimator, **kw: factory(env, estimator, **{**kw, "mvd_constant": on})


PRESETS = (
    Preset("text", "`Config()`: the paper's text", _text),
    Preset("paper", "`Config.paper`", Config.paper),
    Preset("paper+c", "`Config.paper`, with c", _c(Config.paper, True), mvd_only=True),
    Preset("paper-c", "`Config.paper`, without c", _c(Config.paper, False), mvd_only=True),
    Preset("authors", "`Config.authors_code` (without c)", Config.authors_code),
    Preset("authors+c", "`Config.authors_code`, with c", _c(Config.authors_code, True),
           mvd_only=True),
)


def training_equivalent(cfg: Config) -> Config:
    """The Config that trains exactly like cfg: the probe changes only the logged variance, and
    c only scales MVD's update, so for SF mvd_constant does not matter either."""
    cfg = cfg.replace(probe="frozen")
    if cfg.estimator in SF_KINDS:
        cfg = cfg.replace(mvd_constant=Config().mvd_constant)
    return cfg


def preset_configs(env: str, estimator: str, **overrides) -> dict:
    """{preset name: Config} for one cell."""
    return {p.name: p.make(env, estimator, **overrides) for p in PRESETS}


def pooled_reward(results: Sequence, last: int = 100) -> dict:
    """Table 2's figure over several Results of one config (different root keys): the mean of
    the last `last` epochs, each seed's repeats averaged, Student-t 95% CI over all the seeds
    (unit_values: the per-seed values, key by key, for paired comparisons between presets)."""
    units, diverged, runs = [], 0, 0
    for r in results:
        ok = r.diverged_epoch < 0
        window = r.returns[..., -min(last, r.returns.shape[-1]):].mean(axis=-1)
        units.append(np.ravel(per_unit(window[..., None], ok)[..., 0]))
        diverged += int((~ok).sum())
        runs += ok.size
    units = np.concatenate(units)
    mean, half = t_ci95(units)
    return dict(reward_mean=float(mean), reward_ci95=float(half),
                units=int(np.isfinite(units).sum()), runs=runs, diverged_runs=diverged,
                keys=len(results), unit_values=units.tolist())


def variance_by_range(results: Sequence, ranges=VARIANCE_RANGES) -> list:
    """The median, over every run and epoch in each range, of the probe's variance."""
    out = []
    for lo, hi in ranges:
        values = []
        for r in results:
            e = r.grad_variance.shape[-1]
            a, b = int(round(lo * e)), max(int(round(hi * e)), int(round(lo * e)) + 1)
            ok = (r.diverged_epoch < 0)[..., None]
            values.append(np.where(ok, r.grad_variance[..., a:b], np.nan).ravel())
        v = np.concatenate(values)
        v = v[np.isfinite(v)]
        out.append(float(np.median(v)) if v.size else math.nan)
    return out


def range_labels(epochs: int, ranges=VARIANCE_RANGES) -> list:
    return [f"{int(round(lo * epochs))}-{int(round(hi * epochs))}" for lo, hi in ranges]


def inside(mean: float, paper_mean: float, paper_ci: float) -> bool:
    """Whether our mean lies inside the paper's interval (widened by its rounding)."""
    return bool(abs(mean - paper_mean) <= paper_ci + PAPER_ROUNDING)


__all__ = ["PAPER_TABLE2", "PAPER_VARIANCE", "PRESETS", "Preset", "ROOT_KEYS", "inside",
           "pooled_reward", "preset_configs", "range_labels", "training_equivalent",
           "variance_by_range"]
