"""`python -m jaxmvd.omission`: which variance reduction can MVD do without? (the paper's Section 7)

    python -m jaxmvd.omission                        # writes docs/omission/ (--out DIR to choose)
    python -m jaxmvd.omission --tasks lqr --seeds 3 --budget-scale 0.1 --out /tmp/o   # quick
    python -m jaxmvd.omission --q-sources critic --ablations "no GAE,all off" ...       # fewer cells

The batched advantage actor-critic (`Config.a2c`, `jaxmvd.algorithms.a2c`) with SF or MVD, on Pendulum-v1,
MountainCarContinuous-v0, gymnax's Reacher-misc (2 actions; needs the `envs` extra) and the 4-D
LQR (2 actions, linear policy, exact gradient). From a tuned baseline ("full": 16 envs x 8 steps,
GAE(0.95), normalised advantages, SF's baseline V(s), MVD's common-random-number coupling, sigma
annealed 0.5 -> 0.1), each technique is removed in turn, then all of them at once:

    no baseline       SF: "sf-nobaseline" (weights G_t instead of A_t). MVD has none to remove.
    no GAE            gae_lambda = 1: returns to the rollout's end instead of GAE(0.95)
    no normalisation  normalize_advantage = False
    no coupling       MVD: "mvd-uncoupled" (W' independent of W). SF has none.
    one env           num_envs = 1 (the same env-step budget in 16 times as many, smaller updates)
    no annealing      sigma_final = sigma_init: sigma fixed at 0.5
    all off           every applicable one of the above

Each of these is run with each value source (`--q-sources`, `omission_report.Q_SOURCES`): the
actor's Q from the learned critic ("critic": SF's GAE advantage, MVD's branches r + gamma V(s'))
and from rollouts ("rollout": SF's return to the rollout's end, MVD's branches continued for
ROLLOUT_HORIZON = 5 steps under the policy, then the critic's bootstrap); each rollout full
baseline is compared with the critic's too, in the same Holm family, and the answer says which
conclusions change with the value source (`omission_text.source_text`).

Every cell of a task has the same budget of env steps per run, the branches' steps included
(`jaxmvd.algorithms.a2c.epochs_for_budget`: MVD, which steps 1 + 2D envs per step, gets 1/(1 + 2D)
of SF's updates, and 1/(1 + 2DH) with rollouts of H steps). The actor's step size of each
estimator, value source and task is chosen by a pilot on the full baseline (`--pilot-lrs`, PILOT_SEEDS seeds from root key seed + PILOT_KEY; best final return),
then kept for its ablations. The final return of a run is the mean training return over the
last LAST_FRACTION of its epochs; each ablation is compared with its full baseline by Welch's
t-test over the seeds, and the p-values are Holm-adjusted over the whole study (the answers use
the adjusted ones). A comparison from a cell under MIN_EPOCHS epochs, or with no difference
found and a minimal detectable effect (`mde`) above EFFECT_OF_INTEREST of the baseline's |return|,
is "inconclusive" (`inconclusive`), never "can do without"; a run with --budget-scale < 1 or
fewer than SMOKE_SEEDS seeds says it is a smoke test. On the LQR, each cell's cosine between the
epoch's first update direction and the exact gradient (`Result.grad_cosine`) is reported too.

The folder (written whole or not at all; `--replace` swaps an existing one) holds OMISSION.md
(its answers are generated from the numbers), summary.json (every cell's `Result.summary()`,
final returns, tests, the pilot) and the figures. `--ablations` runs a subset of the ablations
(the full baseline always) and `--q-sources` a subset of the value sources, for quick runs.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from jaxmvd.cli import (Parser, UsageError, add_compile_cache_flag, answer_usage_first,
                        comma_list, parse_float, parse_int)
# the study's definitions, numbers, figures and text (importable from here too)
from jaxmvd.omission_report import (RBF, TASKS, TITLES, ESTIMATORS, ABLATIONS, NOT_APPLICABLE,
                                    TECHNIQUE, Q_SOURCES, ROLLOUT_HORIZON, PILOT_LRS, PILOT_SEEDS,
                                    PILOT_KEY, LAST_FRACTION, ALPHA, MIN_EPOCHS, POWER,
                                    EFFECT_OF_INTEREST, SMOKE_SEEDS, value_source, by_source,
                                    last_epochs, final_units, holm, mde, inconclusive, verdict,
                                    mean_ci, cosine_units, tabulate, plot_ablations, plot_cosines,
                                    plot_curves)
from jaxmvd.omission_text import (answers, answer_text, source_changes, source_text,
                                  sources_text, rule_text, is_smoke, smoke_text, uncorrected_text,
                                  estimators_text, omission_md)

# the ablations --ablations may name (the full baseline is always run)
REMOVABLE = tuple(list(ABLATIONS)[1:] + ["all off"])


def build_parser():
    parser = Parser(
        prog="python -m jaxmvd.omission", allow_abbrev=False,
        description="The paper's first open question: which variance-reduction techniques can "
        "MVD do without? A batched actor-critic with SF or MVD, each technique removed in turn "
        "at a matched env-step budget.",
        epilog="Writes OMISSION.md, summary.json and figures. Exit status 2: usage error; 130: "
        "interrupted (nothing written).")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output folder, which must not exist unless --replace "
                             "(default: docs/omission)")
    add_compile_cache_flag(parser)
    parser.add_argument("--tasks", default=",".join(TASKS), metavar="TASK[,TASK...]",
                        help=f"comma list of tasks ({', '.join(TASKS)}; default: all)")
    parser.add_argument("--seeds", type=parse_int, default=10, metavar="N",
                        help="seeds per cell (default: 10)")
    parser.add_argument("--seed", type=parse_int, default=0, help="root seed (default: 0)")
    parser.add_argument("--budget-scale", type=parse_float, default=1.0, metavar="X",
                        help="multiply every task's env-step budget by X (default: 1; "
                             "budgets: " + ", ".join(f"{t} {b:,}" for t, (_, _, b)
                                                     in TASKS.items()) + ")")
    parser.add_argument("--pilot-lrs", default=",".join(f"{x:g}" for x in PILOT_LRS),
                        metavar="LR[,LR...]", help="the pilot's actor_lr grid (default: "
                        f"{','.join(f'{x:g}' for x in PILOT_LRS)})")
    parser.add_argument("--q-sources", default=",".join(Q_SOURCES), metavar="Q[,Q...]",
                        help=f"comma list of value sources ({', '.join(Q_SOURCES)}; default: "
                             "all)")
    parser.add_argument("--ablations", default=",".join(REMOVABLE), metavar="NAME[,NAME...]",
                        help=f"comma list of ablations beside the full baseline "
                             f"({', '.join(REMOVABLE)}; default: all)")
    parser.add_argument("--replace", action="store_true",
                        help="replace an existing output folder (else it is an error)")
    # one jitted chunk per cell: a ragged last chunk would compile a second program
    parser.add_argument("--chunk-epochs", type=parse_int, default=10**9,
                        help=argparse.SUPPRESS)
    return parser


def _parse_list(text, flag, parse):
    """A flag's comma list (`cli.comma_list`: no empty item, no value twice), each item parsed
    by `parse`, as a tuple; a UsageError naming the flag otherwise."""
    try:
        return comma_list(parse)(str(text))
    except (argparse.ArgumentTypeError, ValueError) as err:
        raise UsageError(flag, str(err)) from None


def _task(text):
    if text not in TASKS:
        raise argparse.ArgumentTypeError(f"{text!r} is unknown; allowed: {', '.join(TASKS)}")
    return text


def _q_source(text):
    if text not in Q_SOURCES:
        raise argparse.ArgumentTypeError(f"{text!r} is unknown; allowed: {', '.join(Q_SOURCES)}")
    return text


def _ablation(text):
    if text not in REMOVABLE:
        raise argparse.ArgumentTypeError(f"{text!r} is unknown; allowed: {', '.join(REMOVABLE)}")
    return text


def _positive_lr(text):
    x = parse_float(text)
    if not math.isfinite(x) or x <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite actor_lr > 0")
    return x


def check_flags(args) -> None:
    """The checks of the flags alone, before JAX is imported (main checks the tasks' envs and
    cells after)."""
    _parse_list(args.tasks, "--tasks", _task)
    _parse_list(args.pilot_lrs, "--pilot-lrs", _positive_lr)
    _parse_list(args.q_sources, "--q-sources", _q_source)
    _parse_list(args.ablations, "--ablations", _ablation)
    if args.seeds < 2:
        raise UsageError("--seeds", f"seeds={args.seeds}: Welch's test needs at least 2")
    if not math.isfinite(args.budget_scale) or args.budget_scale <= 0:
        raise UsageError("--budget-scale", f"budget_scale={args.budget_scale} must be > 0")
    if not 0 <= args.seed < 2**32:
        raise UsageError("--seed", f"seed={args.seed} must be an integer in [0, 2**32)")


if __name__ == "__main__":   # a usage error is answered before the library (JAX) is imported
    answer_usage_first(build_parser, check_flags)

import jax  # noqa: E402

import envs  # noqa: E402
from jaxmvd.algorithms.a2c import epochs_for_budget  # noqa: E402
from jaxmvd.cli import (check_out, interrupted_exit, shown_command, start_command,  # noqa: E402
                        terminate_as_interrupt, train_cells, usage_exit)
from jaxmvd.config import Config  # noqa: E402
from jaxmvd.output import study_folder, write_json  # noqa: E402
from jaxmvd.sweeps import sweep  # noqa: E402
from jaxmvd.trainer import check  # noqa: E402


# ----------------------------------------------------------------------------------------------
# Cells
# ----------------------------------------------------------------------------------------------
def base_config(task: str, estimator: str, seeds: int, q: str = "critic") -> Config:
    """The full baseline of `estimator` on `task` with the actor's Q from `q`."""
    env, overrides, _ = TASKS[task]
    return Config.a2c(env, estimator, num_seeds=seeds, num_repeats=1, **overrides,
                      **value_source(q, estimator))


def ablated(cfg: Config, ablation: str, estimator: str):
    """cfg with `ablation` removed (None where it does not apply to the estimator)."""
    if ablation == "all off":
        changes = {}
        for name, per in ABLATIONS.items():
            if name != "full" and per[estimator] is not None:
                changes.update(per[estimator])
        return cfg.replace(**changes)
    changes = ABLATIONS[ablation][estimator]
    return None if changes is None else cfg.replace(**changes)


def with_budget(cfg: Config, env, budget: int) -> Config:
    return cfg.replace(epochs=epochs_for_budget(cfg, env, budget))


# ----------------------------------------------------------------------------------------------
# main
# ----------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    args, prog = start_command(build_parser, argv)
    command = shown_command(prog, argv)
    try:
        check_flags(args)
        tasks = _parse_list(args.tasks, "--tasks", _task)
        lrs = _parse_list(args.pilot_lrs, "--pilot-lrs", _positive_lr)
        qs = _parse_list(args.q_sources, "--q-sources", _q_source)
        qs = tuple(q for q in Q_SOURCES if q in qs)
        removed = set(_parse_list(args.ablations, "--ablations", _ablation))
        out = Path(args.out or "docs/omission")
        if not args.replace:
            check_out(out)
        env_of, budgets = {}, {}
        for task in tasks:
            name, _, budget = TASKS[task]
            try:
                env_of[task] = envs.make(name)
            except ImportError as err:
                raise UsageError("--tasks", f"task {task!r} ({name}): {err}") from None
            budgets[task] = max(1, int(round(budget * args.budget_scale)))
        cells = {}   # (task, estimator, ablation, q_source) -> Config
        for task in tasks:
            for q in qs:
                for k in ESTIMATORS:
                    full = base_config(task, k, args.seeds, q)
                    for ab in ["full"] + [ab for ab in REMOVABLE if ab in removed]:
                        cfg = ablated(full, ab, k)
                        if cfg is not None:
                            cells[task, k, ab, q] = with_budget(cfg, env_of[task],
                                                                budgets[task])
        for cfg in cells.values():
            try:
                check(cfg)
            except ValueError as err:
                raise UsageError("--tasks", str(err)) from None
    except UsageError as err:
        return usage_exit(prog, err)

    start = time.perf_counter()
    try:
        with terminate_as_interrupt():
            # Pilot: each estimator's actor_lr on each task's full baseline per value source,
            # the lr grid as one sweep (one computation: the lrs are lanes beside the seeds).
            pilot, chosen = {}, {}
            pilot_keys = [(task, k, q) for task in tasks for q in qs for k in ESTIMATORS]
            for i, (task, k, q) in enumerate(pilot_keys):
                if len(lrs) == 1:   # one step size given: nothing to choose, no pilot run
                    pilot[task, k, q] = {lrs[0]: math.nan}
                    continue
                cfg = cells[task, k, "full", q].replace(num_seeds=PILOT_SEEDS)
                print(f"[pilot {i + 1}/{len(pilot_keys)}] {task} {k} {q}: actor_lr "
                      f"{', '.join(f'{lr:g}' for lr in lrs)} x {PILOT_SEEDS} seeds x "
                      f"{cfg.epochs} epochs", file=sys.stderr, flush=True)
                grid = sweep(cfg, jax.random.key(args.seed + PILOT_KEY), actor_lr=list(lrs),
                             chunk_epochs=args.chunk_epochs)
                pilot[task, k, q] = {lr: mean_ci(final_units(grid.point(actor_lr=lr)))[0]
                                  for lr in lrs}
            for key, row in pilot.items():
                finite = {lr: x for lr, x in row.items() if math.isfinite(x)}
                chosen[key] = max(finite, key=finite.get) if finite else lrs[0]
            keys = list(cells)
            cfgs = [cells[key].replace(actor_lr=chosen[key[0], key[1], key[3]]) for key in keys]
            res = train_cells(cfgs, args.seed, args.chunk_epochs,
                              prefix=lambda i: f"[{i + 1}/{len(keys)}] {keys[i][3]} "
                                               f"{keys[i][2]} ")
            results = dict(zip(keys, res))
            rows = tabulate(results)

            with study_folder(out, args.replace) as tmp:
                for task in tasks:
                    plot_ablations(task, rows, tmp / f"fig_ablation_{task}.png")
                if "lqr" in tasks:
                    plot_cosines(rows, tmp / "fig_lqr_cosine.png")
                plot_curves(results, tasks, tmp / "fig_curves.png")
                total = time.perf_counter() - start
                write_json(tmp / "summary.json", dict(
                    cells={"/".join(key): dict(rows[key], summary=results[key].summary())
                           for key in keys},
                    answers={f"{q}/{k}/{ab}": v for q in qs for (k, ab), v in
                             answers(by_source(rows, q), tasks).items()},
                    source_changes={f"{q}/{k}": v for q in qs[1:] for k, v in
                                    source_changes(rows, tasks, q).items()},
                    pilot={"/".join(key): {f"{lr:g}": x for lr, x in row.items()}
                           for key, row in pilot.items()},
                    chosen_actor_lr={"/".join(key): lr for key, lr in chosen.items()},
                    q_sources=list(qs), rollout_horizon=ROLLOUT_HORIZON,
                    budgets=budgets, seeds=args.seeds, root_seed=args.seed,
                    total_wall_seconds=total, command=command))
                (tmp / "OMISSION.md").write_text(omission_md(
                    rows, tasks, pilot, chosen, args.seeds, budgets, total, command,
                    budget_scale=args.budget_scale))
    except KeyboardInterrupt as err:
        return interrupted_exit(prog, err)

    md = (out / "OMISSION.md").read_text()
    print(md.split("## Set-up")[0].rstrip())   # the answer, a smoke test's line included
    print(f"\nresults: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
