"""The executor's XLA compiler options on CPU (`trainer.CPU_COMPILER_OPTIONS`): passed to every
compile of a program on CPU devices, and the results are bit for bit those of XLA's defaults in
all four paper cells (the options change how the program runs, not what it computes)."""
from __future__ import annotations

import jax
import jax.stages
import numpy as np
import pytest

from jaxmvd import Config, sweep, train, trainer

FIELDS = ("returns", "eval_returns", "grad_variance", "actor_weights", "critic_weights")


@pytest.fixture
def seen(monkeypatch):
    """The compiler_options of every Lowered.compile call."""
    calls = []
    original = jax.stages.Lowered.compile

    def compile(self, compiler_options=None):
        calls.append(compiler_options)
        return original(self, compiler_options=compiler_options)
    monkeypatch.setattr(jax.stages.Lowered, "compile", compile)
    return calls


def _small(env, est):
    return Config.paper(env, est, num_seeds=2, num_repeats=1, epochs=4, episode_length=24)


def test_cpu_programs_compile_with_the_options(seen):
    trainer.clear_compile_cache()
    train(_small("pendulum", "mvd"), 0)
    sweep(_small("pendulum", "sf"), 0, actor_lr=[1e-4, 2e-4])
    assert len(seen) >= 2 and all(o == trainer.CPU_COMPILER_OPTIONS for o in seen)
    assert trainer.CPU_COMPILER_OPTIONS == {"xla_cpu_copy_insertion_use_region_analysis": True}


@pytest.mark.parametrize("env,est", [("pendulum", "mvd"), ("pendulum", "sf"),
                                     ("mountaincar", "mvd"), ("mountaincar", "sf")])
def test_options_leave_the_results_bit_for_bit(monkeypatch, seen, env, est):
    cfg = _small(env, est)
    trainer.clear_compile_cache()
    with_options = train(cfg, 3)
    monkeypatch.setattr(trainer, "CPU_COMPILER_OPTIONS", {})
    trainer.clear_compile_cache()
    defaults = train(cfg, 3)
    trainer.clear_compile_cache()
    assert seen[0] == {"xla_cpu_copy_insertion_use_region_analysis": True}
    assert seen[-1] is None                       # XLA's defaults the second time
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(with_options, name), getattr(defaults, name),
                                      err_msg=name)
