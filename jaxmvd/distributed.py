"""Several processes, one computation: `train` over the devices of every process and host.

jaxmvd uses JAX's own multi-process runtime (`jax.distributed`): after `initialize`, every
process runs the same program, `jax.devices()` lists the devices of all processes, and the
trainer's runs axis is sharded over all of them, so that each process computes only the runs on
its own devices. Two helpers carry an array across the process boundary and nothing else:

- `put_global(x, sharding)`: a host value that every process computed identically (the run keys,
  the zero weights) -> the global `jax.Array` of which each process holds only its own shards.
- `fetch(tree)`: global `jax.Array`s -> the complete NumPy arrays, on every process (an
  all-gather, `jax.experimental.multihost_utils.process_allgather`).

With one process both are what they replace, `jax.device_put` and `np.asarray`, and no
collective. `combine_timings` makes the timings the same on every process (wall: the slowest
process; CPU: the sum), so that every process returns the same `Result`.
With several processes, every process calls all three, in the same order (`fetch` and
`combine_timings` communicate; `put_global` does not, but runs one SPMD program for keys).

    import jax, jaxmvd
    from jaxmvd import distributed
    distributed.initialize("10.0.0.1:1234", num_processes=2, process_id=0)   # on host 0
    result = jaxmvd.train(cfg, jax.random.key(0))     # the same complete Result on every host
    if distributed.is_main_process():
        print(result.summary())

On CPU devices, computations across processes need a CPU collectives implementation; `initialize`
selects gloo (unless JAX_CPU_COLLECTIVES_IMPLEMENTATION chooses another, e.g. mpi).
"""
from __future__ import annotations

import errno
import os
import re
import socket
import sys
import threading
from typing import Optional

DEFAULT_TIMEOUT = 60        # seconds to wait for the coordinator (explicit address)
DEFAULT_AUTO_TIMEOUT = 300  # ... when a cluster (SLURM, Open MPI) names it: JAX's own default
EXIT_NO_COORDINATOR = 1
# JAX's own deadline is set this much later than ours, so that ours fires first: JAX would abort
# the process (SIGABRT, a C++ stack trace) where we print one line.
_JAX_GRACE = 30
_ADDRESS = re.compile(r"^(\[[0-9a-fA-F:.]+\]|[^\s:\[\]]+):(\d+)$")


class DistributedError(RuntimeError):
    """jax.distributed could not start (no cluster found, JAX refused): one line."""


def parse_address(text: str) -> tuple[str, int]:
    """'HOST:PORT' (or '[IPv6]:PORT') -> (host, port); ValueError naming the text otherwise."""
    m = _ADDRESS.match(text or "")
    if not m or not 1 <= int(m.group(2)) <= 65535:
        raise ValueError(f"{text!r} must be HOST:PORT with a port in 1..65535 "
                         "(e.g. 10.0.0.1:1234 or [::1]:1234)")
    return m.group(1).strip("[]"), int(m.group(2))


def _reachable(address: Optional[str]) -> Optional[bool]:
    """Whether something accepts TCP connections at address (None: unknown address)."""
    try:
        host, port = parse_address(address)
    except ValueError:
        return None
    try:
        with socket.create_connection((host, port), timeout=2):
            return True
    except OSError:
        return False


def _port_in_use(port: int) -> bool:
    """Whether a socket already listens on `port` here, where process 0's coordinator binds
    (all addresses, as JAX does)."""
    for family, host in ((socket.AF_INET6, "::"), (socket.AF_INET, "0.0.0.0")):
        try:
            with socket.socket(family, socket.SOCK_STREAM) as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind((host, port))
            return False
        except OSError as err:
            if err.errno == errno.EADDRINUSE:
                return True
    return False  # neither family could be tried: let JAX say what is wrong


def _coordinator_address() -> Optional[str]:
    from jax._src import distributed as jax_distributed  # the address JAX settled on
    return getattr(jax_distributed.global_state, "coordinator_address", None)


def _give_up(explicit: Optional[str], num_processes, timeout, stream) -> None:
    """Runs when the processes have not all met within `timeout`: one line, exit status 1."""
    address = explicit or _coordinator_address() or "the auto-detected address"
    if _reachable(address) is False:
        why = f"cannot reach the coordinator at {address} within {timeout} s"
    else:
        n = f"all {num_processes}" if num_processes else "all"
        why = (f"the coordinator at {address} did not see {n} processes join within {timeout} s")
    print(f"error: jax.distributed: {why}; check the address, the port, the firewall and that "
          "every process was started (see docs/distributed.md)", file=stream, flush=True)
    os._exit(EXIT_NO_COORDINATOR)


def initialize(coordinator: Optional[str] = None, num_processes: Optional[int] = None,
               process_id: Optional[int] = None, *, timeout: Optional[int] = None,
               stream=None) -> None:
    """Join the multi-process JAX runtime: `jax.distributed.initialize`, bounded in time.

    coordinator ('HOST:PORT' of process 0), num_processes and process_id: an explicit launch;
    all None: JAX's own cluster detection (SLURM, Open MPI, ...). Call it first, before anything
    uses JAX. If the processes have not all met within `timeout` seconds (default 60 with an
    explicit coordinator, 300 with auto-detection), the process prints one line naming the
    address to `stream` (stderr) and ends with exit status 1: the main thread is then inside
    JAX's C++ connect, where JAX itself would abort the process with a stack trace.
    Raises DistributedError when JAX refuses (no cluster detected, called twice) or, in process
    0, when the coordinator's port is taken.
    """
    import jax

    explicit = coordinator is not None
    timeout = int(timeout or (DEFAULT_TIMEOUT if explicit else DEFAULT_AUTO_TIMEOUT))
    if timeout < 1:
        raise ValueError(f"timeout={timeout} must be >= 1 second")
    if explicit:
        _, port = parse_address(coordinator)
        if process_id == 0 and _port_in_use(port):
            raise DistributedError(f"the coordinator's port {port} (--coordinator {coordinator})"
                                   " is in use on this host, where process 0 listens; choose "
                                   "another port")
    if "JAX_CPU_COLLECTIVES_IMPLEMENTATION" not in os.environ:
        # cross-process computations on CPU devices go through gloo (TCP); it is only used by
        # the CPU backend, so setting it costs nothing on GPU or TPU hosts
        jax.config.update("jax_cpu_collectives_implementation", "gloo")

    met = threading.Event()

    def watchdog():
        if not met.wait(timeout):
            _give_up(coordinator, num_processes, timeout, stream or sys.stderr)

    threading.Thread(target=watchdog, name="jaxmvd-distributed-timeout", daemon=True).start()
    try:
        jax.distributed.initialize(coordinator, num_processes, process_id,
                                   initialization_timeout=timeout + _JAX_GRACE)
    except (ValueError, TypeError, RuntimeError) as err:
        met.set()
        how = "" if explicit else " (auto-detection: is this a SLURM or Open MPI job?)"
        raise DistributedError(f"jax.distributed.initialize(){how}: "
                               f"{' '.join(str(err).split())}") from None
    met.set()


def is_initialized() -> bool:
    import jax
    return jax.distributed.is_initialized()


def is_main_process() -> bool:
    """True in process 0 (and in a program that never called `initialize`): the one that writes
    files and prints. Does not start JAX's backends when there is one process."""
    if not is_initialized():
        return True
    import jax
    return jax.process_index() == 0


def shutdown() -> None:
    """Leave the runtime (a barrier with the other processes); nothing if never joined."""
    import jax
    if is_initialized():
        jax.distributed.shutdown()


# ----------------------------------------------------------------------------------------------
# Across the process boundary
# ----------------------------------------------------------------------------------------------
def put_global(x, sharding):
    """x (a host value every process computed identically) placed with `sharding`; each process
    transfers only the shards of its own devices. A pytree of such values is placed leaf by leaf.

    Fully addressable shardings (one process) take `jax.device_put` as it is.
    """
    import jax

    if sharding.is_fully_addressable:
        return jax.device_put(x, sharding)
    return jax.tree.map(lambda leaf: _put_leaf(leaf, sharding), x)


def _put_leaf(x, sharding):
    import jax

    if jax.dtypes.issubdtype(getattr(x, "dtype", None), jax.dtypes.prng_key):
        data = _put_leaf(jax.random.key_data(x), sharding)   # typed keys: their bits
        return jax.random.wrap_key_data(data, impl=jax.random.key_impl(x))
    import numpy as np

    host = np.asarray(x)
    return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])


def fetch(tree):
    """jax.Arrays -> NumPy arrays, each complete on every process (an all-gather for the ones
    sharded over several processes; `np.asarray` for the others)."""
    import jax
    import numpy as np

    def one(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            from jax.experimental import multihost_utils
            return multihost_utils.process_allgather(x, tiled=True)
        return np.asarray(x)
    return jax.tree.map(one, tree)


def combine_timings(timings: dict, sharding) -> dict:
    """The same timings on every process that took part in a computation over `sharding`: the
    maximum of wall-clock figures (the slowest process decides) and the sum of `cpu_seconds`
    (the CPU of every process). With one process (a fully addressable sharding: also a
    process that computed on its own devices alone) the dict as it is."""
    import jax
    import numpy as np

    if sharding.is_fully_addressable:
        return timings
    from jax.experimental import multihost_utils

    names = sorted(timings)
    values = multihost_utils.process_allgather(np.array([timings[k] for k in names], np.float32))
    values = np.asarray(values).reshape(jax.process_count(), len(names))
    return {k: float(values[:, i].sum() if k.startswith("cpu") else values[:, i].max())
            for i, k in enumerate(names)}


__all__ = ["initialize", "is_initialized", "is_main_process", "shutdown", "put_global", "fetch",
           "combine_timings", "parse_address", "DistributedError", "DEFAULT_TIMEOUT",
           "DEFAULT_AUTO_TIMEOUT"]
