"""`Result`, what `train` returns, and the divergence test every algorithm applies to its runs."""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from jaxmvd.stats import per_unit, t_ci95

# A run has diverged once its return or any of its parameters is NaN, inf, or larger in magnitude
# than this (MountainCar SF at actor_lr 1e-3 reaches returns near -1e31 while staying finite).
DIVERGENCE_BOUND = 1e12


def within_bound(*arrays):
    """True where every entry of every array is finite and |x| <= DIVERGENCE_BOUND (a NaN fails
    the comparison): the one divergence test of every trainer path."""
    ok = jnp.bool_(True)
    for x in jax.tree.leaves(arrays):
        ok = ok & jnp.all(jnp.abs(x) <= DIVERGENCE_BOUND)
    return ok


# the variance probe's Result fields (None where grad_variance_samples is 0: the probe off)
VARIANCE_FIELDS = ("grad_variance", "grad_variance_per_action", "unbiased_grad_variance",
                   "grad_snr", "sigma_grad_variance")
PROBE_OFF_NOTE = "the variance probe was off (grad_variance_samples=0): no grad_variance"
# the gradient-truth diagnostics' Result fields (None where the env has no exact gradient)
TRUTH_FIELDS = ("grad_cosine", "grad_rel_error", "probe_cosine", "probe_rel_error",
                "grad_snr_norm", "probe_noise_floor", "probe_bias", "grad_snr_unbiased",
                "true_return", "true_return_sigma", "critic_value_error")


@dataclasses.dataclass(frozen=True)
class Result:
    """What `train` returns. Arrays are NumPy, indexed (seed, repeat, epoch).

    returns: the training episode's summed reward. eval_returns: one episode with the mean
    action after each epoch ("Evaluate policy"). grad_variance: the variance (ddof=1) of
    `cfg.grad_variance_samples` actor-gradient estimates dJ/dmu at the epoch's first state, with
    nothing updated (Figures 2 and 4; the estimate is the actor's signal as the update uses it,
    so with mvd_constant=False it is Q+ - Q-, as the authors' code logs; with probe "mixed" the
    env is stepped from the previous episode's last state, as the authors' code does); after a
    switch, that of the estimator in use; None where grad_variance_samples is 0 (the probe off),
    as are every array of the probe's draws (`VARIANCE_FIELDS`). sigma: the policy's std at the start of each epoch (the schedule's
    value, or the learned sigma). sigma_grad_variance: with sigma_schedule="learn", the variance
    of as many estimates of dJ/dsigma (`gaussian_std_grad`, the unbiased d/dsigma, not the
    log-sigma step) at the same state and Q-hat as grad_variance; None when sigma is not
    learned. grad_snr: the probe's signal-to-noise ratio |mean| / std (ddof=1) of the same
    estimates as grad_variance (`jaxmvd.diagnostics.snr`; a constant factor such as c leaves it
    unchanged). unbiased_grad_variance: the variance of those estimates as unbiased estimates of
    dJ/dmu, i.e. with c = 1/(sqrt(2 pi) sigma) applied even where the update's MVD signal leaves
    it out (mvd_constant=False: grad_variance is then this over c^2); equal to grad_variance
    otherwise. With D > 1 actions (the general path) grad_variance and sigma_grad_variance are
    summed over the action coordinates, grad_variance_per_action (seed, repeat, epoch, D) holds
    each coordinate's, and sigma is (seed, repeat, epoch, D); grad_variance_per_action is None
    on the fast path (where grad_snr is the norm ratio `diagnostics.snr_norm` over the D
    coordinates and unbiased_grad_variance their sum).
    Gradient truth (the general path's "linear" policy on an env with `exact_gradient`, e.g. the
    LQRs; None elsewhere; `jaxmvd.algorithms.general_ac`): per epoch, grad_cosine and grad_rel_error of the
    training episode's summed actor ascent direction against the true (dJ/dK, dJ/db) at the
    epoch's starting parameters and sigma; probe_cosine and probe_rel_error of the mean of
    `cfg.truth_samples` (None: 100) whole-episode estimates with nothing updated (under
    q_source "rollout" and "oracle" sum_t gamma^t of the steps' directions, an unbiased estimate
    of g* where Q is; under "critic" their plain sum); probe_bias = ||mean - g*|| / ||g*|| and
    probe_noise_floor = sqrt(tr Cov / N) / ||g*||, the relative error an unbiased estimator with
    the draws' covariance would show (a bias within about 3 noise floors is no bias shown);
    grad_snr_norm = ||mean|| / sqrt(tr Cov) over the N draws, which reads about 1/sqrt(N) for a
    zero-mean estimator (the noise floor, not a signal); grad_snr_unbiased =
    sqrt(max(0, ||mean||^2 - tr Cov / N) / tr Cov), a per-draw SNR that reads about 0 there
    (`jaxmvd.diagnostics`); true_return the exact J (`env.exact_return`) of the epoch's starting
    policy at sigma = 0, true_return_sigma at the epoch's sigma; critic_value_error (q_source
    "critic" on an env with `exact_value`, else None) the relative RMS error
    sqrt(sum (V - V^pi)^2 / sum (V^pi)^2) of the critic's V(s_t) against the exact V^pi_t(s_t)
    over the probe's states. With algorithm "a2c" only grad_cosine, the cosine of the epoch's
    first update direction, and true_return / true_return_sigma are given
    (`jaxmvd.algorithms.a2c`).
    env_steps: algorithm "a2c": the env steps of training up to the end of each epoch, branch
    steps included (seed, repeat, epoch; float64, exact); None for "ac".
    episode_length, eval_length: algorithm "ac": the steps of each epoch's training episode and
    of its evaluation episode, to the termination or the time limit (seed, repeat, epoch; int32;
    MountainCar's steps to the goal); None for "a2c", whose envs run across epochs.
    diverged_epoch: (seed, repeat) -> first epoch with a NaN, an inf or a value beyond
    DIVERGENCE_BOUND (|x| > 1e12) in the weights (and log sigma) or the return, -1 if none. actor_weights, critic_weights: final theta and eta, (seed, repeat, F).
    timings: compile_seconds, run_seconds (wall), cpu_seconds (process CPU while running).
    """

    config: "Config"  # noqa: F821  (jaxmvd.config.Config; not imported: config imports this)
    returns: np.ndarray
    eval_returns: np.ndarray
    grad_variance: Optional[np.ndarray]
    actor_weights: np.ndarray
    critic_weights: np.ndarray
    diverged_epoch: np.ndarray
    timings: dict
    env_info: dict
    sigma: Optional[np.ndarray] = None
    sigma_grad_variance: Optional[np.ndarray] = None
    grad_variance_per_action: Optional[np.ndarray] = None
    grad_snr: Optional[np.ndarray] = None
    unbiased_grad_variance: Optional[np.ndarray] = None
    grad_cosine: Optional[np.ndarray] = None
    grad_rel_error: Optional[np.ndarray] = None
    probe_cosine: Optional[np.ndarray] = None
    probe_rel_error: Optional[np.ndarray] = None
    grad_snr_norm: Optional[np.ndarray] = None
    probe_noise_floor: Optional[np.ndarray] = None
    probe_bias: Optional[np.ndarray] = None
    grad_snr_unbiased: Optional[np.ndarray] = None
    true_return: Optional[np.ndarray] = None
    true_return_sigma: Optional[np.ndarray] = None
    critic_value_error: Optional[np.ndarray] = None
    env_steps: Optional[np.ndarray] = None
    episode_length: Optional[np.ndarray] = None
    eval_length: Optional[np.ndarray] = None

    @classmethod
    def array_fields(cls) -> tuple:
        """The names of the per-run NumPy array fields, in declaration order (everything but
        config, timings and env_info)."""
        return tuple(f.name for f in dataclasses.fields(cls)
                     if f.name not in ("config", "timings", "env_info"))

    @property
    def diverged(self) -> bool:
        return bool(np.any(self.diverged_epoch >= 0))

    def diverged_runs(self) -> list[dict]:
        seeds, repeats = np.nonzero(self.diverged_epoch >= 0)
        return [dict(seed=int(s), repeat=int(r), epoch=int(self.diverged_epoch[s, r]))
                for s, r in zip(seeds, repeats)]

    def summary(self, last: int = 100) -> dict:
        """Table 2's figure: the mean return of the last `last` epochs, +- 95% CI over seeds,
        and the medians of the probes over the epochs of the runs kept. A median that is NaN
        because every value is (no run kept, or a ratio 0/0 at every epoch: e.g. MVD's probe
        draws are all 0 at zero weights, so its SNR and cosines are NaN) is NaN without a
        warning, and `notes` (present only then) says why."""
        ok = self.diverged_epoch < 0
        notes = []

        def median(name):
            """The median of `name` over the kept runs' epochs; NaN, noted, where none is finite."""
            values = getattr(self, name)[ok]
            if not ok.any():
                notes.append(f"{name}_median is NaN: every run diverged")
            elif np.isnan(values).all():
                why = (" (a ratio 0/0: the estimates were all 0, e.g. MVD's at zero weights)"
                       if name in ("grad_snr",) + TRUTH_FIELDS else "")
                notes.append(f"{name}_median is NaN: {name} is NaN at every epoch of the runs "
                             f"kept{why}")
            else:
                return float(np.nanmedian(values))
            return math.nan
        window = self.returns[..., -min(last, self.returns.shape[-1]):].mean(axis=-1)
        units = per_unit(window[..., None], ok)[..., 0]
        mean, half = t_ci95(units)
        epochs = self.config.epochs
        runs = self.config.num_runs
        cfg = self.config
        out = dict(
            env=cfg.env, estimator=cfg.cell_name, switch_estimator=cfg.switch_estimator,
            switch_epoch=cfg.switch_epoch, sigma_schedule=cfg.sigma_schedule,
            reward_mean=float(mean), reward_ci95=float(half), last_epochs=int(min(last, epochs)),
            ci_units="seeds" if self.config.num_seeds > 1 else "repeats",
            num_runs=runs, diverged_runs=self.diverged_runs(),
            divergence_bound=DIVERGENCE_BOUND,
            compile_seconds=self.timings["compile_seconds"],
            wall_seconds=self.timings["run_seconds"],
            cpu_seconds=self.timings["cpu_seconds"],
            cpu_seconds_per_epoch=self.timings["cpu_seconds"] / epochs,
            cpu_seconds_per_run_epoch=self.timings["cpu_seconds"] / (epochs * runs),
        )
        if self.grad_variance is not None:
            out["grad_variance_median"] = median("grad_variance")
        else:
            out["variance_probe"] = "off"
            notes.append(PROBE_OFF_NOTE)
        for name in ("grad_snr", "unbiased_grad_variance") + TRUTH_FIELDS:
            if getattr(self, name) is not None:
                out[f"{name}_median"] = median(name)
        if self.env_steps is not None:  # a2c: the training's env steps, branches included
            out.update(algorithm=cfg.algorithm, env_steps=int(self.env_steps[0, 0, -1]))
        probe_off_learned = (self.grad_variance is None and cfg.sigma_schedule == "learn"
                             and self.sigma is not None)
        if self.sigma_grad_variance is not None or probe_off_learned:  # sigma learned
            last_sigma = self.sigma[:, :, -1]   # (seed, repeat), or (..., D): their mean
            last_sigma = last_sigma.mean(axis=-1) if last_sigma.ndim == 3 else last_sigma
            final = per_unit(last_sigma[..., None], ok)[..., 0]
            out["sigma_last_epoch_mean"], out["sigma_last_epoch_ci95"] = map(float, t_ci95(final))
            if self.sigma_grad_variance is not None:
                out["sigma_grad_variance_median"] = median("sigma_grad_variance")
        if notes:
            out["notes"] = "; ".join(notes)
        return out


def array_fields() -> tuple:
    """`Result.array_fields()`."""
    return Result.array_fields()


__all__ = ["Result", "VARIANCE_FIELDS", "PROBE_OFF_NOTE", "TRUTH_FIELDS", "DIVERGENCE_BOUND", "within_bound", "array_fields"]
