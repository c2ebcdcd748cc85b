"""`python -m jaxmvd.omission`: the cells, the budget match, the tests and the generated answers."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

import envs
from jaxmvd import omission
from jaxmvd.algorithms.a2c import env_steps_per_epoch, epochs_for_budget


def test_holm_adjustment_by_hand():
    # sorted 0.01, 0.02, 0.04 of 4 finite: 4*0.01, max(that, 3*0.02), max(., 2*0.04), max(., 0.5)
    adj = omission.holm([0.04, 0.01, float("nan"), 0.5, 0.02])
    np.testing.assert_allclose(adj, [0.08, 0.04, np.nan, 0.5, 0.06])


def test_every_ablation_changes_one_thing_and_all_off_changes_all():
    env = envs.make("lqr-4x2")
    for k in omission.ESTIMATORS:
        full = omission.base_config("lqr", k, 10)
        for ab, per in omission.ABLATIONS.items():
            cfg = omission.ablated(full, ab, k)
            if per[k] is None:
                assert cfg is None and (ab, k) in omission.NOT_APPLICABLE
                continue
            changed = {f for f in full.to_dict() if getattr(cfg, f) != getattr(full, f)}
            assert changed == set(per[k]), (ab, k)
        off = omission.ablated(full, "all off", k)
        assert off.num_envs == 1 and off.gae_lambda == 1.0 and not off.normalize_advantage
        assert off.sigma_final == off.sigma_init
        assert off.estimator == {"sf": "sf-nobaseline", "mvd": "mvd-uncoupled"}[k]
        # the budget: MVD (1 + 2D = 5 env steps per step on the 2-action LQR) gets fewer epochs
        budgeted = omission.with_budget(full, env, 100_000)
        per_epoch = env_steps_per_epoch(budgeted, 2, 30)
        assert budgeted.epochs * per_epoch <= 100_000 < (budgeted.epochs + 1) * per_epoch


def test_the_rollout_baselines_and_their_budgets():
    """"rollout" changes only where Q comes from; MVD's branches then run H = 5 steps, each step
    costing 1 + 2 D H = 21 env steps on the 2-action LQR (16 envs x 8 steps x 4 updates an
    epoch), SF's return to the rollout's end none more."""
    env = envs.make("lqr-4x2")
    for k in omission.ESTIMATORS:
        critic, rollout = (omission.base_config("lqr", k, 10, q) for q in omission.Q_SOURCES)
        changed = {f for f in critic.to_dict() if getattr(rollout, f) != getattr(critic, f)}
        assert rollout.q_source == "rollout"
        assert changed == ({"q_source", "branch_horizon"} if k == "mvd" else {"q_source"})
        for cfg, per_step in ((critic, {"sf": 1, "mvd": 5}[k]),
                              (rollout, {"sf": 1, "mvd": 21}[k])):
            budgeted = omission.with_budget(cfg, env, 100_000)
            assert budgeted.epochs == 100_000 // (16 * 8 * 4 * per_step), (k, cfg.q_source)
        # an ablation keeps the value source
        off = omission.ablated(rollout, "all off", k)
        assert off.q_source == "rollout" and off.branch_horizon == rollout.branch_horizon
    assert omission.base_config("lqr", "mvd", 10, "rollout").branch_horizon == \
        omission.ROLLOUT_HORIZON == 5


def _row(diff, p_holm):
    return dict(diff=diff, p=p_holm / 2, p_holm=p_holm, final_mean=0.0, final_ci95=1.0)


def test_answers_follow_the_numbers():
    tasks = ("lqr", "pendulum")
    rows = {}
    for task in tasks:
        for k in omission.ESTIMATORS:
            for ab in list(omission.ABLATIONS)[1:] + ["all off"]:
                if omission.ABLATIONS.get(ab, {k: {}})[k] is not None:
                    rows[task, k, ab] = _row(-1.0, 0.5)
    rows["pendulum", "mvd", "no GAE"] = _row(-40.0, 0.01)     # MVD needs GAE on Pendulum
    rows["lqr", "sf", "one env"] = _row(+5.0, 0.001)          # SF better with one env there
    text = omission.answer_text(rows, tasks)
    mvd_line = next(line for line in text.splitlines() if "**MVD**" in line)
    sf_line = next(line for line in text.splitlines() if "**SF**" in line)
    assert "*GAE(0.95)* (worse without it on Pendulum-v1)" in mvd_line
    assert "*the coupling*" in mvd_line.split("it needs")[0] and "baseline" not in mvd_line
    assert "*16 parallel envs*" in sf_line.split("(no task")[0]    # better is not worse
    assert "without *16 parallel envs* it is better on LQR 4x2" in sf_line
    assert omission.verdict(-40.0, 0.01, 0.002).startswith("worse by 40.0")
    assert omission.verdict(3.0, 0.3, 0.1).startswith("no detectable difference")


def test_quick_study_writes_its_folder(tmp_path, capsys):
    out = tmp_path / "om"
    assert omission.main(["--tasks", "lqr", "--seeds", "2", "--budget-scale", "0.03",
                          "--pilot-lrs", "1e-2", "--ablations", "no baseline,no coupling",
                          "--out", str(out)]) == 0
    for name in ("OMISSION.md", "summary.json", "fig_ablation_lqr.png", "fig_lqr_cosine.png",
                 "fig_curves.png"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    cells = summary["cells"]
    # only the ablations asked for, where they apply; both value sources
    assert set(cells) == {f"lqr/{k}/{ab}/{q}" for q in ("critic", "rollout")
                          for k, ab in (("sf", "full"), ("sf", "no baseline"), ("mvd", "full"),
                                        ("mvd", "no coupling"))}
    budget = summary["budgets"]["lqr"]
    env = envs.make("lqr-4x2")
    for name, row in cells.items():
        task, k, ab, q = name.split("/")
        cfg = omission.ablated(omission.base_config(task, k, 2, q), ab, k)
        assert row["epochs"] == epochs_for_budget(cfg, env, budget), name
        assert row["env_steps"] == row["epochs"] * env_steps_per_epoch(cfg, 2, 30)
        # within the budget, but at least one epoch (MVD rollout's is 10,752 env steps)
        assert row["env_steps"] <= budget or row["epochs"] == 1, name
        assert row["summary"]["env_steps"] == row["env_steps"]
        assert row["q_source"] == q and row["estimator"] == k, name
        assert len(row["final_units"]) == 2 and "cosine_mean" in row
        if not name.endswith("/full/" + q):
            assert row["p_holm"] >= row["p"] or math.isnan(row["p"])
    # MVD rollout pays for its branches: 1 + 2 D H = 21 env steps per step against 1 + 2 D = 5
    per_epoch = {q: cells[f"lqr/mvd/full/{q}"]["env_steps"] / cells[f"lqr/mvd/full/{q}"]["epochs"]
                 for q in ("critic", "rollout")}
    assert per_epoch["rollout"] * 5 == per_epoch["critic"] * 21
    for k in omission.ESTIMATORS:   # rollout against critic, in the Holm family
        vs = cells[f"lqr/{k}/full/rollout"]["vs_critic"]
        assert vs["p_holm"] >= vs["p"] and "vs_critic" not in cells[f"lqr/{k}/full/critic"]
    assert set(summary["pilot"]) == {f"lqr/{k}/{q}" for k in ("sf", "mvd")
                                     for q in ("critic", "rollout")}
    md = (out / "OMISSION.md").read_text()
    assert "## Answer" in md and "Holm" in md and "rollout against critic" in md
    # one --pilot-lrs value: nothing to choose, no pilot trained (its values NaN), and said so
    assert all(x is None for row in summary["pilot"].values() for x in row.values())  # NaN: null
    assert "no pilot was run" in md and "No tuned hyperparameter" in md
    assert "Holm-adjusted over all the study's 6 comparisons" in md   # 4 ablations + 2
    full = cells["lqr/sf/full/rollout"]
    assert f"{full['final_mean']:.1f} ± {full['final_ci95']:.1f}" in md
    assert "results:" in capsys.readouterr().out


@pytest.mark.parametrize("argv, flag", [(["--tasks", "atari"], "--tasks"),
                                        (["--seeds", "1"], "--seeds"),
                                        (["--pilot-lrs", "0"], "--pilot-lrs"),
                                        (["--budget-scale", "-1"], "--budget-scale"),
                                        (["--q-sources", "critic,critic"], "--q-sources"),
                                        (["--q-sources", "oracle"], "--q-sources"),
                                        (["--ablations", "no fun"], "--ablations")])
def test_bad_flags_are_one_line_usage_errors(argv, flag, tmp_path, capsys):
    assert omission.main(argv + ["--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0], err
    assert not (tmp_path / "x").exists()


def test_the_horizon_text_quotes_the_truth_study():
    # HORIZON_TEXT explains ROLLOUT_HORIZON with docs/truth's figures: they must be that
    # folder's (regenerating docs/truth without updating the text fails here)
    from jaxmvd.omission_text import HORIZON_TEXT
    cells = json.loads((Path(__file__).parents[1] / "docs/truth/summary.json").read_text())["cells"]
    h = f"rollout H={omission.ROLLOUT_HORIZON}"
    wins, total = 0, 0
    for env in ("lqr-1d", "lqr-4x2"):
        for policy in ("initial", "half-way"):
            short, end = (cells[f"{env}/{policy}/mvd/{q}"] for q in (h, "rollout to the end"))
            for budget, cos in short["budget_cosine"].items():
                wins, total = wins + (cos > end["budget_cosine"][budget]), total + 1
                if env == "lqr-4x2" and (policy, budget) != ("initial", "3000"):
                    quoted = f"{cos:.3f} against {end['budget_cosine'][budget]:.3f}"
                    assert quoted in HORIZON_TEXT, quoted
            if env == "lqr-4x2":
                assert short["biased"] and f"{short['bias_floors']:.1f}" in HORIZON_TEXT
    assert f"in {wins} of its {total}" in HORIZON_TEXT
