"""What `python -m jaxmvd.truth` studies and reports: the cells (estimator x value source at two
policies of each LQR), the learning curves' modes, the rows of the tables from
`jaxmvd.gradient_study`'s draws (`cell_row`), the curves' numbers (`curve_row`), the figures and
the text of TRUTH.md, whose answers are generated from the numbers (`answers`, `truth_md`).
`jaxmvd.truth` is the command (flags, main).
"""
from __future__ import annotations

import math

import numpy as np

from jaxmvd.labels import estimator_label
from jaxmvd.stats import t_ci95

ENVS = ("lqr-1d", "lqr-4x2")
ESTIMATORS = ("sf", "sf-nobaseline", "mvd", "mvd-uncoupled", "pathwise")
# Where Q comes from: name -> Config.lqr overrides (Config.lqr's critic, quadratic with the
# time left, is the rollouts' baseline and bootstrap; "time-aware" is that critic)
Q_MODES = {
    "critic: linear": dict(q_source="critic", critic="linear", critic_time=False),
    "critic: MLP": dict(q_source="critic", critic="mlp", critic_time=False),
    "critic: quadratic": dict(q_source="critic", critic="quadratic", critic_time=False),
    "critic: quadratic + time": dict(q_source="critic", critic="quadratic", critic_time=True),
    "rollout H=1": dict(q_source="rollout", branch_horizon=1),
    "rollout H=5": dict(q_source="rollout", branch_horizon=5),
    "rollout to the end": dict(q_source="rollout", branch_horizon=None),
    "oracle": dict(q_source="oracle"),
}
ORACLE = "oracle"
# The policies the gradient is drawn at: name -> (K as a fraction of the best constant gain K*,
# sigma); b = 0. "initial" is Config.lqr's first epoch (K = 0, b = 0, sigma_init 0.5);
# "half-way" is K*/2 at sigma 0.3, the annealing 0.5 -> 0.1's midpoint.
POLICIES = {"initial": (0.0, 0.5), "half-way": (0.5, 0.3)}
DRAWS = 1000
NS = (1, 10, 100, 1000)
# Budgets of env steps, in episodes' worth (x T): the cosine of the mean of the draws they buy.
BUDGET_EPISODES = (100, 1000)
BIAS_FLOORS = 3.0
# The learning curves: label -> (estimator, Config.lqr overrides), on CURVE_ENVS.
CURVE_MODES = {
    "SF rollout": ("sf", Q_MODES["rollout to the end"]),
    "MVD rollout": ("mvd", Q_MODES["rollout to the end"]),
    "MVD oracle": ("mvd", Q_MODES["oracle"]),
    "MVD critic: quadratic + time": ("mvd", Q_MODES["critic: quadratic + time"]),
    "MVD critic: quadratic": ("mvd", Q_MODES["critic: quadratic"]),
    # Config.lqr(algorithm="a2c"): one update per epoch from 16 whole episodes
    "SF rollout, 16 episodes per update": ("sf", dict(Q_MODES["rollout to the end"],
                                                      algorithm="a2c")),
    "MVD rollout, 16 episodes per update": ("mvd", dict(Q_MODES["rollout to the end"],
                                                        algorithm="a2c")),
}
CURVE_ENVS = ("lqr-4x2",)
GAP_TARGET = 0.9
# The issue's targets at lqr-4x2's initial policy: (estimator, Q mode) -> least cosine at 1000.
TARGETS = {("sf", "rollout to the end"): 0.95, ("mvd", "rollout to the end"): 0.99,
           ("mvd", "oracle"): 0.99}
# The curves' truth probe runs its fewest draws: true_return does not depend on them.
CURVE_TRUTH_SAMPLES = 2


def cell_config(env: str, estimator: str, mode: str):
    from jaxmvd.config import Config   # JAX: not before the command's flags are checked
    return Config.lqr(env, estimator, **Q_MODES[mode])


def curve_config(env: str, mode: str, seeds: int, epochs: int):
    from jaxmvd.config import Config   # JAX: not before the command's flags are checked
    estimator, overrides = CURVE_MODES[mode]
    truth = {} if overrides.get("algorithm") == "a2c" else dict(
        truth_samples=CURVE_TRUTH_SAMPLES)   # a2c has no truth probe to make small
    return Config.lqr(env, estimator, num_seeds=seeds, epochs=epochs, **truth, **overrides)


def policy_at(env, name: str, gamma: float):
    """(K, b, sigma) of POLICIES[name] on env."""
    fraction, sigma = POLICIES[name]
    K_star, _ = env.best_constant_gain(gamma)
    m = int(env.action_size)
    return fraction * np.asarray(K_star), np.zeros(m), np.full(m, sigma)


def budgets(env) -> tuple:
    return tuple(k * int(env.max_episode_steps) for k in BUDGET_EPISODES)


# ----------------------------------------------------------------------------------------------
# Numbers
# ----------------------------------------------------------------------------------------------
def cell_row(draws, env) -> dict:
    """A table row of one `GradientDraws`: its diagnostics and the cosine at each budget."""
    row = draws.diagnostics(NS)
    row["cosine_at"] = {str(k): v for k, v in row["cosine_at"].items()}
    row["budget_cosine"] = {str(b): draws.cosine_at_budget(b) for b in budgets(env)}
    row["budget_draws"] = {str(b): draws.draws_for(b) for b in budgets(env)}
    fit = draws.fit_env_steps   # the critic's fit paid from the same budget
    row["budget_cosine_fit"] = {str(b): draws.cosine_at_budget(b - fit) for b in budgets(env)}
    row["budget_draws_fit"] = {str(b): max(0, draws.draws_for(b - fit)) for b in budgets(env)}
    row["biased"] = bool(row["bias_floors"] > BIAS_FLOORS)
    return row


def curve_row(result, final, optimum: float, env_steps_per_epoch: int) -> dict:
    """One curve mode: true_return per epoch (mean and 95% CI over seeds), J at the start and
    of the final policy per seed, the share of the gap to `optimum` each closes, and the
    training's env steps per epoch (branches included)."""
    tr = np.asarray(result.true_return, np.float64)[:, 0]        # (seeds, epochs)
    j0, final = tr[:, 0], np.asarray(final, np.float64)[:, 0]
    gap = (final - j0) / (optimum - j0)
    mean, half = t_ci95(tr, axis=0)
    return dict(true_return_mean=mean.tolist(), true_return_ci95=half.tolist(),
                start=j0.tolist(), final=final.tolist(), gap_closed=gap.tolist(),
                gap_closed_mean=float(np.mean(gap)), gap_closed_min=float(np.min(gap)),
                start_mean=float(np.mean(j0)), final_mean=float(np.mean(final)),
                diverged=int(np.sum(np.asarray(result.diverged_epoch) >= 0)),
                actor_lr=float(result.config.actor_lr), algorithm=result.config.algorithm,
                env_steps_per_epoch=int(env_steps_per_epoch))


# ----------------------------------------------------------------------------------------------
# Answers, generated from the numbers
# ----------------------------------------------------------------------------------------------
def _name(key) -> str:
    estimator, mode = key
    return f"{estimator_label(estimator)} with {mode}"


def _finite(x) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def best_per_budget(rows: dict, env: str, policy: str, budget: int, oracle: bool,
                    fit: bool = False) -> tuple:
    """((estimator, mode), cosine) with the best cosine at `budget` env steps (None if none is
    finite); oracle False leaves the oracle out (what a simulator alone allows); fit True pays
    the critic's fit from the budget."""
    col = "budget_cosine_fit" if fit else "budget_cosine"
    cands = {(k, m): r[col][str(budget)] for (e, p, k, m), r in rows.items()
             if e == env and p == policy and (oracle or m != ORACLE)
             and _finite(r[col][str(budget)])}
    if not cands:
        return None, math.nan
    best = max(cands, key=cands.get)
    return best, cands[best]


# The best cells the answer names: (key, the oracle allowed, the critic's fit paid).
BEST_KINDS = (("any", True, False), ("simulation", False, False),
              ("simulation, fit paid", False, True))


def answers(rows: dict, skipped: dict, curves: dict, envs_: tuple, optimum: dict) -> dict:
    """The study's answers as data (TRUTH.md writes them in words)."""
    out = dict(best={}, biased={}, unbiased={}, targets={}, curves={})
    for env in envs_:
        for p in POLICIES:
            for b in sorted({int(x) for (e, pp, _, _), r in rows.items() if e == env and pp == p
                             for x in r["budget_cosine"]}):
                for what, oracle, fit in BEST_KINDS:
                    key, cos = best_per_budget(rows, env, p, b, oracle, fit)
                    row = None if key is None else rows[env, p, key[0], key[1]]
                    out["best"][f"{env}/{p}/{b}/{what}"] = None if key is None else dict(
                        estimator=key[0], mode=key[1], cosine=cos, biased=row["biased"],
                        draws=row["budget_draws_fit" if fit else "budget_draws"][str(b)])
        for m in Q_MODES:
            cells = [(p, k) for (e, p, k, mm) in rows if e == env and mm == m]
            if cells:
                out["biased"][f"{env}/{m}"] = [f"{p}/{k}" for p, k in cells
                                               if rows[env, p, k, m]["biased"]]
                out["unbiased"][f"{env}/{m}"] = [f"{p}/{k}" for p, k in cells
                                                 if not rows[env, p, k, m]["biased"]]
    for (k, m), least in TARGETS.items():
        r = rows.get(("lqr-4x2", "initial", k, m))
        if r is None:
            continue
        cos = r["cosine_at"].get(str(DRAWS), math.nan)
        out["targets"][f"{k}/{m}"] = dict(
            cosine=cos, least=least, bias_floors=r["bias_floors"],
            met=bool(_finite(cos) and cos >= least and r["bias_floors"] <= BIAS_FLOORS))
    for key, c in curves.items():
        out["curves"][key] = dict(gap_closed_mean=c["gap_closed_mean"],
                                  met=bool(c["gap_closed_mean"] >= GAP_TARGET),
                                  better_than_start=bool(c["final_mean"] > c["start_mean"]))
    return out


def _cos(x) -> str:
    return f"{x:.3f}" if _finite(x) else "n/a"


def best_table(ans: dict, envs_: tuple, horizons: dict) -> list:
    """The best cosine per env step, as a table: per env, policy and budget the best cell of
    each of BEST_KINDS."""
    out = ["| env | policy | budget: env steps (episodes) | best of all | cosine (draws) | "
           "best without the oracle | cosine (draws) | best without the oracle, the critic's "
           "fit paid from the budget | cosine (draws) |", "|---|---|---|---|---|---|---|---|---|"]
    for env in envs_:
        for p in POLICIES:
            for b in sorted({int(k.split("/")[2]) for k in ans["best"]
                             if k.startswith(f"{env}/{p}/")}):
                cells = [f"{b:,} ({b // horizons[env]})"]
                for what, _, _ in BEST_KINDS:
                    best = ans["best"][f"{env}/{p}/{b}/{what}"]
                    cells += (["none has the draws", ""] if best is None else
                              [f"**{_name((best['estimator'], best['mode']))}**"
                               + (" (biased)" if best["biased"] else ""),
                               f"{_cos(best['cosine'])} ({best['draws']})"])
                out.append(f"| {env} | {p} | " + " | ".join(cells) + " |")
    return out


def answer_text(rows: dict, ans: dict, envs_: tuple, curves: dict, horizons: dict) -> list:
    lines = ["The best cosine with the exact gradient per env step: the cosine of the mean of the "
             "draws a budget of env steps buys (the oracle's Q is free; the critic's fit, once "
             "per policy, is left out of the budget except in the last pair of columns; "
             f"*biased*: its bias exceeds {BIAS_FLOORS:g} noise floors):", "",
             *best_table(ans, envs_, horizons)]
    lines.append("")
    for env in envs_:
        items, clean = [], []
        for m in Q_MODES:
            biased = ans["biased"].get(f"{env}/{m}")
            if biased is None:
                continue
            total = len(biased) + len(ans["unbiased"][f"{env}/{m}"])
            if biased:
                fine = ans["unbiased"][f"{env}/{m}"]
                named = lambda cells: ", ".join(  # noqa: E731
                    f"{estimator_label(c.split('/')[1])} at {c.split('/')[0]}" for c in cells)
                items.append(f"{m} ({len(biased)} of {total} cells"
                             + (f"; all but {named(fine)}" if fine and len(fine) < len(biased)
                                else f": {named(biased)}" if fine else "") + ")")
            else:
                clean.append(m)
        lines.append(f"- **{env}: bias beyond {BIAS_FLOORS:g} noise floors**: "
                     + ("; ".join(items) if items else "none") + ". Within them everywhere: "
                     + (", ".join(clean) if clean else "no value source") + ".")
    if ans["targets"]:
        lines.append("")
        lines.append("- **The issue's targets at lqr-4x2's initial policy** (cosine of the mean "
                     f"of {DRAWS} draws, bias within {BIAS_FLOORS:g} noise floors): " + "; ".join(
                         f"{_name(tuple(k.split('/')))} {_cos(t['cosine'])} (>= {t['least']:g}), "
                         f"bias {t['bias_floors']:.1f} floors: "
                         + ("met" if t["met"] else "**not met**")
                         for k, t in ans["targets"].items()) + ".")
    if curves:
        lines.append("")
        for env in sorted({k.split("/")[0] for k in curves}):
            mine = {k.split("/", 1)[1]: c for k, c in curves.items() if k.startswith(env + "/")}
            met = [m for m, c in mine.items() if c["gap_closed_mean"] >= GAP_TARGET]
            short = [f"{m} ({c['gap_closed_mean']:.0%})" for m, c in mine.items()
                     if c["gap_closed_mean"] < GAP_TARGET]
            better = [m for m, c in mine.items() if "critic" in m and c["final_mean"] > c["start_mean"]]
            worse = [m for m, c in mine.items() if "critic" in m and c["final_mean"] <= c["start_mean"]]
            lines.append(f"- **Training on {env}** closes at least {int(GAP_TARGET * 100)}% of the "
                         "gap between the initial policy's J and the optimum (mean over seeds) "
                         f"with {', '.join(met) or 'no mode'}; short of it: "
                         f"{', '.join(short) or 'none'}.")
            if better or worse:
                lines.append(f"- **A learned critic on {env}**: ends better than it starts with "
                             f"{', '.join(better) or 'none'}; not better with "
                             f"{', '.join(worse) or 'none'}.")
    return lines


# ----------------------------------------------------------------------------------------------
# TRUTH.md
# ----------------------------------------------------------------------------------------------
def _num(x, fmt="{:.3g}") -> str:
    return fmt.format(x) if _finite(x) else "n/a"


def cell_table(rows: dict, skipped: dict, env: str, policy: str) -> list:
    bs = None
    out = []
    for (e, p, k, m), r in rows.items():
        if e == env and p == policy:
            bs = list(r["budget_cosine"])
            break
    bs = bs or []
    head = (["estimator", "Q", "env steps / draw", "fit env steps", "bias", "noise floor",
             "bias / floor", "tr Cov / ‖g*‖²"] + [f"cos N={n}" for n in NS]
            + [f"cos @ {int(b):,} steps" for b in bs] + ["V error"])
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for k in ESTIMATORS:
        for m in Q_MODES:
            if (env, k, m) in skipped:
                out.append(f"| {estimator_label(k)} | {m} | skipped: {skipped[env, k, m]} |"
                           + " |" * (len(head) - 3))
                continue
            r = rows.get((env, policy, k, m))
            if r is None:
                continue
            flag = " **!**" if r["biased"] else ""
            out.append("| " + " | ".join(
                [estimator_label(k), m, f"{r['env_steps_per_draw']:,}", f"{r['fit_env_steps']:,}",
                 _num(r["bias"]) + flag, _num(r["noise_floor"]), _num(r["bias_floors"], "{:.1f}"),
                 _num(r["tr_cov_relative"])]
                + [_num(r["cosine_at"][str(n)], "{:.3f}") for n in NS]
                + [_num(r["budget_cosine"][b], "{:.3f}") for b in bs]
                + [_num(r["critic_value_error"], "{:.2f}")]) + " |")
    return out


def smoke_text(quick: bool, draws: int) -> list:
    if not quick and draws >= DRAWS:
        return []
    return [f"**Smoke test** ({'--quick' if quick else f'--draws {draws}'}: fewer cells, draws "
            "and epochs than the study): it checks that the command runs, and its numbers "
            "answer nothing.", ""]


def truth_md(rows, skipped, curves, ans, settings: dict) -> str:
    envs_ = settings["envs"]
    out = ["# Which estimator, with which Q, is best per env step?", "",
           "Each cell draws the policy gradient of one estimator with one value source "
           f"{settings['draws']} times at a fixed linear policy of an LQR "
           "(`jaxmvd.gradient_study.gradient_draws`: the whole-episode draws of the runner's "
           "own frozen episodes, those of the per-epoch truth probe) and holds them against the "
           f"exact gradient. Generated by `{' '.join(settings['command'])}` in "
           f"{settings['wall_seconds'] / 60:.1f} min on {settings['machine']} (load average "
           f"{settings['load_start']:.1f} at the start, {settings['load_end']:.1f} at the end; "
           f"JAX's persistent compilation cache {'on' if settings['compile_cache'] else 'off'}); "
           "every number below is computed from summary.json's.", "",
           "## Answer", "", *smoke_text(settings["quick"], settings["draws"]),
           *answer_text(rows, ans, envs_, curves, settings['horizons']), "",
           "## Set-up", "",
           "- Settings: `Config.lqr(env, estimator, **Q)` (linear policy, Adam, actor 1e-2, "
           "critic 1e-2, no bootstrap at the horizon, gamma 0.99) with Q one of: "
           + "; ".join(f"*{m}* = `{', '.join(f'{k}={v!r}' for k, v in o.items())}`"
                       for m, o in Q_MODES.items())
           + ". The rollouts' critic (SF's baseline, a finite branch's bootstrap) is the preset's "
           "quadratic one with the time left; *time-aware* is that critic.",
           "- Policies (b = 0): " + "; ".join(
               f"*{p}*: K = {f:g} K*, sigma = {s:g}" for p, (f, s) in POLICIES.items())
           + ", K* the best constant gain (`env.best_constant_gain`); the initial policy is "
           "Config.lqr's first epoch, the half-way one has sigma at the annealing's midpoint.",
           f"- The critic, where a draw reads it (`gradient_study.reads_critic`), is first fitted "
           f"to the fixed policy: E = {settings['fit_epochs']} training episodes with the actor's "
           "step size 0 (its cost is the *fit env steps* column, once per policy, not counted "
           "in a draw). Every cell draws with the same key "
           f"(--seed {settings['seed']}).",
           f"- *bias* = ‖mean − g*‖ / ‖g*‖ beside its *noise floor* sqrt(tr Cov / N) / ‖g*‖; "
           f"**!** marks a bias beyond {BIAS_FLOORS:g} floors. *cos N=n*: the cosine with g* of "
           "the mean of n draws, averaged over the N / n disjoint blocks. *cos @ B steps*: the "
           "same for the draws a budget of B env steps buys (B / env steps per draw). *V error*: "
           "the critic's relative RMS error against V^pi over the draws' states (q_source "
           "critic). Env steps per draw: the episode, plus one step per branch (critic), or "
           "each branch's min(H, T − t) steps (rollout); the oracle's Q comes from the model.",
           "- Under q_source critic a draw is the plain sum of the steps' directions (training's "
           "update), under rollout and oracle sum_t gamma^t of them (an unbiased estimate where "
           "Q is)."]
    if skipped:
        out.append("- Skipped (the library refuses them): " + "; ".join(
            f"{e} {estimator_label(k)} with {m}" for (e, k, m) in skipped)
            + "; the reasons are in the tables.")
    for env in envs_:
        out += ["", f"## {env}", "", f"![cosine]({figure_name('cosine', env)})", "",
                f"![bias]({figure_name('bias', env)})"]
        for p in POLICIES:
            out += ["", f"### {env}, {p} policy", "", *cell_table(rows, skipped, env, p)]
    if curves:
        out += ["", "## Learning curves", "", "![curves](fig_curves.png)", "",
                f"`Config.lqr` per mode, {settings['curve_seeds']} seeds x "
                f"{settings['curve_epochs']} epochs, the same root key; *J*: the exact return at "
                "sigma = 0 (`true_return` per epoch; the final policy's from its weights, "
                "`gradient_study.final_returns`); env steps per epoch: the training's, "
                "branches included (algorithm \"a2c\" counts a branch's masked steps after its "
                "episode's end), not the probes' or the evaluation's; the optimum: "
                + "; ".join(f"{e} {o:.3f}" for e, o in optimum_items(settings)) + ".", "",
                "| env | mode | algorithm | env steps per epoch | actor_lr | J at the start | "
                "final J | gap closed (mean) | gap closed (least seed) | diverged runs |",
                "|---|---|---|---|---|---|---|---|---|---|"]
        for key, c in curves.items():
            e, mode = key.split("/", 1)
            out.append(f"| {e} | {mode} | {c['algorithm']} | {c['env_steps_per_epoch']:,} | "
                       f"{c['actor_lr']:g} | {c['start_mean']:.2f} | "
                       f"{c['final_mean']:.2f} | {c['gap_closed_mean']:.1%} | "
                       f"{c['gap_closed_min']:.1%} | {c['diverged']} |")
    return "\n".join(out) + "\n"


def optimum_items(settings):
    return list(settings.get("optimum", {}).items())


def figure_name(kind: str, env: str) -> str:
    return f"fig_{kind}_{env}.png"


# ----------------------------------------------------------------------------------------------
# Figures
# ----------------------------------------------------------------------------------------------
MODE_COLORS = {m: f"C{i}" for i, m in enumerate(Q_MODES)}
FIGURE_ESTIMATORS = {"sf": ("--", "s"), "mvd": ("-", "o")}
ESTIMATOR_MARKERS = {"sf": "s", "sf-nobaseline": "D", "mvd": "o", "mvd-uncoupled": "^",
                     "pathwise": "v"}


def _panels(n: int):
    """(fig, n axes, an axis for the legend, blank) side by side."""
    from jaxmvd import plots
    fig, axes = plots.plt.subplots(1, n + 1, figsize=(5.2 * n + 3.0, 4.4),
                                   gridspec_kw=dict(width_ratios=[1.0] * n + [0.42]))
    axes[-1].axis("off")
    return fig, list(axes[:-1]), axes[-1]


def plot_cosine(rows: dict, env: str, path) -> None:
    """Per policy, the cosine of the mean of n draws (n = NS) against the env steps they cost
    (n x env steps per draw), one line per cell of SF and MVD."""
    from jaxmvd import plots
    fig, axes, legend_ax = _panels(len(POLICIES))
    for ax, p in zip(axes, POLICIES):
        for (e, pp, k, m), r in rows.items():
            if e != env or pp != p or k not in FIGURE_ESTIMATORS:
                continue
            ns = [n for n in NS if _finite(r["cosine_at"][str(n)])]
            style, marker = FIGURE_ESTIMATORS[k]
            ax.plot([n * r["env_steps_per_draw"] for n in ns],
                    [r["cosine_at"][str(n)] for n in ns], linestyle=style, marker=marker,
                    markersize=4, color=MODE_COLORS[m], label=f"{estimator_label(k)}, {m}")
        ax.set_xscale("log")
        ax.set_ylim(-0.3, 1.02)
        ax.axhline(0.0, color="black", linewidth=0.5)
        ax.grid(alpha=0.3)
        ax.set_xlabel("env steps spent on the mean (draws x env steps per draw)")
        ax.set_ylabel("cosine of the mean with the exact gradient")
        ax.set_title(f"{env}, {p} policy: cosine per env step\n"
                     f"points: the mean of {', '.join(str(n) for n in NS)} draws", fontsize="medium")
    handles, labels = axes[0].get_legend_handles_labels()
    legend_ax.legend(handles, labels, loc="center left", fontsize="x-small",
                     title="SF dashed, MVD solid", title_fontsize="small")
    plots.save(fig, path)


def plot_bias(rows: dict, env: str, path) -> None:
    """Per policy, each cell's bias against its noise floor (log-log), the line bias =
    BIAS_FLOORS x floor: cells above it are biased beyond the noise."""
    from jaxmvd import plots
    from matplotlib.ticker import NullFormatter
    fig, axes, legend_ax = _panels(len(POLICIES))
    for ax, p in zip(axes, POLICIES):
        xs = []
        for (e, pp, k, m), r in rows.items():
            if e != env or pp != p or not (_finite(r["bias"]) and _finite(r["noise_floor"])):
                continue
            ax.scatter(r["noise_floor"], max(r["bias"], 1e-4), color=MODE_COLORS[m],
                       marker=ESTIMATOR_MARKERS[k], s=28, alpha=0.85)
            xs.append(r["noise_floor"])
        if xs:
            lo, hi = min(xs) / 2, max(xs) * 2
            grid = np.geomspace(lo, hi, 10)
            ax.plot(grid, BIAS_FLOORS * grid, color="black", linewidth=0.8,
                    label=f"bias = {BIAS_FLOORS:g} noise floors")
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):   # no crowded labels on the minor ticks
            axis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3)
        ax.set_xlabel("noise floor sqrt(tr Cov / N) / ‖g*‖")
        ax.set_ylabel("bias ‖mean − g*‖ / ‖g*‖")
        ax.set_title(f"{env}, {p} policy: bias against the noise floor", fontsize="medium")
        ax.legend(fontsize="x-small", loc="lower right")
    from matplotlib.lines import Line2D
    handles = ([Line2D([], [], color=c, marker="o", linestyle="", label=m)
                for m, c in MODE_COLORS.items()]
               + [Line2D([], [], color="gray", marker=mk, linestyle="", label=estimator_label(k))
                  for k, mk in ESTIMATOR_MARKERS.items()])
    legend_ax.legend(handles=handles, loc="center left", fontsize="x-small",
                     title="colour: Q; marker: estimator", title_fontsize="small")
    plots.save(fig, path)


def plot_curves(curves: dict, optimum: dict, best_constant: dict, path) -> None:
    """Per env, true_return per epoch of each mode (mean over seeds, 95% band), and the
    optimum's line."""
    from jaxmvd import plots
    envs_ = sorted({k.split("/")[0] for k in curves})
    fig, axes = plots.plt.subplots(1, len(envs_), figsize=(7.5 * len(envs_), 4.6), squeeze=False)
    for ax, env in zip(axes[0], envs_):
        lows = []
        for i, (key, c) in enumerate((k, c) for k, c in curves.items() if k.startswith(env + "/")):
            mean = np.asarray(c["true_return_mean"], np.float64)
            half = np.nan_to_num(np.asarray(c["true_return_ci95"], np.float64))
            epochs = np.arange(1, len(mean) + 1)
            color = f"C{i}"
            limits = None
            plots.band(ax, epochs, mean - half, mean + half, color, limits=limits)
            ax.plot(epochs, mean, color=color, linewidth=1.6, label=key.split("/", 1)[1])
            lows.append(np.nanmin(mean))
        ax.axhline(optimum[env], color="black", linestyle="--", linewidth=1.0,
                   label=f"optimum {optimum[env]:.2f}")
        ax.axhline(best_constant[env], color="gray", linestyle=":", linewidth=1.0,
                   label=f"best constant gain {best_constant[env]:.2f}")
        if lows:
            lo = max(min(lows), 3 * min(c["start_mean"] for k, c in curves.items()
                                        if k.startswith(env + "/")))
            ax.set_ylim(1.1 * lo, 0.0)
        ax.set_xlabel("epoch (ac: one training episode; a2c: one update from whole episodes)")
        ax.set_ylabel("exact J at sigma = 0 of the epoch's starting policy")
        ax.set_title(f"{env}: true_return, mean over seeds, 95% band", fontsize="medium")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small", loc="lower right")
    plots.save(fig, path)


__all__ = ["plot_cosine", "plot_bias", "plot_curves", "ENVS", "ESTIMATORS", "Q_MODES", "POLICIES", "DRAWS", "NS", "BUDGET_EPISODES",
           "BIAS_FLOORS", "CURVE_MODES", "CURVE_ENVS", "GAP_TARGET", "TARGETS",
           "CURVE_TRUTH_SAMPLES", "cell_config", "curve_config", "policy_at", "budgets",
           "cell_row", "curve_row", "best_per_budget", "answers", "answer_text", "cell_table",
           "smoke_text", "truth_md", "figure_name"]
