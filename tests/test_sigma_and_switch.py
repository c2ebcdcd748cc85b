"""Learned sigma (sigma_schedule="learn") and the estimator switch (switch_estimator,
switch_epoch) in the trainer and the command line, on tiny runs. The arithmetic of both is
checked against the dense reference in tests/test_fast_vs_dense.py."""
from __future__ import annotations

import json
import math
import time

import jax
import numpy as np
import pytest

from jaxmvd import Config, train
from jaxmvd import output

SMALL = Config(env="pendulum", estimator="sf", num_seeds=2, num_repeats=1, epochs=4,
               episode_length=30, rbf_per_dim=4, rbf_width=0.3, actor_lr=1e-3)
_CACHE: dict = {}


def run(cfg, **kw):
    key = (cfg, tuple(sorted(kw.items())))
    if key not in _CACHE:
        _CACHE[key] = train(cfg, jax.random.key(0), **kw)
    return _CACHE[key]


# ------------------------------------------------------------------------------------------------
# Result.sigma and Result.sigma_grad_variance
# ------------------------------------------------------------------------------------------------
def test_result_sigma_is_the_schedule_when_not_learned():
    e = np.arange(SMALL.epochs) / (SMALL.epochs - 1)
    std = run(SMALL)
    np.testing.assert_allclose(std.sigma, np.broadcast_to(0.5 - 0.4 * e, (2, 1, 4)), rtol=1e-6)
    from jaxmvd.schedule import sigma as _sigma  # what Result.sigma reports for the "variance" schedule
    np.testing.assert_allclose([float(_sigma(SMALL.replace(sigma_schedule="variance"), i))
                                for i in range(4)], np.sqrt(0.25 - 0.24 * e), rtol=1e-6)
    assert std.sigma_grad_variance is None and "sigma_grad_variance_median" not in std.summary()


def test_learning_with_zero_step_is_the_fixed_sigma_run():
    """sigma_lr=0: the learned path (two more MVD branch actions in the same env.step, the std's
    signal, the log-sigma carry) changes nothing the fixed-sigma run computes, apart from float
    rounding. (SF and pathwise learning are compared with the dense reference.)"""
    fixed = SMALL.replace(estimator="mvd", sigma_init=0.4, sigma_final=0.4)
    learned = run(fixed.replace(sigma_schedule="learn", sigma_lr=0.0))
    fixed = run(fixed)
    np.testing.assert_allclose(learned.sigma, 0.4, rtol=1e-6)
    for name in ("returns", "eval_returns", "grad_variance", "actor_weights", "critic_weights"):
        np.testing.assert_allclose(getattr(learned, name), getattr(fixed, name), rtol=1e-4,
                                   atol=1e-6, err_msg=name)


def test_learned_sigma_is_clipped_floored_and_probed():
    """Each step moves log sigma by at most sigma_lr * max_grad_norm, so an epoch of T = 30 steps
    by at most T times that (the floor moves it less than the step would); unclipped, SF's steps
    are far larger, and sigma stays at or above its floor."""
    cfg = SMALL.replace(sigma_schedule="learn", sigma_lr=0.05, sigma_final=0.45)
    clipped = run(cfg.replace(max_grad_norm=1e-3))
    step = np.abs(np.diff(np.log(clipped.sigma.astype(np.float64)), axis=-1))
    assert np.all(step <= 30 * 0.05 * 1e-3 * (1 + 1e-3)), step.max()
    assert np.any(step > 0)
    r = run(cfg)
    free = np.abs(np.diff(np.log(r.sigma.astype(np.float64)), axis=-1))
    assert free.max() > 10 * 30 * 0.05 * 1e-3, free.max()

    assert r.sigma.shape == r.sigma_grad_variance.shape == (2, 1, 4)
    np.testing.assert_allclose(r.sigma[..., 0], 0.5, rtol=1e-6)     # starts at sigma_init
    assert np.all(r.sigma >= 0.45 * (1 - 1e-6))                     # the floor
    assert np.all(np.isfinite(r.sigma_grad_variance)) and np.all(r.sigma_grad_variance > 0)
    s = r.summary()
    assert s["sigma_schedule"] == "learn" and math.isfinite(s["sigma_grad_variance_median"])
    np.testing.assert_allclose(s["sigma_last_epoch_mean"], r.sigma[..., -1].mean(), rtol=1e-5)


# ------------------------------------------------------------------------------------------------
# The switch
# ------------------------------------------------------------------------------------------------
def test_switch_first_phase_is_the_pure_run_bit_for_bit():
    switch = SMALL.replace(switch_estimator="mvd", switch_epoch=2)
    progress = []
    s = train(switch, jax.random.key(0), chunk_epochs=3, callback=progress.append)
    pure = run(SMALL)
    assert [p["epochs_done"] for p in progress] == [2, 4]   # chunks restart at the switch
    for name in ("returns", "eval_returns", "grad_variance", "sigma"):
        np.testing.assert_array_equal(getattr(s, name)[..., :2], getattr(pure, name)[..., :2],
                                      err_msg=name)
        assert not np.array_equal(getattr(s, name)[..., 2:], getattr(pure, name)[..., 2:]) \
            or name == "sigma", name
    # the probe follows the estimator in use: MVD's variance is orders below SF's
    assert np.median(s.grad_variance[..., 2:]) < 0.01 * np.median(pure.grad_variance[..., 2:])
    summ = s.summary()
    assert (summ["estimator"], summ["switch_estimator"], summ["switch_epoch"]) == (
        "sf>mvd@2", "mvd", 2)


BAD = [
    (dict(switch_estimator="mvd"), "switch_estimator='mvd' needs a switch_epoch in 1..3"),
    (dict(switch_epoch=2), "switch_epoch=2 needs a switch_estimator"),
    (dict(switch_estimator="sf", switch_epoch=2), "switch_estimator='sf' is the estimator itself"),
    (dict(switch_estimator="reinforce", switch_epoch=2), "switch_estimator='reinforce'"),
    (dict(switch_estimator="mvd", switch_epoch=0), "switch_epoch=0 must be an integer in 1..3"),
    (dict(switch_estimator="mvd", switch_epoch=4), "switch_epoch=4 must be an integer in 1..3"),
    (dict(switch_estimator="mvd", switch_epoch=2.0), "switch_epoch=2.0"),
    (dict(sigma_lr=-0.1), "sigma_lr=-0.1"),
    (dict(sigma_schedule="learned"), "allowed: std, variance, learn"),
]


@pytest.mark.parametrize("overrides,named", BAD, ids=[b[1][:40] for b in BAD])
def test_bad_switch_or_sigma_values_are_one_line_errors(overrides, named):
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as info:
        train(SMALL.replace(**overrides), jax.random.key(0))
    assert time.perf_counter() - t0 < 2.0
    assert named in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_phases_and_cell_name():
    cfg = SMALL.replace(epochs=10, switch_estimator="mvd", switch_epoch=3)
    (a, n, first), (b, m, second) = cfg.phases()
    assert (a, n, b, m) == (0, 3, 3, 7)
    assert (first.estimator, second.estimator) == ("sf", "mvd")
    assert first.switch_estimator is None and second.switch_epoch is None
    assert cfg.cell_name == "sf>mvd@3" and SMALL.cell_name == "sf" and SMALL.phases() == [(0, 4, SMALL)]


# ------------------------------------------------------------------------------------------------
# The command line
# ------------------------------------------------------------------------------------------------
def _main(argv, capsys):
    from jaxmvd.run import main
    from tests.test_cli import _main_in_process
    return _main_in_process(main, argv, capsys)


CLI_ERRORS = [
    (["--estimator", "sf", "--switch-estimator", "mvd", "--switch-epoch", "0"], "--switch-epoch",
     "in 1..499"),
    (["--estimator", "sf", "--switch-estimator", "sf", "--switch-epoch", "9"],
     "--switch-estimator", "the estimator itself"),
    (["--switch-epoch", "9"], "--switch-epoch", "needs a switch_estimator"),
    (["--estimator", "sf", "--switch-estimator", "mvd"], "--switch-estimator", "needs a switch_epoch"),
    (["--switch-estimator", "foo"], "--switch-estimator", "allowed: sf"),
    (["--sigma-schedule", "learnt"], "--sigma-schedule", "learn"),
]


@pytest.mark.parametrize("argv,flag,text", CLI_ERRORS, ids=[" ".join(c[0]) for c in CLI_ERRORS])
def test_switch_flags_usage_errors(argv, flag, text, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _main(argv, capsys)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert f"argument {flag}:" in err and text in err, err
    assert list(tmp_path.iterdir()) == []


def test_switch_estimator_none_is_no_switch():
    from jaxmvd.run import build_parser
    from jaxmvd.cli import make_config
    args = build_parser().parse_args(["--switch-estimator", "none", "--switch-epoch", "none"])
    assert make_config(args, estimator="sf").switch_estimator is None
    args = build_parser().parse_args(["--switch-estimator", "mvd", "--switch-epoch", "250"])
    cfg = make_config(args, estimator="sf")
    assert (cfg.switch_estimator, cfg.switch_epoch) == ("mvd", 250)
    cfg.validate()


def test_run_writes_sigma_and_the_sigma_figures(tmp_path, capsys):
    import matplotlib.image as mpimg

    tiny = ["--seeds", "2", "--repeats", "1", "--epochs", "3", "--episode-length", "20",
            "--rbf-per-dim", "4"]
    out = tmp_path / "run"
    code, stdout, err = _main(["--estimator", "sf", "--switch-estimator", "mvd",
                               "--switch-epoch", "2", "--sigma-schedule", "learn",
                               "--sigma-lr", "0.01", *tiny, "--out", out], capsys)
    assert code == 0, err
    assert "sf>mvd@2" in stdout.splitlines()[1]
    assert "sigma_grad_variance.png" in {p.name for p in out.iterdir()}
    config = json.loads((out / "config.json").read_text())
    assert config["estimators"] == ["sf>mvd@2"]
    assert config["configs"]["sf>mvd@2"]["switch_epoch"] == 2
    with np.load(out / "results.npz") as data:
        assert data["sigma"].shape == data["sigma_grad_variance"].shape == (2, 1, 3)
        assert np.all(np.isfinite(data["sigma_grad_variance"]))
    assert set(output.load_results(out)["sf>mvd@2"]) >= {"sigma", "sigma_grad_variance"}
    image = mpimg.imread(out / "returns.png")
    assert image.shape[1] > 1.8 * image.shape[0], "returns and sigma side by side"

    # not learned: sigma (the schedule) is written, sigma_grad_variance and its figure are not
    with output.atomic_folder(tmp_path / "fixed") as tmp:
        output.write_run(tmp, [run(SMALL)], seed=0, command=["test"])
    with np.load(tmp_path / "fixed" / "results.npz") as data:
        assert "sigma" in data.files and "sigma_grad_variance" not in data.files
    assert "sigma_grad_variance.png" not in {p.name for p in (tmp_path / "fixed").iterdir()}
