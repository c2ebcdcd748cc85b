"""jaxmvd.sweep: points equal train's runs, one computation per static combination, the
in-process cache of compiled programs, memory groups, one-line errors, the SweepResult API; and
(in subprocesses) one CPU device per core at import and the persistent compilation cache."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

import envs  # noqa: F401  (first: it silences the line mujoco prints when brax is imported)
from jaxmvd import Config, SweepResult, sweep, train
from jaxmvd import trainer
from jaxmvd.result import TRUTH_FIELDS, Result

ROOT = Path(__file__).resolve().parents[1]
# 2 seeds x 1 repeat x 3 epochs of 30 steps, 4^3 features: a compile of a few seconds.
TINY = Config(env="pendulum", estimator="mvd", num_seeds=2, num_repeats=1, epochs=3,
              episode_length=30, rbf_per_dim=4, rbf_width=0.3, actor_lr=1e-3, critic_lr=0.05)
LRS, GAMMAS = [1e-3, 3e-2], [0.9, 0.99]
_CACHE: dict = {}


def grid() -> SweepResult:
    """estimator (static: 2 computations) x actor_lr x gamma (leaves: vmapped)."""
    if "grid" not in _CACHE:
        _CACHE["grid"] = sweep(TINY, jax.random.key(0), estimator=["sf", "mvd"], actor_lr=LRS,
                               gamma=GAMMAS)
    return _CACHE["grid"]


def test_grid_shapes_and_axes():
    g = grid()
    assert g.shape == (2, 2, 2)
    assert g.axes == dict(estimator=("sf", "mvd"), actor_lr=tuple(LRS), gamma=tuple(GAMMAS))
    assert g.returns.shape == g.eval_returns.shape == g.grad_variance.shape == (2, 2, 2, 2, 1, 3)
    assert g.diverged_epoch.shape == (2, 2, 2, 2, 1)
    assert g.actor_weights.shape == (2, 2, 2, 2, 1, 4**3)
    # every Result array, less sigma_grad_variance (sigma is not learned here: None in Result),
    # the general path's per-action variance and the gradient truth (no exact gradient here)
    assert set(g.arrays) == set(Result.array_fields()) - {
        "sigma_grad_variance", "grad_variance_per_action", "env_steps", *TRUTH_FIELDS}
    assert g.sigma.shape == g.returns.shape
    assert g.timings["computations"] == 2
    assert np.all(np.isfinite(g.returns))
    # Each axis changes the runs.
    assert not np.allclose(g.returns[:, 0], g.returns[:, 1])
    assert not np.allclose(g.returns[:, :, 0], g.returns[:, :, 1])
    assert not np.allclose(g.returns[0], g.returns[1])


@pytest.mark.parametrize("estimator,lr,gamma", [("sf", 3e-2, 0.9), ("mvd", 1e-3, 0.99)])
def test_point_equals_train_of_that_config(estimator, lr, gamma):
    point = grid().point(estimator=estimator, actor_lr=lr, gamma=gamma)
    cfg = TINY.replace(estimator=estimator, actor_lr=lr, gamma=gamma)
    alone = train(cfg, jax.random.key(0))
    assert point.config == cfg
    for name in ("returns", "eval_returns", "grad_variance"):
        np.testing.assert_allclose(getattr(point, name), getattr(alone, name), rtol=1e-4,
                                   atol=1e-4, err_msg=name)
    for name in ("actor_weights", "critic_weights"):
        np.testing.assert_allclose(getattr(point, name), getattr(alone, name), rtol=1e-3,
                                   atol=1e-6, err_msg=name)
    np.testing.assert_array_equal(point.diverged_epoch, alone.diverged_epoch)
    assert point.env_info == alone.env_info


def test_points_share_the_root_key():
    """Common random numbers: at epoch 0 the weights are zero, so the variance probe (drawn
    before anything is updated) sees the same state and noise at every actor_lr."""
    g = grid()
    np.testing.assert_allclose(g.grad_variance[:, 0, :, :, :, 0],
                               g.grad_variance[:, 1, :, :, :, 0], rtol=1e-5)


def test_summary_best_and_csv(tmp_path):
    g = grid()
    rows = g.summary(last=2)
    assert len(rows) == 8
    assert [(r["estimator"], r["actor_lr"], r["gamma"]) for r in rows[:3]] == [
        ("sf", 1e-3, 0.9), ("sf", 1e-3, 0.99), ("sf", 3e-2, 0.9)]
    point = g.point(estimator="mvd", actor_lr=3e-2, gamma=0.9)
    assert rows[6]["reward_mean"] == point.summary(last=2)["reward_mean"]
    best = g.best(last=2)
    assert best["reward_mean"] == max(r["reward_mean"] for r in rows)
    per = g.best(by="estimator", last=2)
    assert set(per) == {"sf", "mvd"}
    assert per["sf"]["reward_mean"] == max(r["reward_mean"] for r in rows if r["estimator"] == "sf")
    low = g.best("grad_variance_median", minimize=True)
    assert low["grad_variance_median"] == min(r["grad_variance_median"] for r in g.summary())
    g.to_csv(tmp_path / "s.csv")
    with open(tmp_path / "s.csv") as f:
        table = list(csv.DictReader(f))
    assert len(table) == 8 and list(table[0])[:3] == ["estimator", "actor_lr", "gamma"]
    np.testing.assert_allclose(float(table[0]["reward_mean"]), g.summary()[0]["reward_mean"])
    with pytest.raises(ValueError, match="needs a value for the axis gamma"):
        g.point(estimator="sf", actor_lr=1e-3)
    with pytest.raises(ValueError, match="not on the axis"):
        g.point(estimator="sf", actor_lr=5e-3, gamma=0.9)
    with pytest.raises(ValueError, match="not an axis"):
        g.point(critic_lr=1.0)


# ----------------------------------------------------------------------------------------------
# No recompiles
# ----------------------------------------------------------------------------------------------
def test_second_call_with_other_leaf_values_compiles_nothing():
    cfg = TINY.replace(num_seeds=3, epochs=2)
    first = train(cfg, jax.random.key(0))
    assert first.timings["compile_seconds"] > 0
    # Python floats, NumPy float64s and float32s: the same program.
    again = train(cfg.replace(actor_lr=np.float64(2e-3), gamma=np.float32(0.95), critic_lr=0.01,
                              sigma_init=1, rbf_width=0.5), jax.random.key(1))
    assert again.timings["compile_seconds"] == 0.0
    assert not np.allclose(again.returns, first.returns)
    # A static field is another program.
    other = train(cfg.replace(epochs=3), jax.random.key(0))
    assert other.timings["compile_seconds"] > 0
    # A sweep whose computations have been compiled before compiles nothing either.
    before = grid()
    again = sweep(TINY, 0, estimator=["sf", "mvd"], actor_lr=[1e-4, 2e-4], gamma=[0.5, 0.6])
    assert again.timings["compile_seconds"] == 0.0 and before.timings["compile_seconds"] > 0
    assert not np.allclose(again.returns, before.returns)


def test_an_equal_env_object_reuses_the_program():
    cfg = TINY.replace(num_seeds=3, epochs=2)   # the program the test above compiles
    train(cfg, 0)
    assert train(cfg, 0, env=envs.make("pendulum")).timings["compile_seconds"] == 0.0
    other = train(cfg, 0, env=envs.make("pendulum", max_torque=1.0))
    assert other.timings["compile_seconds"] > 0


# ----------------------------------------------------------------------------------------------
# Memory
# ----------------------------------------------------------------------------------------------
def test_large_sweep_runs_in_groups_that_fit():
    cfg = TINY.replace(estimator="sf", epochs=2)
    per_point = 2 * 4 * 4**3 * cfg.num_runs
    whole = sweep(cfg, jax.random.key(0), actor_lr=[1e-3, 1e-2, 3e-2])
    grouped = sweep(cfg, jax.random.key(0), actor_lr=[1e-3, 1e-2, 3e-2],
                    max_weight_bytes=2 * per_point)
    assert whole.timings["computations"] == 1 and grouped.timings["computations"] == 2
    np.testing.assert_allclose(grouped.returns, whole.returns, rtol=1e-4, atol=1e-4)


def test_sweep_whose_point_does_not_fit_is_refused_before_compiling():
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"GiB, more than max_weight_bytes") as info:
        sweep(TINY, 0, actor_lr=[1e-3, 1e-2], max_weight_bytes=100)
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="rbf_per_dim=400"):
        sweep(TINY.replace(num_seeds=10, num_repeats=3), 0, rbf_per_dim=[4, 400])
    assert time.perf_counter() - t0 < 2.0


# ----------------------------------------------------------------------------------------------
# Bad axes: one line, before compiling
# ----------------------------------------------------------------------------------------------
BAD_AXES = [
    (dict(actor_rate=[1e-3]), "unknown sweep axis 'actor_rate'"),
    (dict(actor_lr=[]), "actor_lr=[] is empty"),
    (dict(actor_lr=[1e-3, 0.001]), "lists the value 0.001 twice"),
    (dict(actor_lr=[1e-3, -1.0]), "actor_lr=-1.0 must be >= 0"),
    (dict(estimator=["sf", "reinforce"]), "unknown estimator 'reinforce'"),
    (dict(env=["pendulum", "cartpole"]), "unknown env 'cartpole'"),
    (dict(gamma=0.9), "must be a list of values"),
    (dict(estimator="sf"), "must be a list of values"),
    (dict(epochs=[2, 0]), "epochs=0 must be an integer >= 1"),
    (dict(), "needs at least one axis"),
]


@pytest.mark.parametrize("axes,text", BAD_AXES, ids=[t for _, t in BAD_AXES])
def test_bad_axes_raise_one_line_before_compiling(axes, text):
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as info:
        sweep(TINY, jax.random.key(0), **axes)
    assert time.perf_counter() - t0 < 2.0
    assert text in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_axis_wins_over_the_config_value():
    g = sweep(TINY.replace(actor_lr=-5.0), 0, actor_lr=[1e-3])   # TINY's static fields
    assert g.point().config.actor_lr == 1e-3


def test_static_axis_that_changes_sizes_is_padded():
    g = sweep(TINY.replace(estimator="sf"), 0, epochs=[2, 3])
    assert g.returns.shape == (2, 2, 1, 3)
    assert np.all(np.isnan(g.returns[0, ..., 2])) and np.all(np.isfinite(g.returns[1]))
    assert g.point(epochs=2).returns.shape == (2, 1, 2)


# ----------------------------------------------------------------------------------------------
# In fresh processes: all cores, the one-core warning, the persistent compilation cache
# ----------------------------------------------------------------------------------------------
def _python(code: str, timeout=240, **env):
    full = dict(os.environ, PYTHONPATH=str(ROOT), **env)
    for name in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES", "JAX_PLATFORMS"):
        if name not in env:
            full.pop(name, None)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=full, cwd=ROOT, timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


CORES = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
TRAIN_TWICE = """
import jax{first}
import jaxmvd
from jaxmvd import Config, train
cfg = Config(num_seeds=1, num_repeats=1, epochs=1, episode_length=5, rbf_per_dim=3)
train(cfg, 0); train(cfg.replace(actor_lr=0.1), 0)
print(len(jax.devices()))
"""


def test_import_uses_one_cpu_device_per_core():
    proc = _python("import jaxmvd, jax; print(len(jax.devices()))")
    assert int(proc.stdout.split()[-1]) == CORES
    chosen = _python("import jaxmvd, jax; print(len(jax.devices()))",
                     XLA_FLAGS="--xla_force_host_platform_device_count=1")
    assert int(chosen.stdout.split()[-1]) == 1


@pytest.mark.skipif(CORES < 2, reason="one core: nothing to warn about")
def test_jax_started_first_warns_once_in_one_line():
    proc = _python(TRAIN_TWICE.format(first="; jax.devices()"))
    assert proc.stdout.split()[-1] == "1"
    lines = [ln for ln in proc.stderr.splitlines() if "jaxmvd: JAX started with 1 CPU device" in ln]
    assert len(lines) == 1, proc.stderr
    assert f"--xla_force_host_platform_device_count={CORES}" in lines[0]
    # A count the user chose is not warned about.
    chosen = _python(TRAIN_TWICE.format(first=""), JAX_NUM_CPU_DEVICES="1")
    assert chosen.stdout.split()[-1] == "1" and "JAX started with" not in chosen.stderr


PERSISTENT = """
import json, sys
import jaxmvd
from jaxmvd import Config, train
jaxmvd.enable_compilation_cache(sys.argv[1])
r = train(Config(num_seeds=1, num_repeats=1, epochs=1, episode_length=5, rbf_per_dim=3), 0)
print(json.dumps(r.timings))
"""


def test_persistent_compilation_cache_is_written_then_read(tmp_path):
    def run():
        full = dict(os.environ, PYTHONPATH=str(ROOT))
        proc = subprocess.run([sys.executable, "-c", PERSISTENT, str(tmp_path / "cache")],
                              capture_output=True, text=True, env=full, cwd=ROOT, timeout=240)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return json.loads(proc.stdout.splitlines()[-1])

    run()
    entries = sorted(p.name for p in (tmp_path / "cache").iterdir())
    assert any(name.startswith("jit_grouped_chunk") for name in entries), entries
    run()  # every executable is found: nothing new is written
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == entries


def test_a_sweeps_groups_are_trains_program_for_one_point(monkeypatch):
    """Each group of a sweep's lanes holds one point's share of a device, the lanes a `train`
    call of that point gives each device, so the sweep compiles train's per-group program;
    unless that would pad more lanes than groups of at most GROUP_LANES."""
    seen = []
    layout = trainer.lane_layout

    def spy(*args):
        seen.append(layout(*args))
        return seen[-1]

    monkeypatch.setattr(trainer, "lane_layout", spy)
    devices = jax.devices()[:1]
    cfg = TINY.replace(num_seeds=3)            # 3 runs a point: one group of 3 lanes in train
    train(cfg, jax.random.key(0), devices=devices)
    sweep(cfg, jax.random.key(0), devices=devices, actor_lr=[1e-3, 3e-3, 1e-2, 3e-2])
    assert seen == [(3, 1), (12, 4)]           # the sweep: 4 groups of 3 lanes, one point each
    # MountainCar's fast path asks for one lane a group on the CPU (FastAC.lanes_per_group):
    # train and the sweep both run groups of one lane.
    seen.clear()
    car = TINY.replace(env="mountaincar", num_seeds=3)
    train(car, jax.random.key(0), devices=devices)
    sweep(car, jax.random.key(0), devices=devices, actor_lr=[1e-3, 3e-3])
    assert seen == [(3, 3), (6, 6)]
    # The paper's 5 x 30 runs on 2 devices: 5 groups of 15 a device, train's 15.
    assert layout(150, 30, 2) == (150, 5) and layout(30, 30, 2) == (30, 1)
    # Where train's share would pad more (3 runs on 2 devices: 2 a device), the plain groups.
    assert layout(6, 3, 2) == (6, 1)
    # Large points keep groups of at most GROUP_LANES, as train does.
    assert layout(6000, 3000, 2) == trainer.layout(6000, 2, trainer.GROUP_LANES) == (6016, 94)
    assert trainer.group_lanes(3000, 2) == trainer.GROUP_LANES
