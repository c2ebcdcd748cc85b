"""`python -m jaxmvd.reproduce`: the paper's Table 2 and Figures 1-4 in one folder, both
variance probes, and (with --fidelity) every preset against the paper, with the gaps explained.

    python -m jaxmvd.reproduce                  # 4 cells x 10 seeds x 3 repeats x 500 epochs, twice
    python -m jaxmvd.reproduce --fidelity       # + every preset x root keys seed, seed+1, seed+2
    python -m jaxmvd.reproduce --seeds 2 --repeats 1 --epochs 3 --rbf-per-dim 5   # a quick check

Trains Pendulum-v0 and MountainCarContinuous-v0 with SF and MVD (the paper preset, overridden by
any Config flag of `python -m jaxmvd.run`), each once more with the other variance probe (the
probe changes only what is logged, never the training), and writes, atomically
(`jaxmvd.output`):

- REPRODUCTION.md: our Table 2 beside the paper's, the variance by epoch range under both
  probes, with --fidelity the fidelity table (every preset of `jaxmvd.fidelity`, pooled over three
  root keys), a "what explains each gap" section generated from these numbers, the machine;
- fig1_pendulum_returns.png, fig2_pendulum_grad_variance.png, fig3_mountaincar_returns.png,
  fig4_mountaincar_grad_variance.png (SF and MVD overlaid, 95% CI bands, variance on a log axis);
  fig2_pendulum_grad_variance_probes.png, fig4_mountaincar_grad_variance_probes.png (both
  probes of both estimators on one axis, the mixed probe dashed);
- summary.json: {"<env>/<estimator>": summary, with the paper's numbers}, "variance_by_range",
  and with --fidelity "fidelity";
- pendulum/ and mountaincar/: each a complete `jaxmvd.run` output folder of the two estimators.
"""
from __future__ import annotations

import sys

from jaxmvd.cli import (Parser, UsageError, answer_usage_first, check_args, check_variance_probe,
                        command_parser)

FIDELITY_KEYS = 3


def build_parser() -> Parser:
    parser = command_parser(
        "python -m jaxmvd.reproduce",
        "Reproduce the paper's Table 2 and Figures 1-4: Pendulum and MountainCar, "
        "SF and MVD, with the paper preset (each flag below overrides it).",
        "Writes REPRODUCTION.md, fig1..fig4 PNGs (and Figures 2 and 4 with both probes), "
        "summary.json and one jaxmvd.run folder per environment. Exit status 1: the "
        "processes of a multi-process launch did not meet; 2: usage error; 130: interrupted "
        "(nothing written).",
        "runs/reproduce-<time>", exclude=("env", "estimator"))
    parser.add_argument("--fidelity", action="store_true",
                        help=f"also train every preset of jaxmvd.fidelity on {FIDELITY_KEYS} root "
                             "keys (--seed and the next ones, 30 seeds pooled) and write the "
                             "fidelity table (each preset trained on each key: the longest run)")
    return parser


def check_flags(args) -> None:
    """The checks of the flags alone (before JAX is imported): `check_args`, --fidelity's keys
    within 2**32, and a variance probe for Figures 2 and 4."""
    check_args(args)
    if args.fidelity and args.seed + FIDELITY_KEYS > 2**32:
        raise UsageError("--seed", f"seed={args.seed}: --fidelity uses seed to seed+"
                                   f"{FIDELITY_KEYS - 1}, which must be < 2**32")
    check_variance_probe(args, "Figures 2 and 4")


if __name__ == "__main__":   # a usage error is answered before the library (JAX) is imported
    answer_usage_first(build_parser, check_flags)

import math  # noqa: E402
import shutil  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from jaxmvd import config  # noqa: E402
from jaxmvd.cli import (check_config, check_out, default_out, given_fields,  # noqa: E402
                        make_config, max_weight_bytes, run_command, start_command, train_cells,
                        usage_exit)
from jaxmvd.config import Config  # noqa: E402
from jaxmvd.estimators import MVD_KINDS, mvd_constant  # noqa: E402
from jaxmvd.fidelity import (PAPER_ROUNDING, PAPER_TABLE2, PAPER_VARIANCE, PRESETS,  # noqa: E402
                             inside, pooled_reward, range_labels, training_equivalent,
                             variance_by_range)
from jaxmvd.labels import (ENV_TITLES, PAPER_ENVS, env_label, estimator_label,  # noqa: E402
                           plural, runs_text)
from jaxmvd.output import device_info, machine_info, versions, write_json, write_run  # noqa: E402
from jaxmvd.stats import t_ci95  # noqa: E402

ENVS = PAPER_ENVS
PAPER_ESTIMATORS = ("sf", "mvd")
PAPER_MACHINE = "Intel Core i7-5600U (2 cores, 4 threads; a Dell Latitude E7450 laptop)"
PAPER_EPOCHS = 500
FIGURES = {"pendulum": ("fig1_pendulum_returns.png", "fig2_pendulum_grad_variance.png"),
           "mountaincar": ("fig3_mountaincar_returns.png", "fig4_mountaincar_grad_variance.png")}
PROBE_FIGURES = {"pendulum": "fig2_pendulum_grad_variance_probes.png",
                 "mountaincar": "fig4_mountaincar_grad_variance_probes.png"}
PROBE_WORDS = {"frozen": "frozen (the paper's description)",
               "mixed": "mixed (the authors' code)"}
OTHER_PROBE = {"frozen": "mixed", "mixed": "frozen"}
PRESET_NAMES = {"paper": "the paper preset `Config.paper`",
                "authors": "the authors' public code `Config.authors_code` (--preset authors)",
                "none": "`Config()` (--preset none)"}


def _deviations(cfg: Config, env: str, preset: str = "paper") -> dict:
    """The fields of cfg that differ from its preset's config of the cell."""
    base = config.PRESETS[preset](env, cfg.estimator).to_dict()
    return {k: v for k, v in cfg.to_dict().items() if base[k] != v}


def _fmt(x, digits=0) -> str:
    return "n/a" if x is None or x != x else f"{x:.{digits}f}"


def _sci(x) -> str:
    """A variance as 1.2e+03 -> '1.2e3'."""
    if x is None or x != x:
        return "n/a"
    if x == 0:
        return "0"
    mant, exp = f"{x:.1e}".split("e")
    return f"{mant}e{int(exp)}"


def _fold(x) -> str:
    """A ratio as it is read: 4.5 -> '4.5', 1020 -> '1000', 6210 -> '6200' (two significant
    digits, never '1e+03')."""
    if x is None or x != x or math.isinf(x):
        return "n/a"
    return f"{x:.2g}" if x < 100 else f"{float(f'{x:.2g}'):.0f}"


def _where(mean, p_mean, p_ci) -> str:
    """'inside the paper's interval (... widened by 0.5 for its rounding: -210.5 to -177.5)'
    or 'outside the paper's interval': the widening is said wherever it is used."""
    if not inside(mean, p_mean, p_ci):
        return "outside the paper's interval"
    lo, hi = p_mean - p_ci - PAPER_ROUNDING, p_mean + p_ci + PAPER_ROUNDING
    return (f"inside the paper's interval ({p_mean} ± {p_ci} widened by {PAPER_ROUNDING} for "
            f"its rounding to whole numbers: {lo:g} to {hi:g})")


def _pm(stats, digits=1) -> str:
    return f"{_fmt(stats['reward_mean'], digits)} ± {_fmt(stats['reward_ci95'], digits)}"


def _signed(x, digits=1) -> str:
    text = f"{x:+.{digits}f}"
    return text[1:] if float(text) == 0 else text  # no "-0.0"


def _cell_name(cell) -> str:
    return f"{ENV_TITLES[cell[0]]} {cell[1].upper()}"


# ----------------------------------------------------------------------------------------------
# What is computed from the Results
# ----------------------------------------------------------------------------------------------
def variance_table(probes: dict) -> dict:
    """{cell: {probe: [median variance per epoch range]}}."""
    return {cell: {probe: variance_by_range([r]) for probe, r in pair.items()}
            for cell, pair in probes.items()}


def fidelity_table(fid_results: dict) -> dict:
    """{cell: {preset name: pooled_reward(...) plus 'inside' and 'same_as'}} from
    {cell: {preset name: [Results over the root keys]}}; a preset that trains exactly like an
    earlier one of the same cell is noted as `same_as` it."""
    table = {}
    for cell, by_preset in fid_results.items():
        p_mean, p_ci, _ = PAPER_TABLE2[cell]
        rows, seen = {}, {}
        for name, results in by_preset.items():
            stats = pooled_reward(results)
            stats["inside"] = inside(stats["reward_mean"], p_mean, p_ci)
            twin = tuple(training_equivalent(r.config) for r in results[:1])
            stats["same_as"] = seen.get(twin)
            seen.setdefault(twin, name)
            rows[name] = stats
        table[cell] = rows
    return table


def _paired(a: dict, b: dict):
    """(mean, 95% half-width) of a - b over the units both share (same root keys and seeds)."""
    mean, half = t_ci95(np.asarray(a["unit_values"]) - np.asarray(b["unit_values"]))
    return float(mean), float(half)


def _move(a, b) -> str:
    mean, half = _paired(a, b)
    verdict = "beyond noise" if abs(mean) > half else "within noise"
    return f"{_signed(mean)} ± {_fmt(half, 1)} ({verdict})"


def _label(name) -> str:
    return next(p.label for p in PRESETS if p.name == name)


# How a table cell names the preset whose training it shares.
SHORT = {"text": "`Config()`", "paper": "`Config.paper`", "authors": "`Config.authors_code`"}


def explain(cells: dict, variances: dict, fidelity, epochs: int) -> list:
    """The "what explains each gap" lines, every number taken from the measured ones."""
    lines = []
    paper_c = Config.paper().mvd_constant
    for cell, result in cells.items():
        p_mean, p_ci, _ = PAPER_TABLE2[cell]
        head = f"- **{_cell_name(cell)}** (paper {p_mean} ± {p_ci}): "
        if fidelity is None:
            s = result.summary()
            where = _where(s["reward_mean"], p_mean, p_ci)
            lines.append(head + f"ours {_pm(s)} (one root key), {where}, "
                         f"{_signed(s['reward_mean'] - p_mean)} from its centre. Run with "
                         "`--fidelity` to attribute the gap to the presets' differences.")
            continue
        rows = fidelity[cell]
        paper = rows["paper"]
        where = _where(paper["reward_mean"], p_mean, p_ci)
        text = (f"`Config.paper` gives {_pm(paper)} ({plural(paper['units'], 'seed')} over "
                f"{plural(paper['keys'], 'root key')}), {where}.")
        if cell[1] in MVD_KINDS:
            text += (f" Applying c moves it by {_move(rows['paper+c'], rows['paper-c'])}"
                     f"; branching from s_(t+1) (slip 1) moves it by "
                     f"{_move(rows['authors+c'], rows['paper+c'])} with c and "
                     f"{_move(rows['authors'], rows['paper-c'])} without.")
        text += (f" The paper's text (`Config()`) differs from `Config.paper` by "
                 f"{_move(rows['text'], paper)}.")
        ins = [n for n, r in rows.items() if r["inside"] and not r["same_as"]]
        best = min((n for n in rows if not rows[n]["same_as"]),
                   key=lambda n: abs(rows[n]["reward_mean"] - p_mean))
        if ins:
            text += " Inside the paper's interval: " + "; ".join(
                f"{_label(n)} {_pm(rows[n])}" for n in ins) + "."
            text += f" Nearest the paper's figure: {_label(best)}."
        else:
            edge = abs(rows[best]["reward_mean"] - p_mean) - p_ci
            text += (f" No preset is inside; the closest is {_label(best)}, {_pm(rows[best])}, "
                     f"{edge:.1f} beyond the interval's edge.")
            if cell[0] == "mountaincar":
                text += (" The authors published no MountainCar code, so this residue cannot be "
                         "traced to a line of theirs; their runs may differ in a way no preset "
                         "here expresses.")
        lines.append(head + text)

    if fidelity is not None:
        both = [n for n in fidelity[("pendulum", "sf")]          # MVD twins listed once
                if fidelity[("pendulum", "sf")][n]["inside"]
                and fidelity[("pendulum", "mvd")][n]["inside"]
                and not fidelity[("pendulum", "mvd")][n]["same_as"]]
        if both:
            lines.append("- **Pendulum SF and MVD inside at once:** " + "; ".join(
                f"{_label(n)} (SF {_pm(fidelity[('pendulum', 'sf')][n])}, MVD "
                f"{_pm(fidelity[('pendulum', 'mvd')][n])})" for n in both) + ".")
        else:
            lines.append("- **Pendulum SF and MVD inside at once:** no preset.")
        c_rows = {on: fidelity[("pendulum", "mvd")]["paper+c" if on else "paper-c"]
                  for on in (True, False)}
        lines.append(f"- **`Config.paper` {'applies' if paper_c else 'leaves out'} c**: "
                     f"Pendulum MVD is {_pm(c_rows[True])} with c and {_pm(c_rows[False])} "
                     f"without (paper {PAPER_TABLE2[('pendulum', 'mvd')][0]} ± "
                     f"{PAPER_TABLE2[('pendulum', 'mvd')][1]}); Algorithm 2 writes c, the public "
                     "code leaves it out.")

    labels = range_labels(epochs)
    for cell, by_probe in variances.items():
        level, words = PAPER_VARIANCE[cell]
        frozen, mixed = by_probe.get("frozen"), by_probe.get("mixed")
        if frozen is None or mixed is None:
            continue
        text = (f"- **{_cell_name(cell)} gradient variance** (paper: {words}): median by epochs "
                f"{' / '.join(labels)}: frozen probe {' / '.join(map(_sci, frozen))}, mixed probe "
                f"{' / '.join(map(_sci, mixed))}.")
        dist = {p: abs(math.log10(v[-1] / level)) if v[-1] > 0 else math.inf
                for p, v in by_probe.items()}
        closer = min(dist, key=dist.get)
        text += (f" At the end the {closer} probe is nearer the paper's {_sci(level)} "
                 f"({dist[closer]:.1f} decades from it, the other "
                 f"{dist[OTHER_PROBE[closer]]:.1f}).")
        trend = {p: v[-1] / v[0] for p, v in by_probe.items() if v[0] > 0}
        if len(trend) == 2:
            text += " From the first range to the last the variance " + " and ".join(
                f"{'rises' if t > 1 else 'falls'} {_fold(max(t, 1 / t))}-fold under the {p} probe"
                for p, t in trend.items()) + "."
        if cell[1] == "sf" and frozen[-1] > 0:
            text += (f" The mixed probe's TD error compares V and r of unrelated states, which "
                     f"multiplies the SF variance by {mixed[-1] / frozen[-1]:.0f} at the end.")
        cfg = cells[cell].config
        if cell[1] in MVD_KINDS and cfg.mvd_constant:
            c_lo, c_hi = (mvd_constant(s) ** 2 for s in (cfg.sigma_init, cfg.sigma_final))
            text += (f" With c the logged MVD estimate is c (Q+ - Q-), whose variance is c^2 = "
                     f"{c_lo:.2f} (sigma {cfg.sigma_init}) to {c_hi:.1f} (sigma "
                     f"{cfg.sigma_final}) times that of Q+ - Q-, which the authors logged.")
        lines.append(text)
    return lines


# ----------------------------------------------------------------------------------------------
# REPRODUCTION.md
# ----------------------------------------------------------------------------------------------
def reproduction_md(cells: dict, *, seed: int, command: list, total_wall: float,
                    preset: str = "paper", probes=None, fidelity=None) -> str:
    """REPRODUCTION.md: cells maps (env, estimator) -> Result; probes (env, estimator) ->
    {probe: Result}; fidelity: `fidelity_table`'s output or None."""
    first = next(iter(cells.values())).config
    epochs = first.epochs
    machine, vers, dev = machine_info(), versions(), device_info()
    deviations = {f"{env}/{kind}": _deviations(r.config, env, preset)
                  for (env, kind), r in cells.items()}
    changed = sorted({k for d in deviations.values() for k in d})

    lines = ["# Reproduction of Table 2 and Figures 1-4", ""]
    lines += [f"Command: `{' '.join(command)}`  ", f"Date: {time.strftime('%Y-%m-%d %H:%M:%S')}  ",
              f"Settings: {PRESET_NAMES[preset]}, root seed {seed}, {runs_text(first)} per cell."]
    if changed:
        shown = ", ".join(f"{k}={next(d[k] for d in deviations.values() if k in d)!r}"
                          for k in changed)
        lines += ["", f"**Changed from the preset: {shown}. These numbers are a quick check, "
                      "not comparable to the paper's.**"]
    lines += ["", "## Table 2", "",
              f"| Environment | Gradient | Reward ± 95% CI (ours) | Reward ± 95% CI (paper) "
              f"| CPU s per run of {epochs} epochs (ours) "
              f"| CPU s per run of {PAPER_EPOCHS} epochs (paper) | Wall s, cell (ours) "
              f"| Compile s (ours) | Diverged runs |",
              "|---|---|---|---|---|---|---|---|---|"]
    for (env, kind), r in cells.items():
        s = r.summary()
        p_mean, p_ci, p_cpu = PAPER_TABLE2[(env, kind)]
        cpu_per_run = s["cpu_seconds"] / s["num_runs"]
        lines.append(
            f"| {ENV_TITLES[env]} | {kind.upper()} | {_fmt(s['reward_mean'])} ± "
            f"{_fmt(s['reward_ci95'])} | {p_mean} ± {p_ci} | {_fmt(cpu_per_run, 2)} | {p_cpu} "
            f"| {_fmt(s['wall_seconds'], 1)} | {_fmt(s['compile_seconds'], 1)} "
            f"| {len(s['diverged_runs'])}/{s['num_runs']} |")
    lines += [
        "",
        f"Reward: the mean training-episode return over the last {min(100, epochs)} epochs of "
        f"each run; each seed's repeats are averaged and the 95% interval is Student-t over the "
        f"{first.num_seeds} seeds (the paper's \"10 runs\"). Diverged runs are left out.  ",
        "Environments: " + "; ".join(
            f"{ENV_TITLES[env]} = {env_label(r.config.env)}, "
            f"{r.env_info['episode_length']} steps per episode"
            for (env, kind), r in cells.items() if kind == PAPER_ESTIMATORS[0]) + ".  ",
        "CPU s per run: the process CPU time of the cell (all runs trained as one vectorised, "
        "jitted computation, compilation excluded) divided by its number of runs; the paper "
        "timed one run after another. Wall s: the cell's training time, compilation excluded. "
        f"Everything this command trained took {total_wall:.0f} s of wall time, compilation "
        "included.",
    ]

    if probes:
        labels = range_labels(epochs)
        variances = variance_table(probes)
        lines += ["", "## Gradient variance under both probes", "",
                  "| Environment | Gradient | Probe | " + " | ".join(
                      f"median, epochs {lab}" for lab in labels) + " | Paper |",
                  "|---|---|---|" + "---|" * len(labels) + "---|"]
        for cell, by_probe in variances.items():
            for probe in ("frozen", "mixed"):
                if probe in by_probe:
                    lines.append(f"| {ENV_TITLES[cell[0]]} | {cell[1].upper()} | "
                                 f"{PROBE_WORDS[probe]} | "
                                 + " | ".join(_sci(v) for v in by_probe[probe])
                                 + f" | {PAPER_VARIANCE[cell][1]} |")
        lines += ["", "The variance of the cell's "
                  f"{first.grad_variance_samples} estimates of dJ/dmu at each epoch's start, "
                  "nothing updated, with ddof=1 under both probes (the authors' np.var has "
                  f"ddof=0: {(first.grad_variance_samples - 1) / first.grad_variance_samples:.1f}"
                  " times ours); the median over the runs and epochs of each range, root seed "
                  f"{seed}. Frozen: mu, V(s) and the env step all at the epoch's first state. "
                  "Mixed: mu and V(s) at the epoch's first state, the env stepped from the "
                  "previous episode's last state. Both probes see the same training."]

    if fidelity:
        cells_order = list(fidelity)
        lines += ["", "## Fidelity: every preset against the paper", "",
                  "| Preset | " + " | ".join(_cell_name(c) for c in cells_order) + " |",
                  "|---|" + "---|" * len(cells_order),
                  "| paper's Table 2 | " + " | ".join(
                      f"{PAPER_TABLE2[c][0]} ± {PAPER_TABLE2[c][1]}" for c in cells_order) + " |"]
        paper_c = Config.paper().mvd_constant
        for p in PRESETS:
            label = p.label
            if p.name == ("paper+c" if paper_c else "paper-c"):
                label += " (= `Config.paper`)"
            row = []
            for c in cells_order:
                stats = fidelity[c][p.name]
                if stats["same_as"] and p.mvd_only and c[1] not in MVD_KINDS:
                    base = p.name.replace("+c", "").replace("-c", "")
                    row.append(f"= {SHORT[base]}: no c in SF")
                elif stats["same_as"] and c[1] not in MVD_KINDS:
                    row.append(f"{_pm(stats)} (the training of {SHORT[stats['same_as']]})")
                else:
                    row.append(_pm(stats) + (" **inside**" if stats["inside"] else ""))
            lines.append(f"| {label} | " + " | ".join(row) + " |")
        any_cell = fidelity[cells_order[0]]["paper"]
        lines += ["", f"Each cell: {plural(any_cell['units'], 'seed')} "
                  f"({plural(any_cell['keys'], 'root key')} from {seed} x "
                  f"{plural(first.num_seeds, 'seed')}, each seed's "
                  f"{plural(first.num_repeats, 'repeat')} averaged), the mean of the last "
                  f"{min(100, epochs)} epochs ± the Student-t 95% interval over them. "
                  f"**inside**: within the paper's interval, widened by {PAPER_ROUNDING} for its "
                  "rounding to whole numbers. c = 1/(sqrt(2 pi) sigma) enters only the MVD "
                  "update; the probe changes only what is logged, so rows that train alike "
                  "say so instead of repeating. `Config()`: Algorithm 2 as written (Pendulum-v1, "
                  "V(s') bootstrapped at the time limit, actor before critic, c). "
                  "`Config.authors_code`: the public code, with its two slips (branches from "
                  "s_(t+1), the mixed probe) and without c; on MountainCar, for which no code "
                  "is public, the same switches by analogy."]

    if probes:
        lines += ["", "## What explains each gap", ""]
        lines += explain(cells, variance_table(probes), fidelity, epochs)

    lines += [
        "",
        "## Machines", "",
        f"- Ours: {machine['cpu_model']}, {machine['cpu_count']} logical CPUs "
        f"({machine['usable_cpus']} usable by this process), {machine['platform']}, "
        f"Python {machine['python']}, jax {vers['jax']}, jaxlib {vers['jaxlib']}, "
        f"jaxmvd {vers['jaxmvd']}, {dev['count']} {dev['platform']} device(s), the runs "
        f"sharded over them.",
        f"- Paper: {PAPER_MACHINE}.",
        "",
        "## Figures", "",
    ]
    captions = {"pendulum": ("Figure 1: epoch reward, Pendulum", "Figure 2: variance of the "
                             "gradient estimator, Pendulum"),
                "mountaincar": ("Figure 3: epoch reward, MountainCar", "Figure 4: variance of "
                                "the gradient estimator, MountainCar")}
    for env, names in FIGURES.items():
        for caption, name in zip(captions[env], names):
            lines += [f"### {caption}", "", f"![{caption}]({name})", ""]
        if probes:
            caption = (f"{captions[env][1]}, both probes (solid: frozen, the paper's "
                       "description; dashed: mixed, the authors' code)")
            lines += [f"### {caption}", "", f"![{caption}]({PROBE_FIGURES[env]})", ""]
    lines += ["The per-environment folders (`pendulum/`, `mountaincar/`) hold each cell's "
              "config.json, results.npz and summary.json (see `jaxmvd.output`)."]
    return "\n".join(lines) + "\n"


def write_reproduction(folder, cells: dict, *, seed: int, command: list, total_wall: float,
                       preset: str = "paper", probes=None, fid_results=None) -> None:
    """Fill `folder`: one jaxmvd.run folder per environment, the figures, the tables."""
    from jaxmvd.plots import plot_grad_variance  # matplotlib, only where it draws

    folder = Path(folder)
    summaries = {}
    for env, (returns_png, variance_png) in FIGURES.items():
        results = [cells[(env, kind)] for kind in PAPER_ESTIMATORS]
        write_run(folder / env, results, seed=seed, command=command)
        shutil.copyfile(folder / env / "returns.png", folder / returns_png)
        shutil.copyfile(folder / env / "grad_variance.png", folder / variance_png)
        for r in results:
            mean, ci, cpu = PAPER_TABLE2[(env, r.config.estimator)]
            summaries[f"{env}/{r.config.estimator}"] = dict(
                r.summary(), paper=dict(reward_mean=mean, reward_ci95=ci,
                                        cpu_seconds_per_run_500_epochs=cpu))
        if probes:
            pairs = [(kind, probe, probes[(env, kind)][probe]) for kind in PAPER_ESTIMATORS
                     for probe in ("frozen", "mixed")]
            first = pairs[0][2].config
            plot_grad_variance([r for *_, r in pairs], folder / PROBE_FIGURES[env],
                               labels=[f"{estimator_label(k)}, {p} probe" for k, p, _ in pairs],
                               title=f"{env_label(first.env)}: gradient-estimator variance, "
                                     f"frozen and mixed probes\n{runs_text(first)}")
    fidelity = fidelity_table(fid_results) if fid_results else None
    first = next(iter(cells.values())).config
    if probes:
        summaries["variance_by_range"] = {
            f"{env}/{kind}": dict(epochs=range_labels(first.epochs), **by_probe)
            for (env, kind), by_probe in variance_table(probes).items()}
    if fidelity:
        summaries["fidelity"] = {
            f"{env}/{kind}": {name: {k: v for k, v in stats.items() if k != "unit_values"}
                              for name, stats in rows.items()}
            for (env, kind), rows in fidelity.items()}
    write_json(folder / "summary.json", summaries)
    (folder / "REPRODUCTION.md").write_text(
        reproduction_md(cells, seed=seed, command=command, total_wall=total_wall,
                        preset=preset, probes=probes, fidelity=fidelity))


# ----------------------------------------------------------------------------------------------
# What is trained
# ----------------------------------------------------------------------------------------------
def plan(args, cells: list) -> tuple:
    """(jobs, wanted): the unique (Config, root key, label) to train, and where each table
    finds its Results: ('table', cell), ('probe', cell, probe), ('fidelity', cell, preset,
    key) -> (Config, key). A fidelity preset that trains exactly like a job already planned
    (same training, only the probe or, for SF, c differing) reuses it for its reward."""
    jobs, wanted, by_training = [], {}, {}

    def add(cfg, key, label, exact=True):
        twin = (training_equivalent(cfg), key)
        if (cfg, key) in {(c, k) for c, k, _ in jobs}:
            return cfg, key
        if not exact and twin in by_training:
            return by_training[twin]
        jobs.append((cfg, key, label))
        by_training.setdefault(twin, (cfg, key))
        return cfg, key

    for env, kind in cells:
        cfg = make_config(args, env=env, estimator=kind)
        wanted[("table", (env, kind))] = add(cfg, args.seed, "")
        wanted[("probe", (env, kind), cfg.probe)] = (cfg, args.seed)
    for env, kind in cells:
        cfg, _ = wanted[("table", (env, kind))]
        other = cfg.replace(probe=OTHER_PROBE[cfg.probe])
        wanted[("probe", (env, kind), other.probe)] = add(other, args.seed,
                                                          f"{other.probe} probe: ")
    if args.fidelity:
        given = given_fields(args, exclude=("env", "estimator"))
        for env, kind in cells:
            for p in PRESETS:
                cfg = p.make(env, kind, **given)
                for key in range(args.seed, args.seed + FIDELITY_KEYS):
                    wanted[("fidelity", (env, kind), p.name, key)] = add(
                        cfg, key, f"fidelity {p.name}, key {key}: ", exact=False)
    return jobs, wanted


def main(argv=None) -> int:
    args, prog = start_command(build_parser, argv)
    command = prog.split() + list(sys.argv[1:] if argv is None else argv)
    cells = [(env, kind) for env in ENVS for kind in PAPER_ESTIMATORS]
    try:
        check_flags(args)
        jobs, wanted = plan(args, cells)
        for cfg, _, _ in jobs:
            check_config(cfg, args)
        out = check_out(args.out or default_out("reproduce"))
    except UsageError as err:
        return usage_exit(prog, err)

    start = time.perf_counter()

    def work():
        done = {}
        for n, (cfg, key, label) in enumerate(jobs):
            done[(cfg, key)] = train_cells(
                [cfg], key, args.chunk_epochs, max_weight_bytes=max_weight_bytes(args),
                prefix=lambda i, n=n, label=label: f"[{n + 1}/{len(jobs)}] {label}")[0]
        table = {cell: done[wanted[("table", cell)]] for cell in cells}
        probes = {cell: {p: done[wanted[("probe", cell, p)]] for p in ("frozen", "mixed")}
                  for cell in cells}
        fid = None
        if args.fidelity:
            keys = range(args.seed, args.seed + FIDELITY_KEYS)
            fid = {cell: {p.name: [done[wanted[("fidelity", cell, p.name, k)]]
                                   for k in keys] for p in PRESETS} for cell in cells}
        return table, probes, fid

    def write(folder, result):
        table, probes, fid = result
        write_reproduction(folder, table, seed=args.seed, command=command,
                           total_wall=time.perf_counter() - start, preset=args.preset,
                           probes=probes, fid_results=fid)

    status, _, main_process = run_command(args, prog, out, work, write)
    if status is not None:
        return status
    if not main_process:
        return 0

    print((out / "REPRODUCTION.md").read_text().split("## Machines")[0].rstrip())
    print(f"\nresults: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
