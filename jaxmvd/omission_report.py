"""What `python -m jaxmvd.omission` studies and reports: the tasks, ablations and rules of the
study (TASKS, ABLATIONS, the pilot, MIN_EPOCHS, EFFECT_OF_INTEREST, ...), the numbers from the
trained cells (`tabulate`: final returns, Welch's tests Holm-adjusted, minimal detectable
effects, `inconclusive`), the figures (`plot_ablations`, `plot_cosines`, `plot_curves`) and the
text of OMISSION.md, its answers generated from the numbers (`answers`, `omission_md`).
`jaxmvd.omission` is the command (flags, cells, main); its module docstring describes the study.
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
    """{(task, estimator, ablation): row} with final return mean/CI, the test against full, and
    on the LQR the cosine to the true gradient."""
    rows = {}
    for (task, k, ab), r in results.items():
        units = final_units(r)
        mean, half = mean_ci(units)
        row = dict(task=task, estimator=k, ablation=ab, epochs=r.config.epochs,
                   env_steps=r.summary()["env_steps"], final_mean=mean, final_ci95=half,
                   final_units=units.tolist(), diverged=len(r.diverged_runs()),
                   actor_lr=float(r.config.actor_lr))
        if r.grad_cosine is not None:
            row["cosine_mean"], row["cosine_ci95"] = mean_ci(cosine_units(r))
        if ab != "full":
            base = final_units(results[task, k, "full"])
            test = welch(units, base)
            row.update(diff=test["diff"], p=test["p"], mde=mde(units, base))
        rows[task, k, ab] = row
    keys = [key for key, row in rows.items() if "p" in row]
    for key, adj in zip(keys, holm([rows[key]["p"] for key in keys])):
        rows[key]["p_holm"] = adj
    for key in keys:
        rows[key]["inconclusive"] = inconclusive(rows[key], rows[key[0], key[1], "full"])
    return rows


# ----------------------------------------------------------------------------------------------
# Figures
# ----------------------------------------------------------------------------------------------
def _ablation_bars(task: str, rows: dict, value: str, path, ylabel: str, title: str,
                   ylim=None) -> None:
    """One bar per (ablation, estimator) of rows[task, k, ab][value] with its 95% CI; bars
    far outside the others' range are cut at the axis and their value written on them."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from jaxmvd.plots import color as _color
    names = list(ABLATIONS) + ["all off"]
    fig, ax = plt.subplots(figsize=(8, 4))
    width = 0.38
    bars = []
    for j, k in enumerate(ESTIMATORS):
        for i, ab in enumerate(names):
            row = rows.get((task, k, ab))
            if row is not None and math.isfinite(row.get(value, math.nan)):
                half = row[value.replace("_mean", "_ci95")]
                bars.append((i + (j - 0.5) * width, row[value],
                             half if math.isfinite(half) else 0.0, j, k))
    if ylim is None and bars:  # a robust range: the middle half of the bars, widened
        means = np.array([b[1] for b in bars])
        q1, q3 = np.percentile(means, [25, 75])
        spread = max(q3 - q1, 1e-9 + 0.1 * abs(np.median(means)))
        lo, hi = min(0.0, q1 - 3 * spread), max(0.0, q3 + 3 * spread)
        ylim = (lo, hi)
    from jaxmvd.plots import draw_clipped_errorbar
    ax.set_ylim(*ylim)
    for j, k in enumerate(ESTIMATORS):
        mine = [b for b in bars if b[4] == k]
        if not mine:
            continue
        ax.bar([b[0] for b in mine], [float(np.clip(b[1], *ylim)) for b in mine], width,
               color=_color(k, j), alpha=0.85, label=k.upper())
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
    ax.legend(fontsize="small")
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
    """The full baselines' training returns against env steps, one panel per task."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from jaxmvd.plots import draw_returns
    fig, axes = plt.subplots(1, len(tasks), figsize=(4.5 * len(tasks), 3.6), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        draw_returns([results[task, k, "full"] for k in ESTIMATORS], ax, env_steps=True,
                     title=f"{TITLES[task]}: full baseline")
        ax.legend(fontsize="x-small")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------------------------
# OMISSION.md: the answers, generated from the numbers
# ----------------------------------------------------------------------------------------------
def _fmt(m, h):
    if not math.isfinite(m):
        return "n/a"
    return f"{m:.1f} ± {h:.1f}" if math.isfinite(h) else f"{m:.1f}"


def answers(rows: dict, tasks) -> dict:
    """Per estimator and ablation: on which tasks it made no detectable difference, was
    worse or better (Holm-adjusted Welch tests against the full baseline), or supports no
    conclusion ("inconclusive": `inconclusive`'s rule, a row's "inconclusive" reason)."""
    out = {}
    for k in ESTIMATORS:
        for ab in list(ABLATIONS)[1:] + ["all off"]:
            counts = dict(worse=[], better=[], same=[], na=[], inconclusive=[])
            for task in tasks:
                row = rows.get((task, k, ab))
                if row is None:
                    counts["na"].append(task)
                elif row.get("inconclusive"):
                    counts["inconclusive"].append(task)
                elif not math.isfinite(row.get("p_holm", math.nan)) or row["p_holm"] >= ALPHA:
                    counts["same"].append(task)
                else:
                    counts["worse" if row["diff"] < 0 else "better"].append(task)
            out[k, ab] = counts
    return out


def _names(tasks) -> str:
    return ", ".join(TITLES[t].split(" (")[0] for t in tasks) if tasks else "none"


def answer_text(rows: dict, tasks) -> str:
    """The answer per estimator. "Can do without" a technique only where some task tells (not
    inconclusive) and none is worse without it; the inconclusive tasks are listed apart."""
    a = answers(rows, tasks)
    lines = []
    for k in ESTIMATORS:
        keep = [ab for ab in list(ABLATIONS)[1:] if a[k, ab]["na"] != list(tasks)]
        told = [ab for ab in keep if a[k, ab]["same"] or a[k, ab]["worse"] or a[k, ab]["better"]]
        none_hurt = [ab for ab in told if not a[k, ab]["worse"]]
        hurt = [ab for ab in told if a[k, ab]["worse"]]
        unknown = [ab for ab in keep if a[k, ab]["inconclusive"]]
        why = ("" if not unknown and not a[k, "all off"]["inconclusive"] else
               " Inconclusive: " + "; ".join(
                   ("all off" if ab == "all off" else f"without *{TECHNIQUE[ab]}*") + " on "
                   + ", ".join(f"{_names([t])} ({rows[t, k, ab]['inconclusive']})"
                               for t in a[k, ab]["inconclusive"])
                   for ab in unknown + ["all off"] * bool(a[k, "all off"]["inconclusive"]))
               + ".")
        if not told:
            lines.append(f"- **{k.upper()}**: no conclusion, every comparison is inconclusive."
                         + why)
            continue
        lines.append(
            f"- **{k.upper()}** can do without "
            + (", ".join(f"*{TECHNIQUE[ab]}*" for ab in none_hurt) if none_hurt
               else "none of them")
            + " (no task worse at the Holm-adjusted 5% level"
            + (", of the tasks whose comparison is conclusive" if unknown else "") + "); "
            + ("it needs " + "; ".join(f"*{TECHNIQUE[ab]}* (worse without it on "
                                      f"{_names(a[k, ab]['worse'])})"
                                      for ab in hurt) if hurt else "removing none of them "
               "made any task worse")
            + "".join(f"; without *{TECHNIQUE[ab]}* it is better on {_names(a[k, ab]['better'])}"
                      for ab in keep if a[k, ab]["better"])
            + f". With all of them off it is worse on {_names(a[k, 'all off']['worse'])}"
            + (f" and better on {_names(a[k, 'all off']['better'])}"
               if a[k, "all off"]["better"] else "") + "." + why)
    return "\n".join(lines)


def rule_text() -> str:
    """The rule that makes a comparison inconclusive, in words (OMISSION.md states it)."""
    return (f"A comparison is *inconclusive* (listed as such, never as \"can do without\") "
            f"when either cell has fewer than {MIN_EPOCHS} epochs, or when the test finds no "
            "difference and its minimal detectable effect (two-sided alpha "
            f"{ALPHA:g}, power {POWER:g}, pooled SD over the seeds: (t_0.975 + t_0.8) x s_pooled "
            f"x sqrt(1/n1 + 1/n2)) exceeds the effect of interest, "
            f"{int(EFFECT_OF_INTEREST * 100)}% of the full baseline's |final return|.")


def is_smoke(seeds: int, budget_scale: float) -> bool:
    return budget_scale < 1 or seeds < SMOKE_SEEDS


def smoke_text(seeds: int, budget_scale: float) -> str:
    return (f"**Smoke test** (--budget-scale {budget_scale:g}, {seeds} seeds; the study is "
            f"--budget-scale 1 with at least {SMOKE_SEEDS} seeds): it checks that the command "
            "runs, and its numbers answer nothing.")


def uncorrected_text(rows: dict, tasks) -> str:
    """The comparisons with Welch p < ALPHA that the Holm adjustment does not keep."""
    items = []
    for k in ESTIMATORS:
        for ab in list(ABLATIONS)[1:] + ["all off"]:
            for task in tasks:
                row = rows.get((task, k, ab))
                if row is None or not math.isfinite(row.get("p", math.nan)):
                    continue
                if row["p"] < ALPHA <= row["p_holm"]:
                    what = "all off" if ab == "all off" else f"without {TECHNIQUE[ab]}"
                    word = "worse" if row["diff"] < 0 else "better"
                    items.append(f"{k.upper()} {what} {word} on {_names([task])} "
                                 f"(p = {row['p']:.2g})")
    if not items:
        return "No other comparison had an uncorrected Welch p below 0.05."
    return ("Below 0.05 before the Holm adjustment only (tendencies, not findings): "
            + "; ".join(items) + ".")


def estimators_text(rows: dict, tasks) -> str:
    """The full MVD baseline against the full SF baseline per task, at the same budget (Welch,
    uncorrected: one test per task, outside the ablations' family)."""
    parts = []
    for task in tasks:
        mvd, sf = (np.asarray(rows[task, k, "full"]["final_units"]) for k in ("mvd", "sf"))
        test = welch(mvd, sf)
        short = min(rows[task, k, "full"]["epochs"] for k in ("mvd", "sf"))
        if short < MIN_EPOCHS:
            parts.append(f"{_names([task])}: inconclusive (too short: {short} epochs < "
                         f"{MIN_EPOCHS})")
        elif not math.isfinite(test["p"]):
            parts.append(f"{_names([task])}: too few seeds to tell")
        elif test["p"] >= ALPHA:
            parts.append(f"{_names([task])}: no detectable difference (p = {test['p']:.2g})")
        else:
            word = "better" if test["diff"] > 0 else "worse"
            parts.append(f"{_names([task])}: MVD {word} by {abs(test['diff']):.1f} "
                         f"(p = {test['p']:.2g})")
    return ("Full MVD against full SF at the same env-step budget (Welch, one test per task): "
            + "; ".join(parts) + ".")


def omission_md(rows, tasks, pilot, chosen, seeds, budgets, total_wall, command,
                budget_scale: float = 1.0) -> str:
    smoke = [smoke_text(seeds, budget_scale), ""] if is_smoke(seeds, budget_scale) else []
    out = ["# Which variance reduction can MVD do without?", "",
           "The paper's Section 7 asks for \"an extensive study into what variance reduction "
           "techniques can be omitted while using MVD\". This is that study for a batched "
           "advantage actor-critic (`algorithm=\"a2c\"`, `Config.a2c`): each technique removed "
           "in turn from a tuned baseline, at a matched env-step budget (branch steps counted), "
           f"{seeds} seeds per cell. Generated by `{' '.join(command)}` in "
           f"{total_wall / 60:.1f} min; every figure below is computed from summary.json's "
           "numbers.", "",
           "## Answer", "", *smoke, answer_text(rows, tasks), "", rule_text(), "",
           uncorrected_text(rows, tasks), "",
           estimators_text(rows, tasks), "",
           "Tests: Welch's t-test of each ablation's final return (mean training return over "
           f"the last {int(LAST_FRACTION * 100)}% of epochs, per seed) against the full "
           "baseline's, Holm-adjusted over all the study's comparisons; \"no detectable "
           "difference\" is not evidence of no difference.", ""]
    out += ["## Set-up", "",
            "| task | env steps per run | SF epochs | MVD epochs | SF actor_lr | MVD actor_lr |",
            "|---|---|---|---|---|---|"]
    for task in tasks:
        f_sf, f_mvd = rows[task, "sf", "full"], rows[task, "mvd", "full"]
        out.append(f"| {TITLES[task]} | {budgets[task]:,} | {f_sf['epochs']} | "
                   f"{f_mvd['epochs']} | {chosen[task, 'sf']:g} | {chosen[task, 'mvd']:g} |")
    out += ["", "Baseline (`Config.a2c`): 16 envs x 8 steps per update, an epoch = ceil(L / 8) "
            "updates, GAE(0.95), normalised advantages, Adam, sigma annealed 0.5 -> 0.1 per "
            "epoch; policy mean and critic: the paper's RBF features on Pendulum (9 per "
            "dimension, width 0.15) and MountainCar (15, width 0.1), critic step 1e-2; tanh MLPs "
            "(64, 64) on Reacher (critic step 1e-3); on the LQR a linear policy (its exact "
            "gradient) and an MLP critic. The actor's step size is the pilot's best of "
            + ", ".join(f"{lr:g}" for lr in sorted({lr for row in pilot.values() for lr in row}))
            + f" ({PILOT_SEEDS} seeds, another root key):", ""]
    out += ["| task | estimator | " + " | ".join(f"lr {lr:g}" for lr in next(
        iter(pilot.values()))) + " |", "|---|---|" + "---|" * len(next(iter(pilot.values())))]
    for (task, k), row in pilot.items():
        out.append(f"| {TITLES[task]} | {k} | " + " | ".join(
            "n/a" if not math.isfinite(x) else f"{x:.1f}" for x in row.values()) + " |")
    for task in tasks:
        out += ["", f"## {TITLES[task]}", "",
                f"![ablations](fig_ablation_{task}.png)", "",
                "| removed | SF final return | SF against full | MVD final return | "
                "MVD against full |", "|---|---|---|---|---|"]
        for ab in list(ABLATIONS) + ["all off"]:
            cells = []
            for k in ESTIMATORS:
                row = rows.get((task, k, ab))
                if row is None:
                    cells += ["n/a", NOT_APPLICABLE.get((ab, k), "n/a")]
                    continue
                vs = "(baseline)" if ab == "full" else verdict(
                    row["diff"], row["p_holm"], row["p"], row.get("inconclusive", ""))
                div = f" ({row['diverged']} diverged)" if row["diverged"] else ""
                cells += [_fmt(row["final_mean"], row["final_ci95"]) + div, vs]
            out.append(f"| {ab} | " + " | ".join(cells) + " |")
        if task == "lqr":
            out += ["", "Cosine of each epoch's first update direction with the exact "
                    "gradient dJ/d(K, b) (mean over epochs, then over seeds, ± 95% CI):", "",
                    "![cosine](fig_lqr_cosine.png)", "", "| removed | SF | MVD |",
                    "|---|---|---|"]
            for ab in list(ABLATIONS) + ["all off"]:
                cells = []
                for k in ESTIMATORS:
                    row = rows.get(("lqr", k, ab))
                    cells.append("n/a" if row is None or "cosine_mean" not in row else
                                 f"{row['cosine_mean']:.3f} ± {row['cosine_ci95']:.3f}")
                out.append(f"| {ab} | " + " | ".join(cells) + " |")
    out += ["", "## Learning curves of the baselines", "", "![curves](fig_curves.png)", "",
            "## Limits", "",
            "- One tuned hyperparameter (the actor's step size, from a "
            f"{len(next(iter(pilot.values())))}-point pilot); the rest "
            "are common defaults, not tuned per task or estimator.",
            "- Budgets are small (see the set-up table): the cells compare early learning, and a "
            "technique that matters only late in training is not seen.",
            f"- {seeds} seeds per cell: only large effects are detectable, and the Holm "
            "adjustment over the whole study makes the tests conservative.",
            "- MVD's Q(s, a+-) = r+- + gamma V(s'+-) uses the learned critic (branch_horizon 1), "
            "so MVD's gradient is as good as the critic; longer branches (branch_horizon > 1) "
            "are not part of this study."]
    return "\n".join(out) + "\n"


__all__ = ["RBF", "TASKS", "TITLES", "ESTIMATORS", "ABLATIONS", "NOT_APPLICABLE", "TECHNIQUE",
           "PILOT_LRS", "PILOT_SEEDS", "PILOT_KEY", "LAST_FRACTION", "ALPHA", "MIN_EPOCHS",
           "POWER", "EFFECT_OF_INTEREST", "SMOKE_SEEDS", "last_epochs", "final_units", "holm",
           "mde", "inconclusive", "verdict", "mean_ci", "cosine_units", "tabulate",
           "plot_ablations", "plot_cosines", "plot_curves", "answers", "answer_text", "rule_text",
           "is_smoke", "smoke_text", "uncorrected_text", "estimators_text", "omission_md"]
