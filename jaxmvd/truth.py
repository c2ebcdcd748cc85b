"""`python -m jaxmvd.truth`: which estimator, with which Q, is best per env step? (issue 25)

    python -m jaxmvd.truth                     # the study: writes docs/truth/ (--out DIR)
    python -m jaxmvd.truth --quick --out /tmp/t   # a smoke test of the command (about a minute)

On lqr-1d and lqr-4x2, every estimator (sf, sf-nobaseline, mvd, mvd-uncoupled, pathwise) with
every value source (`jaxmvd.truth_report.Q_MODES`: the learned critic, linear, MLP, quadratic,
quadratic with the time left; rollouts with branch horizon 1, 5 and to the episode's end; the
exact Q), at the initial policy and half-way to the best constant gain (`POLICIES`): --draws
draws of the policy gradient (`jaxmvd.gradient_study.gradient_draws`) against the exact one:
bias with its noise floor, tr Cov, the cosine of the mean of 1, 10, 100, 1000 draws and at
budgets of env steps, env steps per draw. A combination the library refuses is skipped, its
one-line reason written down. Then learning curves of the exact J (`true_return`) on lqr-4x2
(`CURVE_MODES`, `Config.lqr`, --seeds x --epochs) against the optimum.

The folder (written whole or not at all; --replace swaps an existing one) holds TRUTH.md (its
answers generated from the numbers), summary.json (every cell's diagnostics, the curves, the
answers, the settings, the wall time and the machine's load) and the figures.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import os
import sys
import time
from pathlib import Path

from jaxmvd import truth_report as tr
from jaxmvd.cli import (Parser, UsageError, add_compile_cache_flag, answer_usage_first,
                        comma_list, parse_int)

# --quick: one env, two estimators, three value sources (one combination refused), few draws,
# a short critic fit and one short learning curve.
QUICK = dict(envs=("lqr-1d",), estimators=("sf", "mvd"),
             modes=("rollout H=5", "rollout to the end", "oracle"), draws=100, fit_epochs=10,
             curve_envs=("lqr-1d",), curve_modes=("MVD oracle",), seeds=2, epochs=10)


# Tasks run side by side: their compiles (most of the study's time) overlap on 2 cores.
WORKERS = 2


def build_parser():
    parser = Parser(
        prog="python -m jaxmvd.truth", allow_abbrev=False,
        description="Which estimator, with which Q, is best per env step? Every estimator with "
        "every value source at two policies of each LQR, against the exact gradient, and "
        "learning curves of the exact return.",
        epilog="Writes TRUTH.md, summary.json and figures. Exit status 2: usage error; 130: "
        "interrupted (nothing written).")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output folder, which must not exist unless --replace "
                             "(default: docs/truth)")
    parser.add_argument("--quick", action="store_true",
                        help="a smoke test of the command: lqr-1d, SF and MVD, three value "
                             f"sources, {QUICK['draws']} draws, a {QUICK['seeds']} seeds x "
                             f"{QUICK['epochs']} epochs curve (its numbers answer nothing)")
    parser.add_argument("--envs", default=None, metavar="ENV[,ENV...]",
                        help=f"comma list of {', '.join(tr.ENVS)} (default: both)")
    parser.add_argument("--draws", type=parse_int, default=None, metavar="N",
                        help=f"draws per cell (default: {tr.DRAWS})")
    parser.add_argument("--fit-epochs", type=parse_int, default=None, metavar="E",
                        help="episodes of critic-only learning before the draws, where a draw "
                             "reads the critic (default: jaxmvd.gradient_study.FIT_EPOCHS)")
    parser.add_argument("--seeds", type=parse_int, default=None, metavar="N",
                        help="seeds per learning curve (default: 5)")
    parser.add_argument("--epochs", type=parse_int, default=None, metavar="N",
                        help="epochs per learning curve (default: 200; 0: no curves)")
    parser.add_argument("--seed", type=parse_int, default=0,
                        help="root seed of the draws and the curves (default: 0)")
    parser.add_argument("--replace", action="store_true",
                        help="replace an existing output folder (else it is an error)")
    add_compile_cache_flag(parser)
    return parser


def _env_list(text):
    if text not in tr.ENVS:
        raise ValueError(f"{text!r} is unknown; allowed: {', '.join(tr.ENVS)}")
    return text


def plan(args, fit_epochs=None) -> dict:
    """The study's sizes from the flags (--quick's where it is given; fit_epochs: the default
    of --fit-epochs); UsageError if bad. It needs the flags alone (`check_flags`)."""
    p = dict(envs=tr.ENVS, estimators=tr.ESTIMATORS, modes=tuple(tr.Q_MODES), draws=tr.DRAWS,
             fit_epochs=fit_epochs, curve_envs=tr.CURVE_ENVS,
             curve_modes=tuple(tr.CURVE_MODES), seeds=5, epochs=200)
    if args.quick:
        p.update(QUICK)
    if args.envs is not None:
        try:
            p["envs"] = comma_list(_env_list)(args.envs)
        except (argparse.ArgumentTypeError, ValueError) as err:
            raise UsageError("--envs", str(err)) from None
        p["curve_envs"] = tuple(e for e in p["curve_envs"] if e in p["envs"]) or p["envs"][-1:]
    for flag, name, least in (("--draws", "draws", 2), ("--fit-epochs", "fit_epochs", 0),
                              ("--seeds", "seeds", 2), ("--epochs", "epochs", 0)):
        value = getattr(args, name)
        if value is not None:
            if value < least:
                raise UsageError(flag, f"{name}={value} must be >= {least}")
            p[name] = value
    if not 0 <= args.seed < 2**32:
        raise UsageError("--seed", f"seed={args.seed} must be an integer in [0, 2**32)")
    return p


def check_flags(args) -> None:
    """The checks of the flags alone, before JAX is imported."""
    plan(args)


if __name__ == "__main__":   # a usage error is answered before the library (JAX) is imported
    answer_usage_first(build_parser, check_flags)

import envs  # noqa: E402
from jaxmvd import backend, gradient_study  # noqa: E402
from jaxmvd.cli import (check_out, interrupted_exit, shown_command, start_command,  # noqa: E402
                        terminate_as_interrupt, usage_exit)
from jaxmvd.output import cpu_model, study_folder, write_json  # noqa: E402
from jaxmvd.trainer import train  # noqa: E402


def run_all(cells: dict, curve_cfgs: dict, env_of: dict, p: dict, seed: int):
    """(rows, curves): every cell's `gradient_draws` (both policies of an (env, estimator,
    mode) in one task: one compile) and every curve's `train`, WORKERS tasks at a time (the
    compiles overlap), the curves first (the longest)."""
    groups = {}
    for key in cells:
        groups.setdefault((key[0],) + key[2:], []).append(key)
    done, total, rows, curves = [0], len(groups) + len(curve_cfgs), {}, {}

    def note(what, text, t):
        done[0] += 1
        print(f"[{done[0]}/{total}] {what}: {text} ({time.perf_counter() - t:.1f}s)",
              file=sys.stderr, flush=True)

    def cell_task(keys):
        t = time.perf_counter()
        for key in keys:
            cfg, K, b, sigma = cells[key]
            draws = gradient_study.gradient_draws(cfg, K, b, sigma, n=p["draws"], key=seed,
                                                  fit_epochs=p["fit_epochs"])
            rows[key] = tr.cell_row(draws, env_of[key[0]])
        last = max(n for n in tr.NS if n <= p["draws"])
        note(" ".join((keys[0][0],) + keys[0][2:]), "cosine of the mean of "
             f"{last} draws " + ", ".join(f"{rows[k]['cosine_at'][str(last)]:.3f}" for k in keys)
             + "; bias " + ", ".join(f"{rows[k]['bias_floors']:.1f}" for k in keys)
             + " floors", t)

    def curve_task(key):
        t = time.perf_counter()
        cfg = curve_cfgs[key]
        result = train(cfg, seed)
        env = env_of[cfg.env]
        per_epoch = (int(result.env_steps[0, 0, 0]) if result.env_steps is not None
                     else gradient_study.env_steps_per_draw(cfg, env))   # ac: one episode
        curves[key] = tr.curve_row(result, gradient_study.final_returns(result, env),
                                   float(env.optimal_return(cfg.gamma)), per_epoch)
        note(f"curve {key}", f"gap closed {curves[key]['gap_closed_mean']:.0%}", t)

    with concurrent.futures.ThreadPoolExecutor(WORKERS) as pool:
        futures = [pool.submit(curve_task, k) for k in curve_cfgs]
        futures += [pool.submit(cell_task, keys) for keys in groups.values()]
        for f in futures:
            f.result()
    rows = {key: rows[key] for key in cells}
    return rows, {key: curves[key] for key in curve_cfgs}


def main(argv=None) -> int:
    args, prog = start_command(build_parser, argv)
    command = shown_command(prog, argv)
    try:
        p = plan(args, gradient_study.FIT_EPOCHS)
        out = Path(args.out or "docs/truth")
        if not args.replace:
            check_out(out)
        env_of = {e: envs.make(e) for e in set(p["envs"]) | set(p["curve_envs"])}
        cells, skipped = {}, {}   # (env, policy, estimator, mode) -> (cfg, K, b, sigma)
        for e in p["envs"]:
            for k in p["estimators"]:
                for m in p["modes"]:
                    try:
                        cfg = tr.cell_config(e, k, m)
                        for pol in tr.POLICIES:
                            K, b, sigma = tr.policy_at(env_of[e], pol, cfg.gamma)
                            gradient_study.check_inputs(cfg, K, b, sigma, p["draws"],
                                                        p["fit_epochs"])
                            cells[e, pol, k, m] = (cfg, K, b, sigma)
                    except ValueError as err:
                        skipped[e, k, m] = str(err)
        curve_cfgs = {f"{e}/{m}": tr.curve_config(e, m, p["seeds"], p["epochs"])
                      for e in p["curve_envs"] for m in p["curve_modes"]} if p["epochs"] else {}
    except UsageError as err:
        return usage_exit(prog, err)

    start, load_start = time.perf_counter(), os.getloadavg()[0]
    try:
        with terminate_as_interrupt():
            rows, curves = run_all(cells, curve_cfgs, env_of, p, args.seed)
            optimum = {e: float(env_of[e].optimal_return(0.99)) for e in env_of}
            constant = {e: float(env_of[e].best_constant_gain(0.99)[1]) for e in env_of}
            ans = tr.answers(rows, skipped, curves, p["envs"], optimum)
            settings = dict(command=command, draws=p["draws"], fit_epochs=p["fit_epochs"],
                            seed=args.seed, envs=p["envs"], quick=args.quick,
                            curve_seeds=p["seeds"], curve_epochs=p["epochs"],
                            horizons={e: int(env_of[e].max_episode_steps) for e in env_of},
                            optimum={e: optimum[e] for e in p["curve_envs"]} if curves else {},
                            machine=f"{os.cpu_count()} cores of {cpu_model()}",
                            compile_cache=not (args.no_compile_cache
                                               or backend.compile_cache_disabled_by_env()))
            with study_folder(out, args.replace) as tmp:
                for e in p["envs"]:
                    tr.plot_cosine(rows, e, tmp / tr.figure_name("cosine", e))
                    tr.plot_bias(rows, e, tmp / tr.figure_name("bias", e))
                if curves:
                    tr.plot_curves(curves, optimum, constant, tmp / "fig_curves.png")
                settings.update(wall_seconds=time.perf_counter() - start,
                                load_start=load_start, load_end=os.getloadavg()[0])
                write_json(tmp / "summary.json", dict(
                    cells={"/".join(key): row for key, row in rows.items()},
                    skipped={"/".join(key): why for key, why in skipped.items()},
                    curves=curves, answers=ans, settings=settings,
                    best_constant_return=constant, optimal_return=optimum))
                (tmp / "TRUTH.md").write_text(tr.truth_md(rows, skipped, curves, ans, settings))
    except KeyboardInterrupt as err:
        return interrupted_exit(prog, err)

    md = (out / "TRUTH.md").read_text()
    print(md.split("## Set-up")[0].rstrip())
    print(f"\nresults: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
