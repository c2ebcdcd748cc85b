"""How jaxmvd uses JAX's machinery: one CPU device per core, and the persistent compilation cache.

- `use_all_cores()` (run by `import jaxmvd`): the trainer shards its runs over the devices, and
  JAX's CPU backend starts with one device unless told otherwise, so jaxmvd sets JAX's
  `jax_num_cpu_devices` to the number of usable cores: where JAX is not imported yet, through
  the environment (JAX_NUM_CPU_DEVICES, which JAX reads when it is imported; `start_jax` takes
  it back out once JAX has read it), else in JAX's config. It does so only while JAX's backend
  has not started and the user has chosen no count (XLA_FLAGS'
  --xla_force_host_platform_device_count, jax_num_cpu_devices / JAX_NUM_CPU_DEVICES, or
  JAX_PLATFORMS without "cpu").
- `use_small_loop_kernels()` (run by `import jaxmvd`): XLA's CPU backend runs a compiled program
  as a sequence of thunks, one per fusion, dot or copy, each with a fixed dispatch cost; a loop
  whose body is small (a step of an episode) pays that cost many times a step. XLA compiles a
  while loop that accesses fewer bytes than its `xla_cpu_small_while_loop_byte_threshold`
  (and holds no scatter, sort, library-called dot or YNN fusion, nested loops included) into one
  native kernel instead (MountainCar's lanes: `FastAC.grouped_chunk`); its default
  threshold takes almost no loop. jaxmvd raises it to `small_loop_bytes()` (2^30, or
  $JAXMVD_SMALL_LOOP_BYTES; 0 keeps XLA's default) through XLA_FLAGS'
  --xla_backend_extra_options, which XLA reads when JAX's backend starts, so only while the
  backend has not started and XLA_FLAGS sets no --xla_backend_extra_options of its own. The
  kernels compute the same operations, but the order of some float operations differs, so
  results differ in their last bits from XLA's default (benchmarks/results/HISTORY.md).
  `start_backend()` takes the flag back out of the environment once the backend has read it.
- `start_jax()`: import JAX (jaxmvd's modules that use it are imported after it).
- `one_core_warning()`: the line `train` warns with, once, when JAX started with one CPU device
  on a multi-core machine anyway (JAX was used before jaxmvd was imported).
- `enable_compilation_cache(path=None)`: JAX's persistent compilation cache in a per-user folder
  ($XDG_CACHE_HOME/jaxmvd, else ~/.cache/jaxmvd), so that a new process reuses the executables
  an earlier one compiled. The command-line programs turn it on unless --no-compile-cache is
  given or JAXMVD_NO_COMPILE_CACHE is set to anything but "" or "0".
"""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional

NO_CACHE_VARIABLE = "JAXMVD_NO_COMPILE_CACHE"
SMALL_LOOP_VARIABLE = "JAXMVD_SMALL_LOOP_BYTES"
SMALL_LOOP_OPTION = "xla_cpu_small_while_loop_byte_threshold"
EXTRA_OPTIONS_FLAG = "--xla_backend_extra_options"
DEFAULT_SMALL_LOOP_BYTES = 1 << 30
# XLA_FLAGS as it was before use_small_loop_kernels added its flag (None: it added none).
_flags_before: Optional[str] = None
_flags_set: Optional[str] = None
DEVICE_COUNT_FLAG = "xla_force_host_platform_device_count"
DEVICE_COUNT_VARIABLE = "JAX_NUM_CPU_DEVICES"
# The value use_all_cores put into the environment for JAX to read (None: it put none there).
_set_in_environment: Optional[str] = None


def cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def user_chose_devices() -> bool:
    """Whether the user set a CPU device count, or pointed JAX at platforms without the CPU."""
    if DEVICE_COUNT_FLAG in os.environ.get("XLA_FLAGS", ""):
        return True
    jax = sys.modules.get("jax")
    if _set_in_environment is None and (os.environ.get(DEVICE_COUNT_VARIABLE) or (
            jax is not None and jax.config.jax_num_cpu_devices >= 0)):
        return True
    platforms = os.environ.get("JAX_PLATFORMS") or (jax and jax.config.jax_platforms) or ""
    return bool(platforms) and "cpu" not in platforms.lower().split(",")


def use_all_cores() -> bool:
    """Set jax_num_cpu_devices to the number of cores (in the environment where JAX is not
    imported), if JAX's backend has not started and the user chose no device count; True when
    it did."""
    global _set_in_environment
    n = cores()
    if n <= 1 or _set_in_environment is not None or user_chose_devices():
        return _set_in_environment is not None
    jax = sys.modules.get("jax")
    if jax is None:
        _set_in_environment = os.environ[DEVICE_COUNT_VARIABLE] = str(n)
        return True
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except Exception:  # the backend has started: it keeps the devices it has
        return False
    return True


def small_loop_bytes() -> int:
    """The small-loop threshold in bytes: $JAXMVD_SMALL_LOOP_BYTES (an integer >= 0; 0: XLA's
    default), else DEFAULT_SMALL_LOOP_BYTES. A value that is not such an integer is a one-line
    ValueError (`use_small_loop_kernels` prints it as one line and keeps XLA's default)."""
    text = os.environ.get(SMALL_LOOP_VARIABLE, "").strip()
    if not text:
        return DEFAULT_SMALL_LOOP_BYTES
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise ValueError(f"{SMALL_LOOP_VARIABLE}={text!r} must be an integer >= 0 (bytes; 0 "
                         "keeps XLA's default)")
    return value


def backend_started() -> bool:
    """Whether JAX's backend has started (XLA has then read XLA_FLAGS)."""
    jax = sys.modules.get("jax")
    if jax is None:
        return False
    try:
        from jax._src import xla_bridge
        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):   # another JAX: assume it has
        return True


def use_small_loop_kernels() -> bool:
    """Ask XLA to compile small loops into one kernel each (the module's docstring), if JAX's
    backend has not started, XLA_FLAGS has no --xla_backend_extra_options and the threshold is
    not 0; True when it did (or had)."""
    global _flags_before, _flags_set
    if _flags_set is not None:
        return True
    try:
        n = small_loop_bytes()
    except ValueError as err:   # at import: one line, and XLA's default
        print(f"jaxmvd: {err}; XLA's default threshold is kept", file=sys.stderr)
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    if n == 0 or EXTRA_OPTIONS_FLAG in flags or backend_started():
        return False
    _flags_before = os.environ.get("XLA_FLAGS")
    _flags_set = os.environ["XLA_FLAGS"] = (
        f"{flags} {EXTRA_OPTIONS_FLAG}={SMALL_LOOP_OPTION}={n}".strip())
    return True


def small_loop_kernels_on() -> bool:
    """Whether `use_small_loop_kernels` set jaxmvd's small-loop threshold in this process."""
    return _flags_set is not None


def start_backend():
    """Start JAX's backend (`jax.devices()`), which reads XLA_FLAGS; then XLA_FLAGS is put back
    as it was before `use_small_loop_kernels`, so that a child process chooses its own. Returns
    the devices."""
    global _flags_before
    jax = start_jax()
    devices = jax.devices()
    if _flags_set is not None and os.environ.get("XLA_FLAGS") == _flags_set:
        if _flags_before is None:
            del os.environ["XLA_FLAGS"]
        else:
            os.environ["XLA_FLAGS"] = _flags_before
    return devices


def start_jax():
    """Import JAX, which reads the device count `use_all_cores` put into the environment; the
    variable is then taken back out, so that a child process chooses its own. Returns jax."""
    global _set_in_environment
    import jax

    if _set_in_environment is not None:
        if os.environ.get(DEVICE_COUNT_VARIABLE) == _set_in_environment:
            del os.environ[DEVICE_COUNT_VARIABLE]
        _set_in_environment = None
    return jax


def one_core_warning() -> Optional[str]:
    """A one-line warning if the trainer is about to use one CPU device of several cores
    without the user having asked for that; else None."""
    devices = start_backend()
    n = cores()
    if n <= 1 or len(devices) != 1 or devices[0].platform != "cpu" or user_chose_devices():
        return None
    return (f"jaxmvd: JAX started with 1 CPU device before jaxmvd was imported, so train uses 1 "
            f"of {n} cores; import jaxmvd before anything else runs JAX, or start Python with "
            f"XLA_FLAGS=--{DEVICE_COUNT_FLAG}={n}")


def default_cache_dir() -> Path:
    """$XDG_CACHE_HOME/jaxmvd, else ~/.cache/jaxmvd."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jaxmvd"


def compile_cache_disabled_by_env() -> bool:
    return os.environ.get(NO_CACHE_VARIABLE, "") not in ("", "0")


def enable_compilation_cache(path=None) -> Path:
    """Turn on JAX's persistent compilation cache in `path` (default `default_cache_dir()`), so
    that later processes load what this one compiles instead of compiling it again. Every
    executable is cached, however quick its compile. Returns the folder."""
    jax = start_jax()
    from jax.experimental.compilation_cache import compilation_cache as cc

    path = Path(path) if path is not None else default_cache_dir()
    path.mkdir(parents=True, exist_ok=True)
    previous = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_enable_compilation_cache", True)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    if previous and previous != str(path):
        cc.reset_cache()
    cc.set_cache_dir(str(path))
    return path


__all__ = ["use_all_cores", "use_small_loop_kernels", "small_loop_bytes", "small_loop_kernels_on",
           "backend_started", "start_backend", "start_jax", "one_core_warning",
           "enable_compilation_cache", "default_cache_dir", "cores"]
