"""Issue 27, items 1, 2 and 11: the memory check counts what an algorithm holds per run (A2C's
rollout batch, the probes' draws), fields that would do nothing are refused in one line, and
`Result.summary` gives an all-NaN median without a warning and says why."""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from jaxmvd import Config, algorithms, check, parametrisations, sweep, sweeps, train, trainer
from jaxmvd.algorithms import A2C, GeneralAC, Runner
from jaxmvd.spec import MAX_WEIGHT_BYTES, RunMemoryError, weight_bytes
from tests.test_cli import _main_in_process

# the allocation that killed `--algorithm a2c --num-envs 100000000` after compiling (issue 27):
# one (rollout_length, num_envs, 3) float32 array, Pendulum's observations of one rollout
ISSUE_OOM_BYTES = 9_600_000_388


@pytest.fixture
def no_compile(monkeypatch):
    """Make any attempt to run the executor (which compiles) fail the test."""
    def refuse(*args, **kwargs):
        raise AssertionError("the executor ran: the config was not refused before compiling")
    monkeypatch.setattr(trainer, "execute", refuse)
    monkeypatch.setattr(sweeps, "execute", refuse)


def _one_line(err) -> str:
    text = str(err)
    assert "\n" not in text, text
    return text


# ----------------------------------------------------------------------------------------------
# Item 1: memory per run
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("overrides, fields", [
    (dict(num_envs=10**8), ("num_envs=100000000", "rollout_length=8")),
    (dict(num_envs=10**6, rollout_length=1000), ("num_envs=1000000", "rollout_length=1000")),
])
def test_a2c_rollout_batch_is_refused_by_check_train_and_sweep(overrides, fields, no_compile):
    cfg = Config.a2c(**overrides)
    with pytest.raises(RunMemoryError) as info:
        check(cfg)
    line = _one_line(info.value)
    for text in fields + ("GiB per run", "max_weight_bytes=8 GiB", "--max-memory"):
        assert text in line, line
    # the batch counted is at least the one array the issue's run failed to allocate
    assert info.value.part.bytes >= ISSUE_OOM_BYTES * cfg.num_envs * cfg.rollout_length / 8e8
    assert info.value.bytes == info.value.per_run * cfg.num_runs > MAX_WEIGHT_BYTES
    # the weights alone fit: the old check (weights only) let this config through
    assert weight_bytes(cfg, check(cfg.replace(num_envs=16, rollout_length=8))) < MAX_WEIGHT_BYTES
    with pytest.raises(RunMemoryError, match="num_envs="):
        train(cfg, 0)
    with pytest.raises(RunMemoryError, match=r"num_envs=.*\(sweep point actor_lr=0.001\)"):
        sweep(cfg, 0, actor_lr=[1e-3, 3e-3])


def test_the_a2c_batch_grows_with_its_fields_and_the_limit_is_honoured():
    env = check(Config.a2c())
    base = A2C.bytes_per_run(Config.a2c(), env)
    weights = Runner.bytes_per_run(Config.a2c(), env)   # the default: the weights only
    assert base > weights
    bigger = A2C.bytes_per_run(Config.a2c(num_envs=32), env) - weights
    assert bigger == pytest.approx(2 * (base - weights), rel=1e-6)  # all but the weights x E
    check(Config.a2c(num_envs=10**8), max_weight_bytes=2**50)      # a higher limit lets it run


def test_sweep_groups_count_the_a2c_batch():
    """A sweep splits its points into groups of what fits: counted with the batch, not only the
    weights (which would put every point in one group)."""
    cfg = Config.a2c(num_seeds=2, num_envs=4096)
    env = check(cfg)
    per_point = algorithms.runner_class(cfg, env).bytes_per_run(cfg, env) * cfg.num_runs
    assert per_point > 3 * weight_bytes(cfg, env)
    axes = dict(actor_lr=[1e-4, 3e-4, 1e-3])
    plans = sweeps.plan(cfg, axes, None, 2 * per_point)[1]
    assert [len(batch) for batch in plans[0][3]] == [2, 1]
    with pytest.raises(RunMemoryError, match="sweep point"):
        sweeps.check_sweep(cfg, max_weight_bytes=per_point - 1, **axes)


def test_general_ac_counts_its_probe_draws(no_compile):
    cfg = Config(env="lqr-1d", policy="linear", critic="linear", grad_variance_samples=10**9,
                 num_seeds=2, num_repeats=1)
    with pytest.raises(RunMemoryError) as info:
        check(cfg)
    assert "grad_variance_samples=1000000000" in _one_line(info.value)
    assert algorithms.runner_class(cfg, check(cfg.replace(grad_variance_samples=10))) is GeneralAC
    small = cfg.replace(grad_variance_samples=10)
    env = check(small)
    fields = [p.fields for p in GeneralAC.memory_per_run(small, env)]
    # lqr-1d with the linear policy over its horizon: the truth probe runs, and is counted
    assert fields.count(("grad_variance_samples",)) == 1 and ("truth_samples",) in fields
    assert len(fields) == 3


def test_cli_refuses_the_a2c_batch_in_one_line(capsys, no_compile):
    from jaxmvd import run
    code, out, err = _main_in_process(run.main, ["--preset", "a2c", "--num-envs", "100000000"],
                                      capsys)
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1, err
    assert "argument --num-envs:" in lines[0] and "GiB" in lines[0] and "--max-memory" in lines[0]


# ----------------------------------------------------------------------------------------------
# Item 2: fields that do nothing
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("overrides, message", [
    (dict(policy="linear", hidden=(3,)),
     "hidden=(3,) applies to policy or critic 'mlp' only (here policy='linear', critic='rbf'); "
     "leave it at (64, 64)"),
    (dict(hidden=(8,), activation="relu"), "hidden=(8,) applies to policy or critic 'mlp' only"),
    (dict(activation="relu"), "activation='relu' applies to policy or critic 'mlp' only"),
    (dict(policy="linear", critic="linear", rbf_per_dim=5),
     "rbf_per_dim=5 applies to policy or critic 'rbf' only"),
    (dict(policy="mlp", critic="quadratic", rbf_width=0.3),
     "rbf_width=0.3 applies to policy or critic 'rbf' only"),
    (dict(sigma_lr=1e-3), "sigma_lr=0.001 applies to sigma_schedule='learn' only (here 'std')"),
    (dict(switch_epoch=3), "switch_epoch=3 needs a switch_estimator"),
])
def test_fields_that_do_nothing_are_refused(overrides, message):
    with pytest.raises(ValueError) as info:
        Config.paper(**overrides).validate()
    assert message in _one_line(info.value)


@pytest.mark.parametrize("overrides", [
    dict(policy="mlp", hidden=(3,), activation="relu"),
    dict(policy="linear", critic="mlp", hidden=(3,)),
    dict(policy="mlp", critic="rbf", rbf_per_dim=5, rbf_width=0.3),
    dict(sigma_schedule="learn", sigma_lr=1e-3),
])
def test_fields_that_are_used_are_accepted(overrides):
    Config.paper(**overrides).validate()


def test_presets_leave_unused_fields_at_their_defaults():
    for name, preset in (("paper", Config.paper), ("authors", Config.authors_code),
                         ("a2c", Config.a2c), ("none", Config)):
        for env in ("pendulum", "mountaincar", "lqr-1d"):
            preset(env).validate()
    # every field a parametrisation declares exists in Config, with a default
    names = {f.name for f in dataclasses.fields(Config)}
    for module in parametrisations.REGISTRY.values():
        assert set(getattr(module, "FIELDS", ())) <= names


def test_cli_refuses_an_unused_field_in_one_line(capsys, no_compile):
    from jaxmvd import run
    code, out, err = _main_in_process(run.main, ["--hidden", "8", "--activation", "relu"],
                                      capsys)
    lines = err.strip().splitlines()
    assert code == 2 and out == "" and len(lines) == 1, err
    assert "argument --hidden:" in lines[0] and "applies to policy or critic 'mlp'" in lines[0]


# ----------------------------------------------------------------------------------------------
# Item 11: all-NaN medians in Result.summary
# ----------------------------------------------------------------------------------------------
def test_summary_of_an_all_nan_probe_is_nan_without_a_warning_and_noted():
    """MVD's first epoch at zero weights: every probe draw is 0, so the SNR (0/0) is NaN."""
    res = train(Config(env="lqr-1d", estimator="mvd", policy="linear", critic="linear",
                       num_seeds=2, num_repeats=1, epochs=1), 0)
    assert np.isnan(res.grad_snr).all()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        summary = res.summary()
    assert np.isnan(summary["grad_snr_median"])
    assert "grad_snr_median is NaN: grad_snr is NaN at every epoch" in summary["notes"]
    assert np.isfinite(summary["grad_variance_median"])
    assert "grad_variance_median" not in summary["notes"]

    # one finite value among the NaNs: that value, and no note
    snr = res.grad_snr.copy()
    snr[0, 0, 0] = 2.5
    finite = {name: np.ones_like(snr) for name in (
        "probe_cosine", "probe_rel_error", "grad_snr_norm", "probe_bias", "probe_noise_floor",
        "grad_snr_unbiased", "critic_value_error", "grad_cosine", "grad_rel_error")
        if getattr(res, name, None) is not None}
    some = dataclasses.replace(res, grad_snr=snr, **finite)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        summary = some.summary()
    assert summary["grad_snr_median"] == 2.5 and "notes" not in summary

    # every run diverged: NaN, and the note says so
    gone = dataclasses.replace(some, diverged_epoch=np.zeros_like(some.diverged_epoch))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        summary = gone.summary()
    assert np.isnan(summary["grad_variance_median"])
    assert "grad_variance_median is NaN: every run diverged" in summary["notes"]
