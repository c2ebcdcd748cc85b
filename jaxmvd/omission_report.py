"""What `python -m jaxmvd.omission` studies: the tasks, ablations, value sources and rules of
the study (TASKS, ABLATIONS, Q_SOURCES, the pilot, MIN_EPOCHS, EFFECT_OF_INTEREST, ...), the
numbers from the trained cells (`tabulate`: final returns, Welch's tests Holm-adjusted, minimal
detectable effects, `inconclusive`, rollout against critic) and the figures (`plot_ablations`,
`plot_cosines`, `plot_curves`). The text of OMISSION.md is `jaxmvd.omission_text`'s;
`jaxmvd.omission` is the command (flags, cells, main); its module docstring describes the study.
Cells and rows are keyed (task, estimator, ablation, q_source); `by_source` gives one value
source's rows keyed (task, estimator, ablation).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from jaxmvd.labels import env_label
from jaxmvd.stats import final_units as stats_final_units
from jaxmvd.stats import per_unit, t_ci95, welch

if TYPE_CHECKING:
    from jaxmvd.config import Config

# task -> (env name, Config.a2c overrides, env steps per run of training, branches included)
# (the paper's RBF features where the observation is bounded: on MountainCar they solve the task
# where the MLP stays at the do-nothing return; 9 per dimension on Pendulum's 3-D observation)
RBF = dict(policy="rbf", critic="rbf", critic_lr=1e-2)
TASKS = {
    "pendulum": ("pendulum", dict(RBF, rbf_per_dim=9, rbf_width=0.15), 800_000),
    "mountaincar": ("mountaincar", dict(RBF), 800_000),
    "reacher": ("gymnax:Reacher-misc", dict(), 250_000),
    "lqr": ("lqr-4x2", dict(policy="linear"), 100_000),
}
# task -> its title: the env's label (`jaxmvd.labels`), and for lqr what it is there for
TITLES = {task: env_label(name) for task, (name, _, _) in TASKS.items()}
TITLES["lqr"] += " (exact gradient)"
ESTIMATORS = ("sf", "mvd")
# ablation -> {estimator: the changes to the full baseline, or None where it does not apply}
ABLATIONS = {
    "full": {"sf": {}, "mvd": {}},
    "no baseline": {"sf": dict(estimator="sf-nobaseline"), "mvd": None},
    "no GAE": {"sf": dict(gae_lambda=1.0), "mvd": dict(gae_lambda=1.0)},
    "no normalisation": {"sf": dict(normalize_advantage=False),
                         "mvd": dict(normalize_advantage=False)},
    "no coupling": {"sf": None, "mvd": dict(estimator="mvd-uncoupled")},
    "one env": {"sf": dict(num_envs=1), "mvd": dict(num_envs=1)},
    "no annealing": {"sf": dict(sigma_final=0.5), "mvd": dict(sigma_final=0.5)},
}
NOT_APPLICABLE = {("no baseline", "mvd"): "MVD's Q+ - Q- has no baseline to remove",
                  ("no coupling", "sf"): "SF has no branches to couple"}
# what each ablation removes, as the answers name it
TECHNIQUE = {"no baseline": "the baseline", "no GAE": "GAE(0.95)",
             "no normalisation": "advantage normalisation", "no coupling": "the coupling",
             "one env": "16 parallel envs", "no annealing": "sigma's annealing"}
# Where the actor's Q comes from (`Config.q_source`): "critic", the learned critic (SF's GAE
# advantage, MVD's branches r + gamma V(s') after one step); "rollout", SF's return to the
# rollout's end (GAE(1), the critic's bootstrap there only) and MVD's branches continued under the
# policy for ROLLOUT_HORIZON steps (the + and - branch of a coordinate with common random numbers),
# then the critic's bootstrap. ROLLOUT_HORIZON = 5: docs/truth's best per env step among the
# rollouts that go beyond the critic's one step (text: `jaxmvd.omission_text.HORIZON_TEXT`).
Q_SOURCES = ("critic", "rollout")
ROLLOUT_HORIZON = 5
PILOT_LRS = (3e-4, 1e-3, 3e-3, 1e-2)
PILOT_SEEDS = 3
PILOT_KEY = 1000
LAST_FRACTION = 0.2
ALPHA = 0.05
# When a comparison supports no conclusion ("inconclusive", never "can do without"): either cell
# has fewer than MIN_EPOCHS epochs (its final return is the mean of a handful of the first
# epochs), or the test finds no difference and the minimal detectable effect (`mde`: two-sided
# ALPHA, POWER, the pooled SD over the seeds) exceeds the effect of interest, EFFECT_OF_INTEREST
# times the full baseline's |final return|.
MIN_EPOCHS = 10
POWER = 0.8
EFFECT_OF_INTEREST = 0.25
# A run with a smaller budget or fewer seeds is a smoke test of the command, not the study.
SMOKE_SEEDS = 5




def value_source(q: str, estimator: str) -> dict:
    """The Config changes that make `estimator` (one of ESTIMATORS) take its Q from `q`."""
    if q not in Q_SOURCES:
        raise ValueError(f"q_source {q!r} is not the study's; allowed: {', '.join(Q_SOURCES)}")
    if q == "critic":
        return {}
    return dict(q_source="rollout", branch_horizon=ROLLOUT_HORIZON if estimator == "mvd" else None)


def by_source(rows: dict, q: str) -> dict:
    """The rows (or cells) of value source q, keyed (task, estimator, ablation)."""
    return {key[:3]: row for key, row in rows.items() if key[3] == q}


# ----------------------------------------------------------------------------------------------
# Numbers: final returns, tests, effects
# ----------------------------------------------------------------------------------------------
def last_epochs(cfg: Config) -> int:
    return max(1, int(round(LAST_FRACTION * cfg.epochs)))


def final_units(result) -> np.ndarray:
    return stats_final_units(result, last_epochs(result.config))


def holm(pvalues: list) -> list:
    """Holm's step-down adjustment of a family of p-values (NaN stays NaN)."""
    p = np.asarray(pvalues, np.float64)
    ok = np.flatnonzero(np.isfinite(p))
    out = np.full(p.shape, np.nan)
    order = ok[np.argsort(p[ok])]
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(order) - rank) * p[i]))
        out[i] = running
    return out.tolist()


def mde(a, b, alpha: float = ALPHA, power: float = POWER) -> float:
    """The minimal detectable effect of a two-sample t-test of a against b: the difference in
    means detected with probability `power` at two-sided level `alpha`, (t_{1-alpha/2} +
    t_{power}) * s_pooled * sqrt(1/n_a + 1/n_b), df = n_a + n_b - 2; NaN below 2 per side."""
    from scipy import stats
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size < 2 or b.size < 2:
        return math.nan
    df = a.size + b.size - 2
    pooled = math.sqrt(((a.size - 1) * a.var(ddof=1) + (b.size - 1) * b.var(ddof=1)) / df)
    return float((stats.t.ppf(1 - alpha / 2, df) + stats.t.ppf(power, df)) * pooled
                 * math.sqrt(1 / a.size + 1 / b.size))


def inconclusive(row: dict, full: dict) -> str:
    """Why the comparison of `row` with its `full` baseline supports no conclusion (the rule
    above MIN_EPOCHS), '' where it does."""
    short = min(row["epochs"], full["epochs"])
    if short < MIN_EPOCHS:
        return f"too short: {short} epochs < {MIN_EPOCHS}"
    p = row.get("p_holm", math.nan)
    if math.isfinite(p) and p < ALPHA:
        return ""
    interest = EFFECT_OF_INTEREST * abs(full["final_mean"])
    if not math.isfinite(row.get("mde", math.nan)):
        return "too few seeds to tell"
    if row["mde"] > interest:
        return (f"too noisy: detectable effect {row['mde']:.3g} > "
                f"{int(EFFECT_OF_INTEREST * 100)}% of |full| = {interest:.3g}")
    return ""


def verdict(diff: float, p_adj: float, raw: float, why: str = "") -> str:
    if why:
        return f"inconclusive ({why}; Welch p = {raw:.2g}, Holm {p_adj:.2g})"
    if not math.isfinite(p_adj):
        return "too few seeds to tell"
    if p_adj >= ALPHA:
        return f"no detectable difference (Welch p = {raw:.2g}, Holm {p_adj:.2g})"
    word = "better" if diff > 0 else "worse"
    return f"{word} by {abs(diff):.1f} (Welch p = {raw:.2g}, Holm {p_adj:.2g})"


def mean_ci(x):
    x = np.asarray(x, np.float64)
    if not x.size:
        return math.nan, math.nan
    m, h = t_ci95(x)
    return float(m), float(h)


def cosine_units(result) -> np.ndarray:
    """Per seed, the mean over epochs of grad_cosine (healthy runs), on an env with the truth."""
    c = np.nanmean(result.grad_cosine, axis=-1)
    units = per_unit(c[..., None], result.diverged_epoch < 0)[..., 0]
    return units[np.isfinite(units)]


def tabulate(results: dict) -> dict:
    """{(task, estimator, ablation, q_source): row} with final return mean/CI, the test against
    its value source's full baseline, on the LQR the cosine to the true gradient, and in each
    full baseline of a value source other than "critic" its test against the critic's
    (`vs_critic`); one Holm family over all of them."""
    rows = {}
    for (task, k, ab, q), r in results.items():
        units = final_units(r)
        mean, half = mean_ci(units)
        row = dict(task=task, estimator=k, ablation=ab, q_source=q, epochs=r.config.epochs,
                   env_steps=r.summary()["env_steps"], final_mean=mean, final_ci95=half,
                   final_units=units.tolist(), diverged=len(r.diverged_runs()),
                   actor_lr=float(r.config.actor_lr))
        if r.grad_cosine is not None:
            row["cosine_mean"], row["cosine_ci95"] = mean_ci(cosine_units(r))
        if ab != "full":
            base = final_units(results[task, k, "full", q])
            test = welch(units, base)
            row.update(diff=test["diff"], p=test["p"], mde=mde(units, base))
        rows[task, k, ab, q] = row
    against = {}   # the comparison row -> the baseline it is judged against
    for (task, k, ab, q), row in rows.items():
        if "p" in row:
            against[id(row)] = (row, rows[task, k, "full", q])
        critic = rows.get((task, k, "full", "critic"))
        if ab == "full" and q != "critic" and critic is not None:
            a, b = np.asarray(row["final_units"]), np.asarray(critic["final_units"])
            test = welch(a, b)
            row["vs_critic"] = dict(diff=test["diff"], p=test["p"], mde=mde(a, b),
                                    epochs=row["epochs"])
            against[id(row["vs_critic"])] = (row["vs_critic"], critic)
    family = list(against.values())
    for (test, _), adj in zip(family, holm([test["p"] for test, _ in family])):
        test["p_holm"] = adj
    for test, base in family:
        test["inconclusive"] = inconclusive(test, base)
    return rows


# ----------------------------------------------------------------------------------------------
# Figures
# ----------------------------------------------------------------------------------------------
def series(rows: dict, task: str) -> list:
    """The (estimator, q_source) pairs with rows on `task`, critic first."""
    return [(k, q) for q in Q_SOURCES for k in ESTIMATORS
            if any(key[0] == task and key[1] == k and key[3] == q for key in rows)]


def ablations_run(rows: dict, task: str) -> list:
    """The ablations with a row on `task`, in the study's order ("all off" last)."""
    return [ab for ab in list(ABLATIONS) + ["all off"] if any(
        key[0] == task and key[2] == ab for key in rows)]


def series_label(k: str, q: str) -> str:
    return f"{k.upper()}, {q}"


def _ablation_bars(task: str, rows: dict, value: str, path, ylabel: str, title: str,
                   ylim=None) -> None:
    """One bar per (ablation, estimator, value source) of rows[task, k, ab, q][value] with its
    95% CI (rollout's bars hatched); bars far outside the others' range are cut at the axis and
    their value written on them."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from jaxmvd.plots import color as _color
    names, pairs = ablations_run(rows, task), series(rows, task)
    fig, ax = plt.subplots(figsize=(max(8.0, 1.0 + 0.36 * len(names) * len(pairs)), 4.4))
    width = 0.8 / max(1, len(pairs))
    bars = []
    for j, (k, q) in enumerate(pairs):
        for i, ab in enumerate(names):
            row = rows.get((task, k, ab, q))
            if row is not None and math.isfinite(row.get(value, math.nan)):
                half = row[value.replace("_mean", "_ci95")]
                bars.append((i + (j - (len(pairs) - 1) / 2) * width, row[value],
                             half if math.isfinite(half) else 0.0, j))
    if ylim is None and bars:  # a robust range: the middle half of the bars, widened
        means = np.array([b[1] for b in bars])
        q1, q3 = np.percentile(means, [25, 75])
        spread = max(q3 - q1, 1e-9 + 0.1 * abs(np.median(means)))
        lo, hi = min(0.0, q1 - 3 * spread), max(0.0, q3 + 3 * spread)
        ylim = (lo, hi)
    from jaxmvd.plots import draw_clipped_errorbar
    if ylim is not None:
        ax.set_ylim(*ylim)
    for j, (k, q) in enumerate(pairs):
        mine = [b for b in bars if b[3] == j]
        if not mine:
            continue
        ax.bar([b[0] for b in mine], [float(np.clip(b[1], *ylim)) for b in mine], width,
               color=_color(k, ESTIMATORS.index(k)), alpha=0.85 if q == "critic" else 0.5,
               hatch=None if q == "critic" else "//", edgecolor="black", linewidth=0.4,
               label=series_label(k, q))
        # whiskers cut at the axis, a bar or whisker beyond it marked with its value
        draw_clipped_errorbar(ax, [b[0] for b in mine], [b[1] for b in mine],
                              [b[2] for b in mine], *ylim, color="black", marker=None,
                              linewidth=1.0)
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=20, fontsize="small")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize="medium")
    ax.axhline(0.0, color="black", linewidth=0.5)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize="small", ncol=max(1, len(pairs) // 2))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_ablations(task: str, rows: dict, path) -> None:
    _ablation_bars(task, rows, "final_mean", path,
                   f"final return (last {int(LAST_FRACTION * 100)}% of epochs)",
                   f"{TITLES[task]}: each technique removed, matched env-step budget\n"
                   "bars: mean over seeds, whiskers: 95% CI")


def plot_cosines(rows: dict, path) -> None:
    _ablation_bars("lqr", rows, "cosine_mean", path, "cosine with the true dJ/d(K, b)",
                   f"{TITLES['lqr']}: first update of each epoch against the exact gradient\n"
                   "bars: mean over seeds of the mean over epochs, whiskers: 95% CI",
                   ylim=(-1.05, 1.05))


def plot_curves(results: dict, tasks, path) -> None:
    """The full baselines' training returns against env steps, one panel per task (rollout's
    lines dashed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from jaxmvd.plots import draw_returns
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.8 * len(tasks), 4.0), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        pairs = series(results, task)
        draw_returns([results[task, k, "full", q] for k, q in pairs], ax, env_steps=True,
                     title=f"{TITLES[task]}: full baselines",
                     labels=[series_label(k, q) for k, q in pairs],
                     styles=["-" if q == "critic" else "--" for _, q in pairs])
        ax.legend(fontsize="x-small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["RBF", "TASKS", "TITLES", "ESTIMATORS", "ABLATIONS", "NOT_APPLICABLE", "TECHNIQUE",
           "Q_SOURCES", "ROLLOUT_HORIZON", "PILOT_LRS", "PILOT_SEEDS", "PILOT_KEY",
           "LAST_FRACTION", "ALPHA", "MIN_EPOCHS", "POWER", "EFFECT_OF_INTEREST", "SMOKE_SEEDS",
           "value_source", "by_source", "last_epochs", "final_units", "holm", "mde",
           "inconclusive", "verdict", "mean_ci", "cosine_units", "tabulate", "series",
           "ablations_run", "series_label", "plot_ablations", "plot_cosines", "plot_curves"]
