"""The executor's XLA compiler options on CPU (`trainer.CPU_COMPILER_OPTIONS`): passed to every
compile of a program on CPU devices, and the results are bit for bit those of XLA's defaults in
all four paper cells (the options change how the program runs, not what it computes); and,
with jaxmvd's small-loop threshold, the paper cells' episode loops compiled into one kernel
each."""
from __future__ import annotations

import jax
import jax.stages
import numpy as np
import pytest

import envs
from jaxmvd import Config, algorithms, sweep, train, trainer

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


@pytest.mark.parametrize("env,est", [("pendulum", "mvd"), ("pendulum", "sf"),
                                     ("mountaincar", "mvd"), ("mountaincar", "sf")])
def test_the_episode_loops_compile_into_small_loop_kernels(monkeypatch, env, est):
    """With jaxmvd's small-loop threshold (`jaxmvd.backend.use_small_loop_kernels`), XLA
    compiles the training episode's blocks and steps and the evaluation episode each into one
    kernel: below the epochs' loop no while loop is left to run thunk by thunk (a scatter, or a
    batched product handed to a library kernel, in a step would keep it there). MountainCar's
    lanes, one a group, compile into one kernel whole."""
    import sys
    from pathlib import Path

    from jaxmvd import backend
    if not backend.small_loop_kernels_on():
        pytest.skip("JAXMVD_SMALL_LOOP_BYTES=0, XLA_FLAGS' own extra options, or JAX started "
                    "before jaxmvd was imported")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import thunks

    compiled = []
    original = jax.stages.Lowered.compile

    def compile(self, compiler_options=None):
        compiled.append(original(self, compiler_options=compiler_options))
        return compiled[-1]
    monkeypatch.setattr(jax.stages.Lowered, "compile", compile)
    trainer.clear_compile_cache()
    cfg = _small(env, est).replace(num_seeds=4)        # 2 lanes a device: batched slot writes
    train(cfg, 0)
    trainer.clear_compile_cache()
    comps, entry = thunks.parse_hlo(compiled[-1].as_text())
    # MountainCar's lanes run one a group (FastAC.lanes_per_group): the groups' loop first
    runner = algorithms.make_runner(cfg, envs.make(env))
    _, groups = trainer.runner_layout(cfg, runner, jax.devices())
    outer = ["program"] + (["lane groups (one after the other)"] if groups > 1 else [])

    def walk(row):
        yield row
        for child in row["children"]:
            yield from walk(child)
    rows = list(walk(thunks.tree(comps, entry, groups=groups > 1)))
    labels = [r["label"] for r in rows]
    if env == "mountaincar":
        # a lane alone (FastAC.grouped_chunk): no library call anywhere in a lane's program,
        # so its groups' loop, epochs and all, is one kernel: no loop is left outside it
        assert labels == ["program"], labels
    else:
        # the program (and its groups' loop), and at most its epochs' loop (a small cell's is
        # one kernel too)
        assert labels in (outer, outer + ["epoch"]), labels
    assert 'xla_cpu_small_call="true"' in compiled[-1].as_text()
