"""The gradient study (issue 25, item 5): `jaxmvd.gradient_draws` against the LQR's exact gradient
(an independent closed form), its one-line errors, and `python -m jaxmvd.truth --quick`."""
import json

import numpy as np
import pytest

import envs
from jaxmvd import Config, gradient_draws
from jaxmvd import gradient_study, truth
from jaxmvd import truth_report as tr

K1, B1, S1 = [[-0.3]], [0.2], 0.5


def test_draws_are_unbiased_against_the_exact_gradient_on_lqr_1d(quick):
    # MVD with Q simulated to the episode's end (the quick run's program: no compile here), 100
    # draws at K = -0.3, b = 0.2: an unbiased mean lies within ~2 noise floors of g* (2
    # coordinates), never 4; the z-score per coordinate too.
    cfg = tr.cell_config("lqr-1d", "mvd", "rollout to the end")
    g = gradient_draws(cfg, K1, B1, S1, n=truth.QUICK["draws"], key=3)
    d = g.diagnostics()
    assert g.grad_K.shape == (g.n, 1, 1) and g.grad_b.shape == (g.n, 1)
    assert 0 < d["noise_floor"] < 0.3 and d["bias"] < 4 * d["noise_floor"], d
    flat = np.concatenate([g.grad_K.reshape(g.n, -1), g.grad_b], axis=1)
    truth_ = np.concatenate([g.true_K.ravel(), g.true_b])
    z = (flat.mean(0) - truth_) / (flat.std(0, ddof=1) / np.sqrt(g.n))
    assert np.all(np.abs(z) < 4), z
    # the truth is the env's own closed form, in K's layout
    dK, db, _ = envs.make("lqr-1d").exact_gradient(np.array(K1), np.array(B1), S1, 0.99)
    np.testing.assert_allclose(g.true_K, np.asarray(dK), rtol=1e-5)
    np.testing.assert_allclose(g.true_b, np.asarray(db), rtol=1e-5)
    # env steps: the episode plus each of the 2 branches to the end, 20 + 2 * (20 + ... + 1)
    assert g.env_steps_per_draw == 20 + 2 * 210 and g.fit_epochs == 0


def test_a_bootstrap_from_a_critic_that_never_learned_is_biased_and_the_fit_helps(quick):
    # MVD branches of 5 steps bootstrap with the critic (the quick run's program): with the
    # zero critic (fit_epochs 0) the tail of the return is missing, many noise floors off g*; the
    # fit to the fixed policy (the runner's own training episodes, the actor frozen) cuts it
    cfg = tr.cell_config("lqr-1d", "mvd", "rollout H=5")
    n = truth.QUICK["draws"]
    raw = gradient_draws(cfg, K1, B1, S1, n=n, fit_epochs=0).diagnostics()
    fitted = gradient_draws(cfg, K1, B1, S1, n=n, fit_epochs=200)
    d = fitted.diagnostics()
    assert raw["bias_floors"] > 3 > d["bias_floors"], (raw, d)
    assert d["bias"] < 0.5 * raw["bias"], (raw, d)
    assert fitted.fit_epochs == 200 and fitted.fit_env_steps == 200 * fitted.env_steps_per_draw
    # the fit left the policy where it was: the truth is that of (K1, B1, S1)
    dK, _, _ = envs.make("lqr-1d").exact_gradient(np.array(K1), np.array(B1), S1, 0.99)
    np.testing.assert_allclose(fitted.true_K, np.asarray(dK), rtol=1e-5)


@pytest.mark.parametrize("cfg,args,match", [
    (Config(env="pendulum", policy="linear", critic="linear"), {},
     "needs policy='linear' on an env with exact_gradient"),
    (Config.lqr("lqr-1d", "mvd", policy="mlp", q_source="critic"), {},
     "needs policy='linear' on an env with exact_gradient"),
    (Config.lqr("lqr-1d", "mvd"), dict(n=1), "n=1 must be an integer >= 2"),
    (Config.lqr("lqr-1d", "mvd"), dict(K=[[0.1, 0.2]]), r"K has shape \(1, 2\)"),
    (Config.lqr("lqr-1d", "mvd"), dict(b=[0.0, 0.0]), r"b has shape \(2,\)"),
    (Config.lqr("lqr-1d", "mvd"), dict(sigma=0.0), "must be > 0"),
    (Config.lqr("lqr-1d", "mvd"), dict(fit_epochs=-1), "fit_epochs=-1"),
    (Config.lqr("lqr-1d", "mvd"), dict(key="seed"), "key='seed'"),
    (Config.lqr("lqr-1d", "pathwise", q_source="rollout"), {}, "'pathwise' is not supported"),
])
def test_bad_inputs_are_one_line_errors(cfg, args, match):
    kw = dict(K=K1, b=B1, sigma=S1) | args
    with pytest.raises(ValueError, match=match) as err:
        gradient_draws(cfg, kw.pop("K"), kw.pop("b"), kw.pop("sigma"), **kw)
    assert "\n" not in str(err.value)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("truth") / "t"
    assert truth.main(["--quick", "--out", str(out)]) == 0
    return out


def test_quick_writes_truth_md_with_its_answer_and_figures(quick):
    md = (quick / "TRUTH.md").read_text()
    assert md.startswith("# Which estimator, with which Q, is best per env step?")
    answer = md.split("## Answer")[1].split("## Set-up")[0]
    assert "**Smoke test** (--quick" in answer and "best without the oracle" in answer
    assert "bias beyond 3 noise floors" in answer
    # the refused combination is skipped with the library's own reason
    assert "skipped: branch_horizon=5 needs MVD's branches" in md
    names = {p.name for p in quick.iterdir()}
    assert {"TRUTH.md", "summary.json", "fig_curves.png", "fig_cosine_lqr-1d.png",
            "fig_bias_lqr-1d.png"} <= names
    assert all((quick / n).stat().st_size > 10_000 for n in names if n.endswith(".png"))


def test_a_table_cell_equals_a_direct_library_call(quick):
    summary = json.loads((quick / "summary.json").read_text())
    row = summary["cells"]["lqr-1d/initial/mvd/oracle"]
    env = envs.make("lqr-1d")
    K, b, sigma = tr.policy_at(env, "initial", 0.99)
    g = gradient_draws(tr.cell_config("lqr-1d", "mvd", "oracle"), K, b, sigma,
                       n=truth.QUICK["draws"], key=0, fit_epochs=truth.QUICK["fit_epochs"])
    d = g.diagnostics()
    assert row["bias"] == pytest.approx(d["bias"], rel=1e-12)
    assert row["cosine_at"]["10"] == pytest.approx(d["cosine_at"][10], rel=1e-12)
    md = (quick / "TRUTH.md").read_text()
    line = next(x for x in md.splitlines() if x.startswith("| MVD | oracle |"))
    assert f"| {d['bias']:.3g} |" in line and f"| {d['cosine_at'][10]:.3f} |" in line


def test_the_fit_is_needed_where_a_draw_reads_the_critic():
    lqr = lambda k, **kw: Config.lqr("lqr-1d", k, **kw)  # noqa: E731
    assert gradient_study.reads_critic(lqr("mvd", q_source="critic"))
    assert gradient_study.reads_critic(lqr("sf", q_source="rollout"))          # its baseline
    assert gradient_study.reads_critic(lqr("mvd", q_source="rollout", branch_horizon=5))
    assert not gradient_study.reads_critic(lqr("mvd", q_source="rollout"))
    assert not gradient_study.reads_critic(lqr("sf-nobaseline", q_source="rollout"))
    assert not gradient_study.reads_critic(lqr("sf", q_source="oracle"))
