"""The test session's settings, read before any test module imports JAX.

The suite compiles a few hundred small XLA programs and runs each for a few epochs, so on a CPU
most of its time is LLVM optimising machine code that then runs for milliseconds. The tests
compile with LLVM's lowest optimisation level (`--xla_backend_optimization_level=0`), which
leaves XLA's own graph passes and what every program computes as they are; every comparison in
the suite is between programs compiled here alike (or subprocesses that choose their own
XLA_FLAGS), or against NumPy and closed forms with tolerances. Users, the commands and the
benchmarks compile with XLA's defaults. A value of the flag in XLA_FLAGS is kept.
"""
import os

_FLAG = "--xla_backend_optimization_level"
if _FLAG not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {_FLAG}=0".strip()
