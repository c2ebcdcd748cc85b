"""How jaxmvd uses JAX's machinery: one CPU device per core, and the persistent compilation cache.

- `use_all_cores()` (run by `import jaxmvd`): the trainer shards its runs over the devices, and
  JAX's CPU backend starts with one device unless told otherwise, so jaxmvd sets JAX's
  `jax_num_cpu_devices` to the number of usable cores: where JAX is not imported yet, through
  the environment (JAX_NUM_CPU_DEVICES, which JAX reads when it is imported; `start_jax` takes
  it back out once JAX has read it), else in JAX's config. It does so only while JAX's backend
  has not started and the user has chosen no count (XLA_FLAGS'
  --xla_force_host_platform_device_count, jax_num_cpu_devices / JAX_NUM_CPU_DEVICES, or
  JAX_PLATFORMS without "cpu").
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
    jax = start_jax()
    n = cores()
    devices = jax.devices()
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


__all__ = ["use_all_cores", "start_jax", "one_core_warning", "enable_compilation_cache", "default_cache_dir",
           "cores"]
