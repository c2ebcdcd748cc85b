"""The test session's settings, read before any test module imports JAX.

The suite compiles a few hundred small XLA programs and runs each for a few epochs, so on a CPU
most of its time is LLVM optimising machine code that then runs for milliseconds. The tests
compile with LLVM's lowest optimisation level (`--xla_backend_optimization_level=0`), which
leaves XLA's own graph passes and what every program computes as they are; every comparison in
the suite is between programs compiled here alike (or subprocesses that choose their own
XLA_FLAGS), or against NumPy and closed forms with tolerances. Users, the commands and the
benchmarks compile with XLA's defaults, and so do the tests that train long enough for the
optimised code to pay for itself (the `optimized` fixture). A value of the flag in XLA_FLAGS is
kept.
"""
import os

_FLAG = "--xla_backend_optimization_level"
if _FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_FLAG}=0".strip()

import pytest  # noqa: E402

# XLA's own default (what users get): for the tests whose programs run long enough that LLVM's
# optimisation pays for itself (a per-compile option wins over XLA_FLAGS).
OPTIMIZED = {"xla_backend_optimization_level": 3}


@pytest.fixture
def optimized(monkeypatch):
    """The trainer's programs compiled as users get them (`OPTIMIZED`), for this test."""
    from jaxmvd import trainer
    monkeypatch.setattr(trainer, "CPU_COMPILER_OPTIONS",
                        {**trainer.CPU_COMPILER_OPTIONS, **OPTIMIZED})
    trainer.clear_compile_cache()   # its programs' cache keys do not hold the options
    yield
    trainer.clear_compile_cache()
