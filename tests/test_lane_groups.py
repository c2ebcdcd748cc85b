"""The paper's fast path on the CPU runs its lanes one a group where vmapped lanes would idle,
on an env whose episodes end early (`FastAC.lanes_per_group`), and the runs come out as those
of vmapped groups."""
from __future__ import annotations

import jax
import numpy as np
import pytest

import envs
from jaxmvd import Config, algorithms, train, trainer

TINY = dict(num_seeds=2, num_repeats=2, epochs=3, episode_length=40, rbf_per_dim=4)


@pytest.mark.parametrize("env,estimator,want", [
    ("mountaincar", "sf", 1),     # episodes end at the goal, each at its own step
    ("mountaincar", "mvd", 1),
    ("pendulum", "mvd", None),    # every episode the same length: vmapped groups
    ("pendulum", "sf", None),
])
def test_one_lane_a_group_where_vmapped_lanes_would_idle(env, estimator, want):
    cfg = Config.paper(env, estimator)
    runner = algorithms.make_runner(cfg, envs.make(env))
    assert runner.lanes_per_group(cfg, jax.devices()) == want
    two = jax.devices()[:1] * 2                        # the layout on 2 devices of its kind
    assert trainer.runner_layout(cfg, runner, two) == ((30, 15) if want == 1 else (30, 1))


@pytest.mark.parametrize("estimator", ["mvd", "sf"])
def test_the_runs_do_not_depend_on_the_group(estimator):
    """One lane a group (the default here; its RBF values inline and its probe's draws one
    after the other, `FastAC.grouped_chunk`) against one vmapped group (the library's dots,
    the draws vmapped): the same runs, to float32 rounding (XLA orders a few sums
    differently)."""
    cfg = Config.paper("mountaincar", estimator, **TINY)
    env = trainer.check(cfg)
    runner = algorithms.make_runner(cfg, env)
    keys = trainer.run_keys(0, cfg.num_seeds, cfg.num_repeats)
    devices = jax.devices()[:1]
    alone = train(cfg, 0, devices=devices)
    assert trainer.runner_layout(cfg, runner, devices) == (4, 4)
    vmapped, *_ = trainer.execute(cfg, keys, env, runner, devices=devices, group_lanes=4)
    for name in ("returns", "eval_returns", "grad_variance", "episode_length"):
        got = np.asarray(getattr(alone, name)).reshape(vmapped[name].shape)
        np.testing.assert_allclose(got, vmapped[name], rtol=2e-4, atol=1e-5, err_msg=name)
