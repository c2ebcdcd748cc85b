"""`python -m jaxmvd.study`: the folder, the tables and the generated answers, with training
replaced by synthetic Results (the training itself is tested in test_sigma_and_switch.py), and
its usage errors."""
from __future__ import annotations

import json
import re
import zlib

import numpy as np
import pytest

from jaxmvd import Result, study


def _fake(cfg, seed):
    """A Result whose final reward is known: MVD cells end at -150, the rest at -200; a learned
    sigma ends at 0.2; CPU time grows with the MVD share of the epochs."""
    # the same noise for a learned cell and its schedule cell: "indistinguishable"
    rng = np.random.default_rng(seed + zlib.crc32((cfg.cell_name + cfg.env).encode()))
    s, r, e = cfg.num_seeds, cfg.num_repeats, cfg.epochs
    final = -150.0 if cfg.estimator == "mvd" or cfg.switch_estimator == "mvd" else -200.0
    returns = final + rng.standard_normal((s, r, e))
    learn = cfg.sigma_schedule == "learn"
    sigma = np.broadcast_to(np.linspace(0.5, 0.2 if learn else 0.1, e), (s, r, e)).copy()
    mvd_share = (1.0 if cfg.estimator == "mvd" else
                 (e - cfg.switch_epoch) / e if cfg.switch_estimator == "mvd" else 0.0)
    return Result(config=cfg, returns=returns, eval_returns=returns,
                  grad_variance=np.full((s, r, e), 0.1 if cfg.estimator == "mvd" else 100.0),
                  actor_weights=np.zeros((s, r, 4)), critic_weights=np.zeros((s, r, 4)),
                  diverged_epoch=-np.ones((s, r), int),
                  timings=dict(compile_seconds=1.0, run_seconds=1.0,
                               cpu_seconds=(1.0 + mvd_share) * s * r),
                  env_info={}, sigma=sigma,
                  sigma_grad_variance=np.full((s, r, e), 3.0) if learn else None)


def test_study_folder_tables_and_generated_answers(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(study, "train_cells", lambda cfgs, seed, chunk=None, prefix=None, **kw: [
        _fake(c, seed) for c in cfgs])
    out = tmp_path / "study"
    code = study.main(["--seeds", "4", "--repeats", "2", "--epochs", "500", "--out", str(out)])
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == sorted([
        "STUDY.md", "summary.json", "figures_data.npz", "fig_switch_reward_vs_cpu.png",
        "fig_learned_sigma_pendulum.png", "fig_learned_sigma_mountaincar.png",
        "fig_switch_returns_pendulum.png", "fig_switch_returns_mountaincar.png"])
    md = (out / "STUDY.md").read_text()
    assert str(tmp_path) not in md and "--out" not in md     # no path of this machine
    for e in (100, 250, 400):
        assert f"| Pendulum | sf>mvd@{e} |" in md and f"| MountainCar | sf>mvd@{e} |" in md
    # generated from the numbers: the switch at 100 has 80% of the epochs on MVD -> 10% less CPU
    assert "switching at epoch 100 gave -150.0" in md and "10% less CPU than pure MVD" in md
    assert "the cheapest switch whose reward is not significantly below pure MVD's is at epoch 400" in md
    assert "indistinguishable in 6" in md and "σ ends at 0.2" in md
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["chosen_sigma_lr"]) == {f"{e}/{k}" for e in ("pendulum", "mountaincar")
                                              for k in ("sf", "mvd", "pathwise")}
    assert "pendulum/switch/sf>mvd@250" in summary["cells"]
    with np.load(out / "figures_data.npz") as data:
        assert data["pendulum/learned/mvd/sigma_mean"].shape == (500,)
        np.testing.assert_allclose(data["pendulum/switch/sf>mvd@100/final_reward_per_seed"],
                                   -150.0, atol=1.0)
    assert re.search(r"results: .*study", capsys.readouterr().out)

    # --replace swaps in a new folder whole; without it an existing folder is a usage error
    assert study.main(["--seeds", "4", "--repeats", "1", "--epochs", "500", "--out", str(out),
                       "--replace"]) == 0
    assert "4 seeds x 1 repeats" in (out / "STUDY.md").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study"]
    assert study.main(["--out", str(out)]) == 2


@pytest.mark.parametrize("argv,text", [
    (["--pilot-lrs", "1e-4,x"], "--pilot-lrs"),
    (["--epochs", "1"], "--epochs"),
    (["--estimator", "sf"], "unrecognized arguments"),
    (["--switch-epoch", "5"], "unrecognized arguments"),
])
def test_study_usage_errors(argv, text, tmp_path, capsys):
    try:
        code = study.main([*argv, "--out", str(tmp_path / "s")])
    except SystemExit as exit_:
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2 and text in err and len(err.strip().splitlines()) == 1, err


def test_switch_epochs_scale_with_the_epochs():
    assert study.switch_epochs(500) == (100, 250, 400)
    assert study.switch_epochs(10) == (2, 5, 8)
    assert study.switch_epochs(2) == (1,)
