"""jaxmvd.omission's rule for comparisons that support no conclusion (issue 27, item 4): a cell
too short or too noisy is "inconclusive" in the generated answer, never "can do without", and a
quick run says it is a smoke test; and the value source's part of the answer (issue 25, item 6):
the conclusions that change from critic to rollout, a change never claimed from an inconclusive
comparison."""
import math

import numpy as np
import pytest

from jaxmvd import omission

ABS = list(omission.ABLATIONS)[1:] + ["all off"]


def _rows(task, k, *, epochs, full_mean=-175.0, mde=1.0, p_holm=0.9, diff=-1.0):
    """Synthetic rows of one task and estimator: every ablation the same, its inconclusive
    reason from omission's rule."""
    full = dict(epochs=epochs, final_mean=full_mean, final_ci95=10.0, diverged=0,
                final_units=[full_mean - 1.0, full_mean + 1.0, full_mean])
    rows = {(task, k, "full"): full}
    for ab in ABS:
        if ab != "all off" and omission.ABLATIONS[ab][k] is None:
            continue
        row = dict(full, diff=diff, p=p_holm / 2, p_holm=p_holm, mde=mde)
        row["inconclusive"] = omission.inconclusive(row, full)
        rows[task, k, ab] = row
    return rows


def _study(critic: dict, rollout: dict = None) -> dict:
    """The study's rows, keyed (task, estimator, ablation, q_source), from one or two value
    sources' rows."""
    out = {(*key, "critic"): row for key, row in critic.items()}
    out.update({(*key, "rollout"): row for key, row in (rollout or {}).items()})
    return out


def _line(text, k):
    return next(line for line in text.splitlines() if f"**{k.upper()}**" in line)


def test_minimal_detectable_effect_has_the_stated_power():
    """At an effect of mde, Welch's test at 5% rejects in about 80% of simulated studies."""
    from scipy import stats
    rng = np.random.default_rng(0)
    a0, b0 = rng.standard_normal(10), rng.standard_normal(10)
    d = omission.mde(a0, b0)
    sd = math.sqrt((a0.var(ddof=1) + b0.var(ddof=1)) / 2)
    a = rng.standard_normal((20000, 10)) * sd + d
    b = rng.standard_normal((20000, 10)) * sd
    power = np.mean(stats.ttest_ind(a, b, axis=1, equal_var=False).pvalue < 0.05)
    assert abs(power - omission.POWER) < 0.03, power
    assert math.isnan(omission.mde([1.0], [1.0, 2.0]))


def test_too_short_cell_is_inconclusive_not_can_do_without():
    """The quick run's MVD: 3 epochs, every ablation reading the same as full."""
    rows = {**_rows("lqr", "mvd", epochs=3), **_rows("lqr", "sf", epochs=50)}
    text = omission.answer_text(rows, ("lqr",))
    mvd = _line(text, "mvd")
    assert mvd.startswith("- **MVD**: no conclusion, every comparison is inconclusive."), mvd
    assert "can do without" not in mvd
    assert "Inconclusive: without *GAE(0.95)* on LQR 4x2 (too short: 3 epochs < 10)" in mvd
    sf = _line(text, "sf")    # 50 epochs and a small detectable effect: a conclusion
    assert "*GAE(0.95)*" in sf.split("(no task")[0] and "Inconclusive" not in sf
    assert omission.verdict(-1.0, 0.9, 0.45, rows["lqr", "mvd", "no GAE"]["inconclusive"]) \
        .startswith("inconclusive (too short")


def test_too_noisy_cell_is_inconclusive():
    """Enough epochs, but a detectable effect of 154 on a return of -175 (25%: 43.75)."""
    rows = {**_rows("lqr", "mvd", epochs=50, mde=154.0), **_rows("lqr", "sf", epochs=50)}
    mvd = _line(omission.answer_text(rows, ("lqr",)), "mvd")
    assert "can do without" not in mvd, mvd
    assert "too noisy: detectable effect 154 > 25% of |full| = 43.8" in mvd


def test_conclusive_and_inconclusive_tasks_are_told_apart():
    """GAE: conclusive on the LQR (no difference, small detectable effect), too short on
    Pendulum: "can do without" it, said to be from the LQR only."""
    rows = {**_rows("lqr", "mvd", epochs=50), **_rows("lqr", "sf", epochs=50),
            **_rows("pendulum", "mvd", epochs=3), **_rows("pendulum", "sf", epochs=50)}
    mvd = _line(omission.answer_text(rows, ("lqr", "pendulum")), "mvd")
    assert "can do without *GAE(0.95)*" in mvd and "of the tasks whose comparison is " \
        "conclusive" in mvd
    assert "without *GAE(0.95)* on Pendulum-v1 (too short: 3 epochs < 10)" in mvd


def test_a_significant_difference_is_a_conclusion_even_when_noisy():
    rows = {**_rows("lqr", "mvd", epochs=50, mde=154.0, p_holm=0.001, diff=-300.0),
            **_rows("lqr", "sf", epochs=50)}
    mvd = _line(omission.answer_text(rows, ("lqr",)), "mvd")
    assert "it needs *GAE(0.95)* (worse without it on LQR 4x2)" in mvd
    assert "Inconclusive" not in mvd


@pytest.mark.parametrize("seeds, scale, smoke", [(3, 0.1, True), (10, 0.5, True),
                                                 (3, 1.0, True), (10, 1.0, False)])
def test_quick_runs_say_they_are_smoke_tests(seeds, scale, smoke):
    rows = _study({**_rows("pendulum", "mvd", epochs=50), **_rows("pendulum", "sf", epochs=50)})
    pilot = {("pendulum", k, "critic"): {1e-3: -200.0} for k in omission.ESTIMATORS}
    chosen = {("pendulum", k, "critic"): 1e-3 for k in omission.ESTIMATORS}
    md = omission.omission_md(rows, ("pendulum",), pilot, chosen, seeds,
                              {"pendulum": 1000}, 60.0, ["python", "-m", "jaxmvd.omission"],
                              budget_scale=scale)
    answer = md.split("## Answer")[1].split("## Set-up")[0]
    assert ("Smoke test" in answer) == smoke and md.count("Smoke test") == smoke
    assert omission.rule_text() in answer and "fewer than 10 epochs" in answer


def test_full_against_full_is_inconclusive_when_too_short():
    rows = {**_rows("lqr", "mvd", epochs=3), **_rows("lqr", "sf", epochs=50)}
    assert "LQR 4x2: inconclusive (too short: 3 epochs < 10)" in \
        omission.estimators_text(rows, ("lqr",))


def _both(task, k, *, rollout_epochs=50, **rollout):
    """critic: every ablation of task and k no different (conclusive); rollout: the same rows
    with `rollout`'s changes, or too short."""
    return (_rows(task, k, epochs=50),
            _rows(task, k, epochs=rollout_epochs, **rollout))


def _changes_study(**mvd_rollout):
    c_sf, r_sf = _both("lqr", "sf")
    c_mvd, r_mvd = _both("lqr", "mvd", **mvd_rollout)
    # critic: MVD needs sigma's annealing on the LQR (worse without it, Holm 0.001)
    c_mvd["lqr", "mvd", "no annealing"].update(diff=-50.0, p=0.0005, p_holm=0.001)
    c_mvd["lqr", "mvd", "no annealing"]["inconclusive"] = ""
    return _study({**c_sf, **c_mvd}, {**r_sf, **r_mvd})


def test_a_conclusion_that_changes_with_the_value_source_is_reported():
    rows = _changes_study()     # rollout: no annealing no different, conclusive
    changes = omission.source_changes(rows, ("lqr",), "rollout")
    assert changes["mvd"]["changed"] == [("no annealing", "lqr", "worse", "same")]
    assert changes["sf"]["changed"] == [] and not changes["sf"]["untold"]
    text = omission.source_text(rows, ("lqr",), "rollout")
    mvd, sf = _line(text, "mvd"), _line(text, "sf")
    assert ("1 of the 6 comparisons conclusive under both change: without *sigma's annealing* "
            "on LQR 4x2: worse with critic, no detectable difference with rollout") in mvd
    assert "needs *sigma's annealing* with critic, none with rollout" in mvd
    assert "none of the 6 comparisons conclusive under both changes" in sf
    assert "the lists of its answer are the same" in sf
    # the per-source answers agree with it
    assert "it needs *sigma's annealing*" in _line(
        omission.answer_text(omission.by_source(rows, "critic"), ("lqr",)), "mvd")
    assert "it needs" not in _line(
        omission.answer_text(omission.by_source(rows, "rollout"), ("lqr",)), "mvd")


def test_no_change_is_claimed_from_an_inconclusive_comparison():
    rows = _changes_study(rollout_epochs=4)      # MVD rollout too short: nothing can change
    changes = omission.source_changes(rows, ("lqr",), "rollout")
    assert changes["mvd"]["changed"] == [] and changes["mvd"]["same"] == []
    assert len(changes["mvd"]["untold"]) == 6
    mvd = _line(omission.source_text(rows, ("lqr",), "rollout"), "mvd")
    assert "no comparison is conclusive under both, so none can be said to change" in mvd
    assert "Not comparable (6, inconclusive under one or both): without *GAE(0.95)* on LQR " \
        "4x2, " in mvd, mvd
    assert "all off on LQR 4x2 (rollout: too short: 4 epochs < 10)." in mvd
    assert "with rollout its answer has no conclusion (every comparison inconclusive)" in mvd
    assert "worse with critic" not in mvd


def test_rollout_against_critic_follows_the_tests():
    rows = _changes_study()
    rows["lqr", "sf", "full", "rollout"]["vs_critic"] = dict(
        diff=12.5, p=0.001, p_holm=0.02, mde=3.0, epochs=50, inconclusive="")
    rows["lqr", "mvd", "full", "rollout"]["vs_critic"] = dict(
        diff=-3.0, p=0.2, p_holm=1.0, mde=300.0, epochs=4,
        inconclusive="too short: 4 epochs < 10")
    text = omission.sources_text(rows, ("lqr",), "rollout")
    assert "**SF**: LQR 4x2 rollout better by 12.5 (Welch p = 0.001, Holm 0.02)" in text
    assert "**MVD**: LQR 4x2 inconclusive (too short: 4 epochs < 10; Welch p = 0.2)" in text
