"""The text of `python -m jaxmvd.omission`'s OMISSION.md, its answers generated from the numbers
(`jaxmvd.omission_report.tabulate`'s rows): per value source what each estimator can do without
(`answers`, `answer_text`), which of those conclusions change with the value source
(`source_changes`, `source_text`), rollout against critic (`sources_text`), and the document
(`omission_md`). The functions named for one value source take its rows keyed (task, estimator,
ablation) (`omission_report.by_source`); the others take the study's rows, keyed (task,
estimator, ablation, q_source).
"""
from __future__ import annotations

import math

import numpy as np

from jaxmvd.omission_report import (ABLATIONS, ALPHA, ESTIMATORS, LAST_FRACTION, MIN_EPOCHS,
                                    NOT_APPLICABLE, PILOT_SEEDS, POWER, EFFECT_OF_INTEREST,
                                    Q_SOURCES, ROLLOUT_HORIZON, SMOKE_SEEDS, TECHNIQUE, TITLES,
                                    ablations_run, by_source, series, series_label, verdict)
from jaxmvd.stats import welch

# Why ROLLOUT_HORIZON (the figures are docs/truth/TRUTH.md's "cos @ B steps" columns, MVD)
HORIZON_TEXT = (
    f"MVD's branch horizon under \"rollout\" is H = {ROLLOUT_HORIZON}, the truth study's best "
    "per env step among the rollouts that go beyond the critic's one step "
    "([docs/truth/TRUTH.md](../truth/TRUTH.md), MVD's cosine with the exact gradient of the "
    "draws a budget of env steps buys): H = 5 beats rollout to the episode's end in 7 of its 8 "
    "env x policy x budget cells (e.g. lqr-4x2 initial policy, 30,000 steps: 0.964 against "
    "0.938; half-way, 3,000 steps: 0.683 against 0.499), the exception lqr-4x2 half-way at "
    "30,000 steps (0.819 against 0.887). H = 1 is the critic's own r + gamma V(s') (a2c's "
    "q_source \"critic\"), so it is not a second value source here. Caveat: that study draws "
    "gradients of the one-sample actor-critic (`algorithm=\"ac\"`) at two fixed policies of the "
    "LQRs, not a2c's training on these tasks; H = 5 is biased there on lqr-4x2 (4.0 and 9.1 noise "
    "floors), to the end is not but costs 3 times the env steps per draw.")


def _fmt(m, h):
    if not math.isfinite(m):
        return "n/a"
    return f"{m:.1f} ± {h:.1f}" if math.isfinite(h) else f"{m:.1f}"


def _what(ab: str) -> str:
    return "all off" if ab == "all off" else f"without *{TECHNIQUE[ab]}*"


def answers(rows: dict, tasks) -> dict:
    """Per estimator and ablation of one value source's rows: on which tasks it made no
    detectable difference, was worse or better (Holm-adjusted Welch tests against the full
    baseline), or supports no conclusion ("inconclusive": `omission_report.inconclusive`'s rule,
    a row's "inconclusive" reason); "na" where it has no row (not applicable or not run)."""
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


def _lists(a: dict, k: str, tasks) -> dict:
    """The answer's lists for estimator k: the ablations run (`keep`), those some task tells
    (`told`), those no telling task is worse without (`without`), worse somewhere (`needs`),
    inconclusive somewhere (`unknown`)."""
    keep = [ab for ab in list(ABLATIONS)[1:] if a[k, ab]["na"] != list(tasks)]
    told = [ab for ab in keep if a[k, ab]["same"] or a[k, ab]["worse"] or a[k, ab]["better"]]
    return dict(keep=keep, told=told, without=[ab for ab in told if not a[k, ab]["worse"]],
                needs=[ab for ab in told if a[k, ab]["worse"]],
                unknown=[ab for ab in keep if a[k, ab]["inconclusive"]])


def answer_text(rows: dict, tasks) -> str:
    """The answer per estimator, from one value source's rows. "Can do without" a technique
    only where some task tells (not inconclusive) and none is worse without it; the inconclusive
    tasks are listed apart."""
    a = answers(rows, tasks)
    lines = []
    for k in ESTIMATORS:
        ls = _lists(a, k, tasks)
        keep, told, unknown = ls["keep"], ls["told"], ls["unknown"]
        off = a[k, "all off"]
        off_run = off["na"] != list(tasks)
        why = ("" if not unknown and not off["inconclusive"] else
               " Inconclusive: " + "; ".join(
                   _what(ab) + " on " + ", ".join(f"{_names([t])} ({rows[t, k, ab]['inconclusive']})"
                                                  for t in a[k, ab]["inconclusive"])
                   for ab in unknown + ["all off"] * bool(off["inconclusive"]))
               + ".")
        if not keep and not off_run:
            lines.append(f"- **{k.upper()}**: none of the ablations run applies to it.")
            continue
        if not told:
            lines.append(f"- **{k.upper()}**: no conclusion, every comparison is inconclusive."
                         + why)
            continue
        all_off = ("" if not off_run else
                   f" With all of them off it is worse on {_names(off['worse'])}"
                   + (f" and better on {_names(off['better'])}" if off["better"] else "") + ".")
        lines.append(
            f"- **{k.upper()}** can do without "
            + (", ".join(f"*{TECHNIQUE[ab]}*" for ab in ls["without"]) if ls["without"]
               else "none of them")
            + " (no task worse at the Holm-adjusted 5% level"
            + (", of the tasks whose comparison is conclusive" if unknown else "") + "); "
            + ("it needs " + "; ".join(f"*{TECHNIQUE[ab]}* (worse without it on "
                                      f"{_names(a[k, ab]['worse'])})"
                                      for ab in ls["needs"]) if ls["needs"] else
               "removing none of them made any task worse")
            + "".join(f"; without *{TECHNIQUE[ab]}* it is better on {_names(a[k, ab]['better'])}"
                      for ab in keep if a[k, ab]["better"])
            + "." + all_off + why)
    return "\n".join(lines)


def _status(a: dict, k: str, ab: str, task: str) -> str:
    return next(word for word, where in a[k, ab].items() if task in where)


def source_changes(rows: dict, tasks, q: str = "rollout") -> dict:
    """Per estimator, each (ablation, task) comparison's status under "critic" and under q
    (`answers`' words): `changed` (both conclusive, different), `same` (both conclusive, the
    same), `untold` (inconclusive under one or both; no change is claimed), and the answer's
    lists under each (`critic`, `other`: `_lists`)."""
    ac, aq = answers(by_source(rows, "critic"), tasks), answers(by_source(rows, q), tasks)
    out = {}
    for k in ESTIMATORS:
        d = dict(changed=[], same=[], untold=[], critic=_lists(ac, k, tasks),
                 other=_lists(aq, k, tasks))
        for ab in list(ABLATIONS)[1:] + ["all off"]:
            for task in tasks:
                c, r = _status(ac, k, ab, task), _status(aq, k, ab, task)
                if "na" in (c, r):
                    continue
                kind = ("untold" if "inconclusive" in (c, r) else
                        "same" if c == r else "changed")
                d[kind].append((ab, task, c, r))
        out[k] = d
    return out


_WORD = {"worse": "worse", "better": "better", "same": "no detectable difference"}


def source_text(rows: dict, tasks, q: str = "rollout") -> str:
    """Which of the answer's conclusions change when the actor's Q comes from q instead of the
    critic, per estimator; a comparison inconclusive under either is listed apart, never as a
    change."""
    lines = []
    for k, d in source_changes(rows, tasks, q).items():
        n = len(d["changed"]) + len(d["same"])
        if d["changed"]:
            head = (f"{len(d['changed'])} of the {n} comparisons conclusive under both change: "
                    + "; ".join(f"{_what(ab)} on {_names([t])}: {_WORD[c]} with critic, "
                                f"{_WORD[r]} with {q}" for ab, t, c, r in d["changed"]))
        elif n:
            head = f"none of the {n} comparisons conclusive under both changes"
        else:
            head = "no comparison is conclusive under both, so none can be said to change"
        c, o = d["critic"], d["other"]
        lists = []
        for name, word in (("without", "can do without"), ("needs", "needs")):
            if c[name] != o[name]:
                lists.append(f"{word} " + (", ".join(f"*{TECHNIQUE[ab]}*" for ab in c[name])
                                           or "none") + " with critic, "
                             + (", ".join(f"*{TECHNIQUE[ab]}*" for ab in o[name]) or "none")
                             + f" with {q}")
        if not o["told"]:
            answer = f"with {q} its answer has no conclusion (every comparison inconclusive)"
        elif not lists:
            answer = "the lists of its answer are the same"
        else:
            answer = ("its answer's lists differ (each from the comparisons conclusive under its "
                      "value source): " + "; ".join(lists))
        untold = ""
        if d["untold"]:
            grouped = {}   # why -> {what: [tasks]}
            for ab, t, _, _ in d["untold"]:
                why = ", ".join(f"{src}: {w}" for src, w in (
                    ("critic", _why(rows, t, k, ab, "critic")), (q, _why(rows, t, k, ab, q))) if w)
                grouped.setdefault(why, {}).setdefault(_what(ab), []).append(t)
            untold = (f" Not comparable ({len(d['untold'])}, inconclusive under one or both): "
                      + "; ".join(", ".join(f"{what} on {_names(ts)}"
                                            for what, ts in whats.items()) + f" ({why})"
                                  for why, whats in grouped.items()) + ".")
        lines.append(f"- **{k.upper()}**, {q} against critic: {head}; {answer}." + untold)
    return "\n".join(lines)


def _why(rows, task, k, ab, q) -> str:
    return rows.get((task, k, ab, q), {}).get("inconclusive", "")


def sources_text(rows: dict, tasks, q: str = "rollout") -> str:
    """Each estimator's full baseline with q against the one with the critic, per task (Welch,
    Holm-adjusted in the study's family; `omission_report.inconclusive`'s rule)."""
    parts = []
    for k in ESTIMATORS:
        items = []
        for task in tasks:
            test = rows.get((task, k, "full", q), {}).get("vs_critic")
            if test is None:
                continue
            if test["inconclusive"]:
                items.append(f"{_names([task])} inconclusive ({test['inconclusive']}; Welch p = "
                             f"{test['p']:.2g})")
            elif not math.isfinite(test["p_holm"]) or test["p_holm"] >= ALPHA:
                items.append(f"{_names([task])} no detectable difference (Welch p = "
                             f"{test['p']:.2g}, Holm {test['p_holm']:.2g})")
            else:
                word = "better" if test["diff"] > 0 else "worse"
                items.append(f"{_names([task])} {q} {word} by {abs(test['diff']):.1f} (Welch p = "
                             f"{test['p']:.2g}, Holm {test['p_holm']:.2g})")
        if items:
            parts.append(f"**{k.upper()}**: " + "; ".join(items))
    return (f"Full baselines, {q} against critic at the same env-step budget (Welch, "
            "Holm-adjusted with the ablations): " + ". ".join(parts) + ".") if parts else ""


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


def _uncorrected(rows: dict, tasks, label: str = "") -> list:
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
                    items.append(f"{k.upper()}{label} {what} {word} on {_names([task])} "
                                 f"(p = {row['p']:.2g})")
    return items


def uncorrected_text(rows: dict, tasks, label: str = "") -> str:
    """The comparisons of one value source's rows with Welch p < ALPHA that the Holm adjustment
    does not keep (each estimator's name followed by `label`)."""
    return _tendencies(_uncorrected(rows, tasks, label))


def _tendencies(items: list) -> str:
    if not items:
        return "No other comparison had an uncorrected Welch p below 0.05."
    return ("Below 0.05 before the Holm adjustment only (tendencies, not findings): "
            + "; ".join(items) + ".")


def estimators_text(rows: dict, tasks, label: str = "") -> str:
    """The full MVD baseline against the full SF baseline per task of one value source's rows,
    at the same budget (Welch, uncorrected: one test per task, outside the ablations' family)."""
    parts = []
    for task in tasks:
        if (task, "mvd", "full") not in rows or (task, "sf", "full") not in rows:
            continue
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
    return (f"Full MVD against full SF{label} at the same env-step budget (Welch, one test per "
            "task): " + "; ".join(parts) + ".")


def _sources(rows: dict) -> list:
    return [q for q in Q_SOURCES if any(key[3] == q for key in rows)]


def omission_md(rows, tasks, pilot, chosen, seeds, budgets, total_wall, command,
                budget_scale: float = 1.0) -> str:
    """OMISSION.md from the study's rows (keyed (task, estimator, ablation, q_source)), the
    pilot ({(task, estimator, q_source): {lr: final return}}) and the chosen actor_lr."""
    smoke = [smoke_text(seeds, budget_scale), ""] if is_smoke(seeds, budget_scale) else []
    qs = _sources(rows)
    tests = sum("p" in row for row in rows.values()) + sum("vs_critic" in row
                                                           for row in rows.values())
    out = ["# Which variance reduction can MVD do without?", "",
           "The paper's Section 7 asks for \"an extensive study into what variance reduction "
           "techniques can be omitted while using MVD\". This is that study for a batched "
           "advantage actor-critic (`algorithm=\"a2c\"`, `Config.a2c`): each technique removed "
           "in turn from a tuned baseline, at a matched env-step budget (branch steps counted), "
           f"{seeds} seeds per cell, with the actor's Q from {' and from '.join(qs)} "
           "(`q_source`). Generated by "
           f"`{' '.join(command)}` in {total_wall / 60:.1f} min; every figure below is computed "
           "from summary.json's numbers.", "", "## Answer", "", *smoke]
    for q in qs:
        if len(qs) > 1:
            out += [f"### With q_source \"{q}\"", ""]
        out += [answer_text(by_source(rows, q), tasks), ""]
    for q in qs[1:]:
        out += [f"### What changes with the value source ({q} against critic)", "",
                source_text(rows, tasks, q), "", sources_text(rows, tasks, q), ""]
    if len(qs) > 1:
        out += ["### Rules and tendencies", ""]
    items = [item for q in qs for item in _uncorrected(
        by_source(rows, q), tasks, f" ({q})" if len(qs) > 1 else "")]
    for task in tasks:
        for k in ESTIMATORS:
            for q in qs[1:]:
                test = rows.get((task, k, "full", q), {}).get("vs_critic")
                if test and test["p"] < ALPHA <= test["p_holm"]:
                    items.append(f"{k.upper()} {q} {'better' if test['diff'] > 0 else 'worse'} "
                                 f"than critic on {_names([task])} (p = {test['p']:.2g})")
    out += [rule_text(), "", _tendencies(items), ""]
    for q in qs:
        out += [estimators_text(by_source(rows, q), tasks, f" ({q})" if len(qs) > 1 else ""),
                ""]
    out += ["Tests: Welch's t-test of each ablation's final return (mean training return over "
            f"the last {int(LAST_FRACTION * 100)}% of epochs, per seed) against its value "
            "source's full baseline, and of each full baseline with another value source "
            f"against the critic's, Holm-adjusted over all the study's {tests} comparisons; \"no "
            "detectable difference\" is not evidence of no difference.", ""]
    out += ["## Set-up", "", "| task | env steps per run | estimator | q_source | epochs | "
            "actor_lr |", "|---|---|---|---|---|---|"]
    for task in tasks:
        for k, q in series(rows, task):
            out.append(f"| {TITLES[task]} | {budgets[task]:,} | {k} | {q} | "
                       f"{rows[task, k, 'full', q]['epochs']} | {chosen[task, k, q]:g} |")
    lrs = next(iter(pilot.values()))
    out += ["", "Baseline (`Config.a2c`): 16 envs x 8 steps per update, an epoch = ceil(L / 8) "
            "updates, GAE(0.95), normalised advantages, Adam, sigma annealed 0.5 -> 0.1 per "
            "epoch; policy mean and critic: the paper's RBF features on Pendulum (9 per "
            "dimension, width 0.15) and MountainCar (15, width 0.1), critic step 1e-2; tanh MLPs "
            "(64, 64) on Reacher (critic step 1e-3); on the LQR a linear policy (its exact "
            "gradient) and an MLP critic.", "",
            "Value sources: *critic*: SF's weight is the GAE(0.95) advantage, MVD's branches are "
            "valued r + gamma V(s') with the learned critic after one step. *rollout* "
            "(`q_source=\"rollout\"`): SF's weight is the return to the rollout's end (GAE(1), "
            "the critic's bootstrap there only) minus V(s), at no extra env step, which is the "
            "actor's signal of the *no GAE* ablation (that one also trains the critic on GAE(1) "
            "targets); MVD's branches continue under the policy for H steps, the + and - branch "
            "of a coordinate with common random numbers, then the critic's bootstrap, costing "
            "1 + 2DH env steps per step (D actions) against 1 + 2D, so MVD rollout gets fewer "
            "epochs at the same budget. " + HORIZON_TEXT, "",
            ]
    if len(lrs) == 1:     # --pilot-lrs gave one value: no pilot was run
        out += [f"The actor's step size is {next(iter(lrs)):g} everywhere (`--pilot-lrs` gave "
                "one value: no pilot was run)."]
    else:
        out += ["The actor's step size of each (task, estimator, q_source) is the pilot's best "
                "of " + ", ".join(f"{lr:g}" for lr in sorted({lr for row in pilot.values()
                                                              for lr in row}))
                + f" ({PILOT_SEEDS} seeds, another root key), kept for the ablations:", ""]
        out += ["| task | estimator | q_source | " + " | ".join(f"lr {lr:g}" for lr in lrs)
                + " |", "|---|---|---|" + "---|" * len(lrs)]
        for (task, k, q), row in pilot.items():
            out.append(f"| {TITLES[task]} | {k} | {q} | " + " | ".join(
                "n/a" if not math.isfinite(x) else f"{x:.1f}" for x in row.values()) + " |")
    for task in tasks:
        out += ["", f"## {TITLES[task]}", "", f"![ablations](fig_ablation_{task}.png)"]
        for q in qs:
            view = by_source(rows, q)
            out += ["", f"q_source \"{q}\":" if len(qs) > 1 else "",
                    "", "| removed | SF final return | SF against full | MVD final return | "
                    "MVD against full |", "|---|---|---|---|---|"]
            for ab in ablations_run(rows, task):
                cells = []
                for k in ESTIMATORS:
                    row = view.get((task, k, ab))
                    if row is None:
                        cells += ["n/a", NOT_APPLICABLE.get((ab, k), "n/a")]
                        continue
                    vs = "(baseline)" if ab == "full" else verdict(
                        row["diff"], row["p_holm"], row["p"], row.get("inconclusive", ""))
                    div = f" ({row['diverged']} diverged)" if row["diverged"] else ""
                    cells += [_fmt(row["final_mean"], row["final_ci95"]) + div, vs]
                out.append(f"| {ab} | " + " | ".join(cells) + " |")
        if task == "lqr":
            pairs = series(rows, "lqr")
            out += ["", "Cosine of each epoch's first update direction with the exact "
                    "gradient dJ/d(K, b) (mean over epochs, then over seeds, ± 95% CI):", "",
                    "![cosine](fig_lqr_cosine.png)", "",
                    "| removed | " + " | ".join(series_label(k, q) for k, q in pairs) + " |",
                    "|---|" + "---|" * len(pairs)]
            for ab in ablations_run(rows, "lqr"):
                cells = []
                for k, q in pairs:
                    row = rows.get(("lqr", k, ab, q))
                    cells.append("n/a" if row is None or "cosine_mean" not in row else
                                 f"{row['cosine_mean']:.3f} ± {row['cosine_ci95']:.3f}")
                out.append(f"| {ab} | " + " | ".join(cells) + " |")
    out += ["", "## Learning curves of the baselines", "", "![curves](fig_curves.png)", "",
            "## Limits", "",
            ("- No tuned hyperparameter (the actor's step size given); " if len(lrs) == 1 else
             f"- One tuned hyperparameter (the actor's step size, from a {len(lrs)}-point pilot); ")
            + "the rest are common defaults, not tuned per task, estimator or value source.",
            "- Budgets are small (see the set-up table): the cells compare early learning, and a "
            "technique that matters only late in training is not seen; MVD with rollouts, whose "
            "branches cost env steps, gets the fewest epochs.",
            f"- {seeds} seeds per cell: only large effects are detectable, and the Holm "
            "adjustment over the whole study makes the tests conservative.",
            "- Under *critic* MVD's Q(s, a+-) = r+- + gamma V(s'+-) is as good as the learned "
            f"critic; under *rollout* only the bootstrap after H = {ROLLOUT_HORIZON} steps is. "
            "One branch horizon is studied; the truth study behind it measures gradients on the "
            "LQRs with the one-sample actor-critic, not these tasks' a2c training."]
    return "\n".join(out) + "\n"


__all__ = ["HORIZON_TEXT", "answers", "answer_text", "source_changes", "source_text",
           "sources_text", "rule_text", "is_smoke", "smoke_text", "uncorrected_text",
           "estimators_text", "omission_md"]
