"""`python -m jaxmvd.study`: the paper's two open questions (its Section 7), measured.

    python -m jaxmvd.study                      # writes docs/study/ (--out DIR to choose)
    python -m jaxmvd.study --seeds 2 --repeats 1 --epochs 20 --rbf-per-dim 5 --out /tmp/s  # quick

1. Learned sigma: can the policy's std be learned by the actor's own estimator (SF, MVD,
   pathwise: `gaussian_std_grad`) instead of the paper's hand-made schedule? Each estimator is
   trained with the paper's schedule and with sigma_schedule="learn" (sigma_init 0.5, floor
   sigma_final 0.1). sigma_lr is chosen per environment and estimator by a pilot: the grid
   `--pilot-lrs` with PILOT_SEEDS seeds x 1 repeat from a different root key (seed + PILOT_KEY),
   the best mean return of the last 100 epochs wins.
2. The switch: "start with a cheap, but high-variance SF, and then switch to MVD". SF -> MVD at
   epochs 100, 250, 400 (for other --epochs: 20%, 50%, 80% of them) against pure SF and pure MVD:
   final reward and CPU seconds per run.

Everything else is the paper preset (`Config.paper`), on Pendulum-v0 and MountainCarContinuous-v0,
10 seeds x 3 repeats x 500 epochs unless flags say otherwise. The folder (written whole or not at
all; `--replace` swaps an existing one) holds STUDY.md, the figures, summary.json (every cell's
`Result.summary()` and the pilot) and figures_data.npz (the per-epoch means and CIs drawn, and
each run's final reward). STUDY.md's answers are generated from these numbers.
"""
from __future__ import annotations

import math
import sys

from jaxmvd.cli import (UsageError, answer_usage_first, check_args, check_variance_probe,
                        command_parser)
from jaxmvd.labels import ENV_TITLES, PAPER_ENVS

ENVS = PAPER_ENVS
LEARN_ESTIMATORS = ("sf", "mvd", "pathwise")
SWITCH = ("sf", "mvd")
PAPER_SWITCH_EPOCHS = (100, 250, 400)
PILOT_LRS = (3e-5, 1e-4, 3e-4)
PILOT_SEEDS = 3
PILOT_KEY = 1000
LAST = 100
ALPHA = 0.05


def build_parser():
    parser = command_parser(
        "python -m jaxmvd.study",
        "Measure the paper's two open questions: learning the policy's std with the actor's "
        "estimator, and switching from SF to MVD during training. Paper preset otherwise.",
        "Writes STUDY.md, fig_learned_sigma_<env>.png, fig_switch_reward_vs_cpu.png, "
        "fig_switch_returns_<env>.png, summary.json and figures_data.npz. Exit status 2: usage "
        "error; 130: interrupted (nothing written).",
        "docs/study",
        exclude=("env", "estimator", "sigma_schedule", "sigma_lr", "switch_estimator",
                 "switch_epoch"))
    parser.add_argument("--pilot-lrs", default=",".join(map(str, PILOT_LRS)), metavar="X,X,...",
                        help="the sigma_lr grid of the pilot (default: %(default)s)")
    parser.add_argument("--replace", action="store_true",
                        help="replace the output folder if it exists (swapped in whole)")
    return parser


def switch_epochs(epochs: int) -> tuple:
    if epochs == 500:
        return PAPER_SWITCH_EPOCHS
    return tuple(sorted({min(max(round(epochs * f), 1), epochs - 1) for f in (0.2, 0.5, 0.8)}))


def _parse_lrs(text):
    try:
        lrs = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise UsageError("--pilot-lrs", f"{text!r} must be a comma list of numbers") from None
    if not lrs or any(not math.isfinite(x) or x < 0 for x in lrs):
        raise UsageError("--pilot-lrs", f"{text!r}: every sigma_lr must be a finite number >= 0")
    twice = next((x for i, x in enumerate(lrs) if x in lrs[:i]), None)
    if twice is not None:   # as a sweep's comma lists: the pilot would train it twice
        raise UsageError("--pilot-lrs", f"{text!r} lists the value {twice:g} twice")
    return lrs


def check_flags(args) -> None:
    """The checks of the flags alone (before JAX is imported): `check_args`, --pilot-lrs, and
    a variance probe for the figures of the learned sigma."""
    check_args(args)
    _parse_lrs(args.pilot_lrs)
    check_variance_probe(args, "the study's figures")


if __name__ == "__main__":   # a usage error is answered before the library (JAX) is imported
    answer_usage_first(build_parser, check_flags)

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from jaxmvd.cli import (check_config, check_out, interrupted_exit, make_config,  # noqa: E402
                        max_weight_bytes, shown_command, start_command, terminate_as_interrupt,
                        train_cells, usage_exit)
from jaxmvd.output import (device_info, machine_info, study_folder, versions,  # noqa: E402
                           write_json)
from jaxmvd.stats import final_units as stats_final_units  # noqa: E402
from jaxmvd.stats import welch  # noqa: E402


# ----------------------------------------------------------------------------------------------
# Numbers
# ----------------------------------------------------------------------------------------------
def final_units(result) -> np.ndarray:
    """The CI units of Result.summary() over the last LAST epochs (`jaxmvd.stats.final_units`)."""
    return stats_final_units(result, LAST)


def compare(a, b) -> dict:
    """a minus b in final reward, with Welch's two-sided t-test over the seed units."""
    return welch(final_units(a), final_units(b))


def _verdict(c: dict, better="higher", what="") -> str:
    if not math.isfinite(c["p"]):
        return "too few seeds to tell"
    if c["p"] >= ALPHA:
        return f"no detectable difference (Welch p = {c['p']:.2f})"
    word = "higher" if c["diff"] > 0 else "lower"
    return f"{word} by {abs(c['diff']):.1f} (Welch p = {c['p']:.3f})"


def _r(s) -> str:
    return "n/a" if s["reward_mean"] is None or not math.isfinite(s["reward_mean"]) else \
        f"{s['reward_mean']:.1f} ± {s['reward_ci95']:.1f}"


def cpu_per_run(result) -> float:
    return result.timings["cpu_seconds"] / result.config.num_runs


# ----------------------------------------------------------------------------------------------
# Figures
# ----------------------------------------------------------------------------------------------
def _lines_legend(ax):
    """The panel's legend in the study's smaller type (its entries and title as drawn)."""
    legend = ax.get_legend()
    if legend is not None:
        for text in [*legend.get_texts(), legend.get_title()]:
            text.set_fontsize("x-small")


def plot_learned(env, fixed, learned, path):
    """2 x 2: returns, sigma per epoch, variance of dJ/dmu and of dJ/dsigma; schedule solid,
    learned dashed, one colour per estimator."""
    from jaxmvd import plots
    plt = plots.plt
    both = [r for k in LEARN_ESTIMATORS for r in (fixed[k], learned[k])]
    fig, axes = plt.subplots(2, 2, figsize=(2 * plots.FIGSIZE[0], 2 * plots.FIGSIZE[1]))
    title = plots.env_label(both[0].config.env)
    plots.draw_returns(both, axes[0, 0], title=f"{title}: training return")
    plots.draw_sigma(both, axes[0, 1], title=f"{title}: σ at the start of each epoch")
    plots.draw_log_variance(both, axes[1, 0], "grad_variance",
                            title=f"{title}: variance of the dJ/dμ estimator")
    plots.draw_log_variance([learned[k] for k in LEARN_ESTIMATORS], axes[1, 1],
                            "sigma_grad_variance", title=f"{title}: variance of the dJ/dσ "
                                                         "estimator (learned σ)")
    for ax in axes.ravel():
        _lines_legend(ax)
    fig.suptitle(f"Learned σ (dashed) against the paper's schedule (solid); "
                 f"{plots.runs_text(both[0].config)} per cell", fontsize="medium")
    plots.save(fig, path)


def plot_switch_returns(env, cells, path):
    """Pure SF and pure MVD with their bands; each switch as a line from its switch epoch on
    (before it, it is SF's run: the same key, the same estimator), so that five overlapping
    bands do not hide one another; the table has every cell's interval."""
    from jaxmvd import plots
    fig, ax = plots.plt.subplots(figsize=plots.FIGSIZE)
    pure = [cells[0], cells[-1]]
    plots.draw_returns(pure, ax, title=f"{plots.env_label(cells[0].config.env)}: SF → MVD "
                                       f"switches\n{plots.runs_text(cells[0].config)}")
    title = ax.get_legend().get_title().get_text()
    for i, r in enumerate(cells[1:-1], start=1):   # the colours of the reward-vs-CPU figure
        mean, _ = plots.mean_ci_per_epoch(r.returns, r.diverged_epoch < 0)
        line = plots.centred_mean(mean, plots.smoothing_window(len(mean)))
        start = r.config.switch_epoch
        epochs = np.arange(1, len(mean) + 1)
        color = plots.color(r.config.cell_name, i)
        ax.plot(epochs[start:], line[start:], color=color, linewidth=1.5,
                label=plots.result_label(r))
        ax.axvline(start + 0.5, color=color, linewidth=0.8, linestyle=":")
    ax.legend(fontsize="x-small", loc="lower right", title_fontsize="x-small",
              title=title + "\nswitches: from their switch epoch (dotted) on; before it, SF")
    plots.save(fig, path)


def plot_reward_vs_cpu(switch_cells: dict, path):
    """One panel per environment: final reward ± 95% CI against CPU seconds per run."""
    from jaxmvd import plots
    plt = plots.plt
    fig, axes = plt.subplots(1, len(switch_cells), figsize=(2 * plots.FIGSIZE[0], plots.FIGSIZE[1]))
    for ax, (env, cells) in zip(np.atleast_1d(axes), switch_cells.items()):
        points = [(cpu_per_run(r), {k: math.nan if v is None else v
                                    for k, v in r.summary().items()
                                    if k in ("reward_mean", "reward_ci95")}) for r in cells]
        limits = plots.robust_limits([s["reward_mean"] for _, s in points],
                                      [s["reward_ci95"] for _, s in points])
        if limits is not None:
            ax.set_ylim(limits)
        for i, (r, (cpu, s)) in enumerate(zip(cells, points)):
            # a bar wider than the axis is cut at it, marked with its value (plots' helper)
            plots.draw_clipped_errorbar(ax, [cpu], [s["reward_mean"]], [s["reward_ci95"]],
                                        *ax.get_ylim(), color=plots.color(r.config.cell_name, i),
                                        capsize=4, markersize=6, label=plots.result_label(r))
        ax.autoscale(axis="x")
        ax.margins(x=0.1)
        # points only: the cells are different configurations, not samples of one curve
        ax.set_title(f"{plots.env_label(cells[0].config.env)}: final reward against CPU time",
                     fontsize="medium")
        ax.set_xlabel("CPU seconds per run (training, compilation excluded)")
        ax.set_ylabel(f"reward (mean of last {LAST} epochs) ± 95% CI")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small", loc="best")
    plots.save(fig, path)


def figures_data(cells: dict) -> dict:
    """What the figures draw, per cell key "env/name": per-epoch mean and 95% half-width of the
    returns, sigma and log10 variances, each seed's final reward, CPU s per run."""
    from jaxmvd.plots import mean_ci_per_epoch
    out = {}
    for key, r in cells.items():
        ok = r.diverged_epoch < 0
        with np.errstate(divide="ignore", invalid="ignore"):   # a variance of 0 is drawn as a gap
            series = dict(returns=r.returns, sigma=r.sigma,
                          log10_grad_variance=np.where(r.grad_variance > 0, np.log10(
                              r.grad_variance.astype(np.float64)), np.nan))
            if r.sigma_grad_variance is not None:
                series["log10_sigma_grad_variance"] = np.where(
                    r.sigma_grad_variance > 0,
                    np.log10(r.sigma_grad_variance.astype(np.float64)), np.nan)
        for name, values in series.items():
            mean, half = mean_ci_per_epoch(values, ok)
            out[f"{key}/{name}_mean"], out[f"{key}/{name}_ci95"] = mean, half
        out[f"{key}/final_reward_per_seed"] = final_units(r)
        out[f"{key}/cpu_seconds_per_run"] = np.array(cpu_per_run(r))
    return out


# ----------------------------------------------------------------------------------------------
# STUDY.md
# ----------------------------------------------------------------------------------------------
def answer_learned(fixed: dict, learned: dict) -> str:
    """Question 1's paragraph, from the numbers."""
    parts, wins, losses, ties = [], 0, 0, 0
    for env in fixed:
        clauses = []
        for k in LEARN_ESTIMATORS:
            c = compare(learned[env][k], fixed[env][k])
            sl, sf = learned[env][k].summary(), fixed[env][k].summary()
            if math.isfinite(c["p"]) and c["p"] < ALPHA:
                wins, losses = wins + (c["diff"] > 0), losses + (c["diff"] < 0)
            else:
                ties += 1
            clauses.append(f"{k.upper() if k != 'pathwise' else 'pathwise'} {_r(sl)} against "
                           f"{_r(sf)} ({_verdict(c)}; σ ends at "
                           f"{sl['sigma_last_epoch_mean']:.3g})")
        parts.append(f"On {ENV_TITLES[env]}, learned σ gave " + "; ".join(clauses) + ".")
    ratios = []
    for env in learned:
        v = {k: learned[env][k].summary()["sigma_grad_variance_median"] for k in LEARN_ESTIMATORS}
        ratios.append(f"{ENV_TITLES[env]}: SF {v['sf']:.3g}, MVD {v['mvd']:.3g}, pathwise "
                      f"{v['pathwise']:.3g}")
    n = wins + losses + ties
    counts = (f"better than the paper's schedule in {wins} of the {n} cells, worse in {losses}, "
              f"indistinguishable in {ties} (Welch's t-test over seeds, α = {ALPHA})")
    if wins and not losses:
        head = f"Yes: learning σ with the actor's own estimator was {counts}."
    elif losses and not wins:
        head = (f"Not with these settings: learning σ with the actor's own estimator was "
                f"{counts}.")
    elif wins and losses:
        head = f"It depends on the cell: learning σ with the actor's own estimator was {counts}."
    else:
        head = (f"σ can be learned without loss but without gain: learning σ with the actor's "
                f"own estimator was {counts}.")
    sf_over_mvd = [learned[env]["sf"].summary()["sigma_grad_variance_median"]
                   / learned[env]["mvd"].summary()["sigma_grad_variance_median"]
                   for env in learned]
    tail = ("The median variance of the dJ/dσ estimate at the epoch's first state was "
            + "; ".join(ratios) + " (SF over MVD: "
            + ", ".join(f"{x:.3g}x on {ENV_TITLES[env]}" for x, env in zip(sf_over_mvd, learned))
            + ").")
    return " ".join([head, *parts, tail])


def answer_switch(switch_cells: dict) -> str:
    parts = []
    for env, cells in switch_cells.items():
        pure_sf, pure_mvd, switches = cells[0], cells[-1], cells[1:-1]
        cpu_sf, cpu_mvd = cpu_per_run(pure_sf), cpu_per_run(pure_mvd)
        text = [f"On {ENV_TITLES[env]}, pure SF reached {_r(pure_sf.summary())} in {cpu_sf:.2f} "
                f"CPU s per run and pure MVD {_r(pure_mvd.summary())} in {cpu_mvd:.2f} s"]
        good = []
        for r in switches:
            c = compare(r, pure_mvd)
            saving = 1 - cpu_per_run(r) / cpu_mvd
            cost = (f"{saving:.0%} less CPU than pure MVD" if saving >= 0 else
                    f"{-saving:.0%} more CPU than pure MVD")
            text.append(f"switching at epoch {r.config.switch_epoch} gave {_r(r.summary())} for "
                        f"{cpu_per_run(r):.2f} s ({cost}; reward against pure MVD: "
                        f"{_verdict(c)})")
            if not (math.isfinite(c["p"]) and c["p"] < ALPHA and c["diff"] < 0):
                good.append((cpu_per_run(r), r))
        if good:
            cpu, best = min(good, key=lambda x: x[0])
            saving = 1 - cpu / cpu_mvd
            verdict = (f"the cheapest switch whose reward is not significantly below pure MVD's "
                       f"is at epoch {best.config.switch_epoch}, at "
                       + (f"{saving:.0%} less" if saving >= 0 else f"{-saving:.0%} more")
                       + " CPU time than pure MVD")
        else:
            verdict = "every switch ends significantly below pure MVD"
        c_sm = compare(pure_mvd, pure_sf)
        parts.append("; ".join(text) + f". Pure MVD against pure SF: {_verdict(c_sm)}; "
                     f"{verdict}.")
    return " ".join(parts)


def study_md(*, fixed, learned, switch_cells, pilot, chosen, total_wall, command, epochs_info):
    m, v, d = machine_info(), versions(), device_info()
    first = next(iter(fixed.values()))["sf"].config
    lines = ["# The paper's open questions, measured", "",
             f"Command: `{' '.join(command)}`  ",
             f"Settings: the paper preset (`Config.paper`) otherwise, {epochs_info}; the whole "
             f"study took {total_wall:.0f} s of wall time, pilot and compilation included, on "
             f"{m['cpu_model']} ({m['usable_cpus']} usable CPUs, {d['count']} {d['platform']} "
             f"device(s)), jax {v['jax']}, jaxmvd {v['jaxmvd']}.", "",
             "Rewards are the mean training return of the last "
             f"{min(LAST, first.epochs)} epochs, ± the 95% Student-t interval over seeds (each "
             "seed's repeats averaged); \"significant\" is Welch's t-test over the same seed "
             f"means at α = {ALPHA}. CPU s per run: the process CPU time of a cell's training "
             "(all runs in one vectorised computation; compilation excluded) divided by its runs.",
             "", "## Answers", "",
             "**1. Can the policy's σ be learned by the actor's own gradient estimator instead of "
             "a hand-made schedule?** " + answer_learned(fixed, learned), "",
             "**2. Does starting with the cheap SF and switching to MVD pay (Section 7)?** "
             + answer_switch(switch_cells), "",
             "## 1. Learned σ", "",
             "σ starts at sigma_init = 0.5 and is kept at or above sigma_final = 0.1 (the floor); "
             "each step ascends log σ by sigma_lr σ times the estimator's dJ/dσ from the same "
             "Q-hat as the mean's update (`jaxmvd.estimators.gaussian_std_grad`). The schedule "
             "is the paper's: σ linear from 0.5 to 0.1.", "",
             f"Pilot (sigma_lr for each cell): {PILOT_SEEDS} seeds x 1 repeat x "
             f"{first.epochs} epochs from root key seed + {PILOT_KEY} (not the study's runs); "
             "mean return of the last epochs per sigma_lr, the best is used:", "",
             "| Environment | Estimator | " + " | ".join(f"sigma_lr {lr:g}" for lr in
                                                         next(iter(pilot.values()))) +
             " | chosen |", "|---|---|" + "---|" * (len(next(iter(pilot.values()))) + 1)]
    for (env, k), row in pilot.items():
        lines.append(f"| {ENV_TITLES[env]} | {k} | " + " | ".join(
            f"{x:.1f}" if math.isfinite(x) else "n/a" for x in row.values()) +
            f" | {chosen[env, k]:g} |")
    lines += ["", "| Environment | Estimator | Reward, schedule | Reward, learned σ | learned − "
              "schedule (Welch p) | σ at the last epoch | median Var dJ/dμ (schedule / learned) "
              "| median Var dJ/dσ | CPU s per run (schedule / learned) | Diverged (schedule / "
              "learned) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for env in fixed:
        for k in LEARN_ESTIMATORS:
            a, b = fixed[env][k], learned[env][k]
            sa, sb, c = a.summary(), b.summary(), compare(b, a)
            lines.append(
                f"| {ENV_TITLES[env]} | {k} | {_r(sa)} | {_r(sb)} | {c['diff']:+.1f} "
                f"({c['p']:.3f}) | {sb['sigma_last_epoch_mean']:.3g} ± "
                f"{sb['sigma_last_epoch_ci95']:.2g} | {sa['grad_variance_median']:.3g} / "
                f"{sb['grad_variance_median']:.3g} | {sb['sigma_grad_variance_median']:.3g} | "
                f"{cpu_per_run(a):.2f} / {cpu_per_run(b):.2f} | {len(sa['diverged_runs'])} / "
                f"{len(sb['diverged_runs'])} |")
    for env in fixed:
        lines += ["", f"![{ENV_TITLES[env]}: learned sigma](fig_learned_sigma_{env}.png)"]
    lines += ["", "## 2. SF → MVD", "",
              "| Environment | Cell | Reward ± 95% CI | CPU s per run | against pure MVD (Welch p) "
              "| Diverged |", "|---|---|---|---|---|---|"]
    for env, cells in switch_cells.items():
        for r in cells:
            s = r.summary()
            c = compare(r, cells[-1])
            vs = "—" if r is cells[-1] else f"{c['diff']:+.1f} ({c['p']:.3f})"
            lines.append(f"| {ENV_TITLES[env]} | {r.config.cell_name} | {_r(s)} | "
                         f"{cpu_per_run(r):.3f} | {vs} | {len(s['diverged_runs'])} |")
    lines += ["", "![Reward against CPU time](fig_switch_reward_vs_cpu.png)", ""]
    for env in switch_cells:
        lines += [f"![{ENV_TITLES[env]}: switch returns](fig_switch_returns_{env}.png)", ""]
    lines += ["## Data", "",
              "`summary.json`: every cell's `Result.summary()` (keys `<env>/<schedule|learned|"
              "switch>/<cell>`) and the pilot. `figures_data.npz`: for each cell the per-epoch "
              "mean and 95% half-width of returns, sigma and log10 variances drawn in the "
              "figures, each seed's final reward and the CPU seconds per run."]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------------------------
# main
# ----------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    args, prog = start_command(build_parser, argv)
    command = shown_command(prog, argv)
    try:
        check_flags(args)
        lrs = _parse_lrs(args.pilot_lrs)
        out = Path(args.out or "docs/study")
        if not args.replace:
            check_out(out)
        # each cell is the preset's config of its env and estimator, as `jaxmvd.run` makes it
        # (with --preset authors, MVD's branches step from s_{t+1}, SF's from s_t)
        cell = {(env, k): make_config(args, env=env, estimator=k)
                for env in ENVS for k in LEARN_ESTIMATORS}
        base = {env: cell[env, SWITCH[0]] for env in ENVS}
        for cfg in cell.values():
            check_config(cfg.replace(sigma_schedule="learn"), args)
        epochs = base[ENVS[0]].epochs
        if epochs < 2:
            raise UsageError("--epochs", f"epochs={epochs}: the switch needs at least 2")
        switches = switch_epochs(epochs)
    except UsageError as err:
        return usage_exit(prog, err)

    start = time.perf_counter()
    # The pilot's sigma_lr values and the switches' phases are the same programs as other cells
    # (only leaves differ): train's in-process cache compiles each once.
    try:
        with terminate_as_interrupt():
            pilot_keys = [(env, k, lr) for env in ENVS for k in LEARN_ESTIMATORS for lr in lrs]
            pilot_cfgs = [cell[env, k].replace(sigma_schedule="learn", sigma_lr=lr,
                                               num_seeds=PILOT_SEEDS, num_repeats=1)
                          for env, k, lr in pilot_keys]
            pilot_res = train_cells(pilot_cfgs, args.seed + PILOT_KEY, args.chunk_epochs,
                                    max_weight_bytes=max_weight_bytes(args),
                                    prefix=lambda i: f"[pilot {i + 1}/{len(pilot_cfgs)}] "
                                                     f"lr {pilot_keys[i][2]:g} ")
            pilot, chosen = {}, {}
            for (env, k, lr), r in zip(pilot_keys, pilot_res):
                pilot.setdefault((env, k), {})[lr] = r.summary()["reward_mean"]
            for key, row in pilot.items():
                finite = {lr: x for lr, x in row.items() if math.isfinite(x)}
                chosen[key] = max(finite, key=finite.get) if finite else lrs[0]

            cells = []   # (env, group, Config)
            for env in ENVS:
                for k in LEARN_ESTIMATORS:
                    cells.append((env, "schedule", cell[env, k]))
                    cells.append((env, "learned", cell[env, k].replace(
                        sigma_schedule="learn", sigma_lr=chosen[env, k])))
                for e in switches:
                    cells.append((env, "switch", base[env].replace(
                        estimator=SWITCH[0], switch_estimator=SWITCH[1], switch_epoch=e)))
            results = train_cells([c for *_, c in cells], args.seed, args.chunk_epochs,
                                  max_weight_bytes=max_weight_bytes(args),
                                  prefix=lambda i: f"[{i + 1}/{len(cells)}] "
                                                   f"{cells[i][1]} ")
            fixed = {env: {} for env in ENVS}
            learned = {env: {} for env in ENVS}
            switch_cells = {env: [] for env in ENVS}
            for (env, group, cfg), r in zip(cells, results):
                if group == "schedule":
                    fixed[env][cfg.estimator] = r
                elif group == "learned":
                    learned[env][cfg.estimator] = r
                else:
                    switch_cells[env].append(r)
            for env in ENVS:
                switch_cells[env] = ([fixed[env][SWITCH[0]]] + switch_cells[env]
                                     + [fixed[env][SWITCH[1]]])

            with study_folder(out, args.replace) as tmp:
                for env in ENVS:
                    plot_learned(env, fixed[env], learned[env],
                                 tmp / f"fig_learned_sigma_{env}.png")
                    plot_switch_returns(env, switch_cells[env],
                                        tmp / f"fig_switch_returns_{env}.png")
                plot_reward_vs_cpu(switch_cells, tmp / "fig_switch_reward_vs_cpu.png")
                keyed = {}
                for env in ENVS:
                    for k in LEARN_ESTIMATORS:
                        keyed[f"{env}/schedule/{k}"] = fixed[env][k]
                        keyed[f"{env}/learned/{k}"] = learned[env][k]
                    for r in switch_cells[env][1:-1]:
                        keyed[f"{env}/switch/{r.config.cell_name}"] = r
                np.savez_compressed(tmp / "figures_data.npz", **figures_data(keyed))
                write_json(tmp / "summary.json", dict(
                    cells={k: r.summary() for k, r in keyed.items()},
                    pilot={f"{env}/{k}": {f"{lr:g}": x for lr, x in row.items()}
                           for (env, k), row in pilot.items()},
                    chosen_sigma_lr={f"{env}/{k}": lr for (env, k), lr in chosen.items()},
                    command=command))
                first = base[ENVS[0]]
                info = (f"{first.num_seeds} seeds x {first.num_repeats} repeats x {epochs} epochs"
                        f" per cell, root seed {args.seed}")
                (tmp / "STUDY.md").write_text(study_md(
                    fixed=fixed, learned=learned, switch_cells=switch_cells, pilot=pilot,
                    chosen=chosen, total_wall=time.perf_counter() - start, command=command,
                    epochs_info=info))
    except KeyboardInterrupt as err:
        return interrupted_exit(prog, err)

    md = (out / "STUDY.md").read_text()
    print(md.split("## 1. Learned")[0].rstrip())
    print(f"\nresults: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
