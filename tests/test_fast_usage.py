"""A command line that answers at once (issue 26): every `python -m jaxmvd.*` command parses and
checks its flags before JAX (brax, mujoco) is imported, `import jaxmvd` and `import envs` import
no JAX, and the flags' allowed values are the registries' own."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("jax", "jaxlib", "brax", "mujoco", "optax")

# (command, bad flags, text of the one line) -- choices, ranges, env ids, the commands' own
USAGE_ERRORS = [
    ("run", ["--env", "pendulum", "--policy", "foo"], "argument --policy: invalid choice"),
    ("run", ["--estimator", "sf,foo"], "unknown estimator 'foo'"),
    ("run", ["--env", "nope"], "unknown env 'nope'"),
    ("run", ["--seeds", "0"], "num_seeds=0 must be an integer >= 1"),
    ("run", ["--gamma", "1.5"], "gamma=1.5 must be <= 1.0"),
    ("run", ["--grad-variance-samples", "1"], "grad_variance_samples=1 must be 0"),
    ("run", ["--grad-variance-samples", "-2"], "grad_variance_samples=-2 must be 0"),
    ("run", ["--seed", "-1"], "argument --seed"),
    ("run", ["--num-processes", "2"], "an explicit launch needs --coordinator"),
    ("grid", ["--actor-lr", "1e-4,-1"], "actor_lr=-1.0 must be >= 0.0"),
    ("grid", ["--activation", "tanh,sigmoid"], "'sigmoid' is not one of tanh, relu"),
    ("reproduce", ["--fidelity", "--seed", "4294967295"], "--fidelity uses seed"),
    ("reproduce", ["--grad-variance-samples", "0"], "turns off the variance probe"),
    ("study", ["--pilot-lrs", "1e-4,x"], "--pilot-lrs"),
    ("omission", ["--tasks", "atari"], "argument --tasks"),
    ("omission", ["--q-sources", "critic,oracle"], "'oracle' is unknown; allowed: critic, rollout"),
    ("truth", ["--envs", "lqr-1d,nope"], "'nope' is unknown; allowed: lqr-1d, lqr-4x2"),
    ("truth", ["--draws", "1"], "draws=1 must be >= 2"),
]


def _python(args, **env):
    full = dict(os.environ, PYTHONPATH=str(ROOT), **env)
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT,
                          env=full, timeout=120)


def _imported(stderr: str) -> set:
    """The top-level packages `python -X importtime` reports as imported."""
    return {line.rsplit("|", 1)[-1].strip().split(".")[0] for line in stderr.splitlines()
            if line.startswith("import time:")}


@pytest.mark.parametrize("command, argv, text", USAGE_ERRORS,
                         ids=[f"{c} {' '.join(a)}" for c, a, _ in USAGE_ERRORS])
def test_a_usage_error_is_one_line_exit_2_before_jax(command, argv, text):
    proc = _python(["-X", "importtime", "-m", f"jaxmvd.{command}", *argv])
    imported = _imported(proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("import time:")]
    assert proc.returncode == 2 and proc.stdout == "", (proc.returncode, proc.stdout, lines)
    assert len(lines) == 1 and text in lines[0] and "(see --help)" in lines[0], lines
    assert "jaxmvd" in imported and not imported & set(HEAVY), imported & set(HEAVY)


MAIN_WITH_BAD_FLAGS = """
import sys
from jaxmvd.{command} import main
try:
    code = main({argv!r})
except SystemExit as stop:
    code = stop.code
print(code, sorted(m for m in {heavy!r} if m in sys.modules))
"""


@pytest.mark.parametrize("command, argv", [("run", ["--policy", "foo"]),
                                           ("run", ["--seeds", "0"]),
                                           ("grid", ["--gamma", "0.5,2"])])
def test_main_called_in_process_refuses_before_importing_jax(command, argv):
    proc = _python(["-c", MAIN_WITH_BAD_FLAGS.format(command=command, argv=argv, heavy=HEAVY)])
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["2", "[]"], (proc.stdout, proc.stderr)
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_import_jaxmvd_and_envs_import_no_jax_yet_keep_every_name():
    code = ("import sys, jaxmvd, envs, jaxmvd.fields, jaxmvd.cli; "
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules)); "
            "print(sorted(set(jaxmvd.__all__) - set(dir(jaxmvd)))); "
            "print(envs.NAMES == tuple(envs.ids.BUILT_IN)); "
            "from jaxmvd import Config, train, sweep, Result, ESTIMATORS; "
            "print('jax' in sys.modules, Config.__module__, train.__module__, sweep.__module__)")
    out = _python(["-c", code], JAX_PLATFORMS="cpu").stdout.splitlines()
    assert out[:3] == ["[]", "[]", "True"], out
    assert out[3] == "True jaxmvd.config jaxmvd.trainer jaxmvd.sweeps", out


def test_import_jaxmvd_asks_jax_for_every_core_through_the_environment():
    """JAX imported after jaxmvd (not by it) starts with one CPU device per core, and the
    variable jaxmvd set is taken back out once jaxmvd's own modules start JAX."""
    code = ("import os, jaxmvd, jax; n = len(jax.devices()); "
            "jaxmvd.Config; print(n, os.environ.get('JAX_NUM_CPU_DEVICES'))")
    env = {k: v for k, v in os.environ.items()
           if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES", "JAX_PLATFORMS")}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env=dict(env, PYTHONPATH=str(ROOT)), timeout=120)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert proc.stdout.split() == [str(cores), "None"], proc.stderr


SMALL_LOOP_PROBE = (
    "import os, sys, jaxmvd; from jaxmvd import backend; before = os.environ.get('XLA_FLAGS'); "
    "import jax, jax.numpy as jnp; backend.start_backend(); "
    "f = lambda x: jax.lax.fori_loop(0, 50, lambda i, v: jnp.sin(v) * 1.5, x); "
    "text = jax.jit(f).lower(jnp.ones((15, 64))).compile().as_text(); "
    "print(before); print(os.environ.get('XLA_FLAGS')); "
    "print(text.count('xla_cpu_small_call'), backend.small_loop_kernels_on())")


def _probe_small_loops(**env):
    base = {k: v for k, v in os.environ.items()
            if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES", "JAXMVD_SMALL_LOOP_BYTES")}
    base = {k: v for k, v in dict(base, **env).items() if v is not None}
    proc = subprocess.run([sys.executable, "-c", SMALL_LOOP_PROBE], capture_output=True,
                          text=True, cwd=ROOT, env=dict(base, PYTHONPATH=str(ROOT)), timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.splitlines(), [ln for ln in proc.stderr.splitlines()
                                      if ln.startswith("jaxmvd")]


def test_import_jaxmvd_compiles_small_loops_into_one_kernel_then_restores_xla_flags():
    """`import jaxmvd` raises XLA's small-loop threshold through XLA_FLAGS (read when the backend
    starts: the loop of 50 steps is then one kernel), and takes the flag back out after; 0
    keeps XLA's default (no kernel for this loop), a user's own extra options are left alone,
    and a bad value is one line and XLA's default."""
    out, err = _probe_small_loops()
    flag = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1073741824"
    assert out == [flag, "None", "1 True"] and not err, (out, err)
    out, err = _probe_small_loops(JAXMVD_SMALL_LOOP_BYTES="0")
    assert out == ["None", "None", "0 False"] and not err, (out, err)
    own = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=0"
    out, err = _probe_small_loops(XLA_FLAGS=own)
    assert out == [own, own, "0 False"] and not err, (out, err)
    out, err = _probe_small_loops(JAXMVD_SMALL_LOOP_BYTES="lots")
    assert out == ["None", "None", "0 False"], out
    assert err == ["jaxmvd: JAXMVD_SMALL_LOOP_BYTES='lots' must be an integer >= 0 (bytes; 0 "
                   "keeps XLA's default); XLA's default threshold is kept"], err


def test_the_flags_offer_the_registries_names():
    """The jax-free names the parser offers before a registry is imported are the registry's
    own once it is (jaxmvd.fields.check_built_in refuses a registry that differs at import)."""
    from jaxmvd import algorithms, estimators, optim, parametrisations
    from jaxmvd import config, fields
    from jaxmvd.parametrisations import mlp

    # the live registries start with the built-in names; another test of this process may
    # have registered more (tests/reinforce_algorithm.py), which the flags then offer too
    for kind, live, built_in in (("estimator", estimators.names(), fields.ESTIMATORS),
                                 ("algorithm", algorithms.names(), fields.ALGORITHMS),
                                 ("optimizer", optim.names(), fields.OPTIMIZERS)):
        assert fields.registered(kind) == live and live[:len(built_in)] == built_in, kind
    assert fields.registered("parametrisation") == parametrisations.names()
    assert fields.registered("activation") == mlp.ACTIVATIONS == fields.ACTIVATIONS
    assert fields.registered("preset") == tuple(config.PRESETS)
    with pytest.raises(ImportError, match="differ"):
        fields.check_built_in("optimizer", ("sgd", "adam"))


def test_the_usage_error_benchmark_times_every_command():
    # benchmarks/usage_error.py (issue 26's 1 s target) must time every `python -m jaxmvd.X`
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import usage_error
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    mains = {f"jaxmvd.{p.stem}" for p in (ROOT / "jaxmvd").glob("*.py")
             if 'if __name__ == "__main__"' in p.read_text()}
    assert set(usage_error.COMMANDS) == mains
    assert usage_error.imports_jax(["-c", "import jax"])
    assert not usage_error.imports_jax(["-c", "import json"])
