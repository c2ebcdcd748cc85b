"""train and python -m jaxmvd.run over several processes (jax.distributed), on 127.0.0.1.

The multi-process runs are started here, all at once, by one module fixture: two processes with
one CPU device each (the library, `jaxmvd.distributed.initialize` + `train`), two processes with
two devices each (the command line), and one process with four devices that computes the
single-process references (on 2 and on 4 of its devices). Every process is bounded by a deadline
that scales with the reference's measured wall time (SLACK, TIMEOUT_FLOOR) and killed in a
`finally`; they listen on 127.0.0.1 only.
"""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from jaxmvd import cli  # noqa: E402
from jaxmvd.distributed import parse_address  # noqa: E402
from jaxmvd.output import ARRAYS  # noqa: E402

# Time bounds scale with the machine's speed in this very run, so that a loaded CI machine does
# not fail for time alone: the single-process reference (which cannot deadlock: no peers) is
# started with the others and given REFERENCE_CAP; the multi-process ones, which do about the
# same compiling and training, must then finish within SLACK times its wall time (at least
# TIMEOUT_FLOOR) from the start: a deadlock still fails, in bounded time.
TIMEOUT_FLOOR = 150   # seconds (all five take ~20 s on 2 busy cores)
SLACK = 4
REFERENCE_CAP = 1800
# Tiny cells: 3 runs (so 2 or 4 devices need a padding run), short episodes, one compile each.
LIB = dict(env="pendulum", estimator="mvd", num_seeds=3, num_repeats=1, epochs=2,
           episode_length=24, rbf_per_dim=5, seed=5)
SWEEP_LRS = [1e-4, 1e-3]  # a 2-point sweep of LIB's cell: 6 lanes over the 2 processes
# algorithm "a2c" (jaxmvd.algorithms.a2c) through the same executor: 3 runs of 2 envs each
A2C = dict(env="lqr-1d", estimator="mvd", policy="linear", num_seeds=3, num_envs=2,
           rollout_length=4, epochs=2, hidden=(8,))
CLI = dict(env="pendulum", estimator="sf", num_seeds=3, num_repeats=1, epochs=2,
           episode_length=24, rbf_per_dim=5, seed=0)
CLI_ARGS = ["--env", "pendulum", "--estimator", "sf", "--seeds", "3", "--repeats", "1",
            "--epochs", "2", "--episode-length", "24", "--rbf-per-dim", "5", "--chunk-epochs", "1"]

# One process of the library run: join, train, record which runs this process holds, save.
_LIBRARY = """
import sys
sys.path.insert(0, {root!r})
import numpy as np
from jaxmvd import distributed
distributed.initialize("127.0.0.1:{port}", num_processes=2, process_id={pid}, timeout=60)
import jax
import jaxmvd
from jaxmvd import Config, train, trainer
SWEEP_LRS = {lrs!r}

shards = []
fetch = trainer.fetch_outputs
def spy(tree):                      # the runs this process holds, just before the all-gather
    leaf = jax.tree.leaves(tree)[0]
    shards.append([[s.index[0].start, s.index[0].stop] for s in leaf.addressable_shards])
    return fetch(tree)
trainer.fetch_outputs = spy
cfg = Config.paper({cfg})
r = train(cfg, jax.random.key({seed}), chunk_epochs=1)   # 2 chunks, one compiled program
n_shards = len(shards)
sw = jaxmvd.sweep(cfg, jax.random.key({seed}), actor_lr=SWEEP_LRS)   # 2 points x 3 runs
n_sweep = len(shards)
a2c = train(Config.a2c({a2c}), jax.random.key({seed}))
np.savez({out!r}, shards=np.array(shards[:n_shards]), processes=jax.process_count(),
         a2c_returns=a2c.returns, a2c_grad_cosine=a2c.grad_cosine, a2c_env_steps=a2c.env_steps,
         sweep_shards=np.array(shards[n_shards:n_sweep]), sweep_returns=sw.returns,
         sweep_actor=sw.actor_weights,
         devices=jax.device_count(), timings=np.array(sorted(r.timings.items()), dtype=object),
         **{{k: getattr(r, k) for k in {arrays!r} if getattr(r, k) is not None}})
distributed.shutdown()
"""

# The single-process references, one process with 4 CPU devices: on 2 of them and on all 4.
_REFERENCE = """
import sys
sys.path.insert(0, {root!r})
import numpy as np, jax
import jaxmvd
from jaxmvd import Config, train
assert jax.device_count() == 4
for name, kw, devices in (("lib", {lib}, jax.devices()[:2]), ("cli", {cli}, None)):
    seed = kw.pop("seed")
    r = train(Config.paper(**kw), jax.random.key(seed), devices=devices)
    np.savez({out!r} + name + ".npz",
             **{{k: getattr(r, k) for k in {arrays!r} if getattr(r, k) is not None}})
kw = dict({lib}); seed = kw.pop("seed")
sw = jaxmvd.sweep(Config.paper(**kw), jax.random.key(seed), devices=jax.devices()[:2],
                  actor_lr={lrs!r})
np.savez({out!r} + "sweep.npz", returns=sw.returns, actor=sw.actor_weights)
a2c = train(Config.a2c({a2c}), jax.random.key(seed),
            devices=jax.devices()[:2])
np.savez({out!r} + "a2c.npz", a2c_returns=a2c.returns, a2c_grad_cosine=a2c.grad_cosine,
         a2c_env_steps=a2c.env_steps)
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(devices: int) -> dict:
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return dict(os.environ, PYTHONPATH=path, JAX_PLATFORMS="cpu",
                XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")


def _cfg_text(d: dict) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in d.items() if k != "seed")


class Procs:
    """Started processes, each waited for with a deadline, all killed in `close`."""

    def __init__(self):
        self.procs = {}

    def start(self, name, argv, devices, cwd):
        self.procs[name] = subprocess.Popen(argv, env=_env(devices), cwd=cwd, text=True,
                                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)

    def wait(self, deadline, names=None, why=""):
        out = {}
        for name in names or list(self.procs):
            p = self.procs[name]
            try:
                stdout, stderr = p.communicate(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pytest.fail(f"{name} still running at its deadline ({why})")
            out[name] = subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr)
        return out

    def close(self):
        for p in self.procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def launched(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("distributed")
    lib_port, cli_port = _free_port(), _free_port()
    procs = Procs()
    try:
        for pid in (0, 1):
            script = _LIBRARY.format(root=str(ROOT), port=lib_port, pid=pid, cfg=_cfg_text(LIB),
                                     seed=LIB["seed"], out=str(tmp / f"lib{pid}.npz"),
                                     arrays=ARRAYS, lrs=SWEEP_LRS, a2c=_cfg_text(A2C))
            procs.start(f"lib{pid}", [sys.executable, "-c", script], devices=1, cwd=tmp)
            procs.start(f"cli{pid}", [sys.executable, "-m", "jaxmvd.run", *CLI_ARGS,
                                      "--out", str(tmp / "out"),
                                      "--coordinator", f"127.0.0.1:{cli_port}",
                                      "--num-processes", "2", "--process-id", str(pid)],
                        devices=2, cwd=tmp)
        reference = _REFERENCE.format(root=str(ROOT), lib=dict(LIB), cli=dict(CLI),
                                      out=str(tmp / "ref_"), arrays=ARRAYS, lrs=SWEEP_LRS,
                                      a2c=_cfg_text(A2C))
        procs.start("ref", [sys.executable, "-c", reference], devices=4, cwd=tmp)
        start = time.monotonic()
        done = procs.wait(start + REFERENCE_CAP, ["ref"], f"cap {REFERENCE_CAP} s")
        ref_seconds = time.monotonic() - start
        bound = max(TIMEOUT_FLOOR, SLACK * ref_seconds)
        done.update(procs.wait(start + bound, [n for n in procs.procs if n != "ref"],
                               f"{bound:.0f} s = max({TIMEOUT_FLOOR}, {SLACK} x the "
                               f"reference's {ref_seconds:.0f} s)"))
    finally:
        procs.close()
    for name, proc in done.items():
        assert proc.returncode == 0, f"{name}: {proc.stderr[-3000:]}"
    return tmp, done


def _arrays(path) -> dict:
    with np.load(path, allow_pickle=True) as data:
        return {k: data[k] for k in data.files}


def test_two_processes_one_device_each_equal_one_process_on_two_devices(launched):
    tmp, _ = launched
    p0, p1 = _arrays(tmp / "lib0.npz"), _arrays(tmp / "lib1.npz")
    ref = _arrays(tmp / "ref_lib.npz")
    assert (p0["processes"], p0["devices"]) == (2, 2)
    # 3 runs padded to 4 over 2 devices: each process holds (so computed) only its own 2 runs,
    # in every gathered output (2 chunks of outputs, then the final weights)
    assert (p0["shards"] == [[[0, 2]]] * 3).all() and (p1["shards"] == [[[2, 4]]] * 3).all()
    assert {n for n in ARRAYS if n in p0} == {n for n in ARRAYS if n in ref} >= {"returns"}
    for name in (n for n in ARRAYS if n in ref):  # every process: the same Result, bit for bit
        np.testing.assert_array_equal(p0[name], p1[name], err_msg=name)
        # ... equal to one process on 2 devices (the same work per device), bit for bit
        np.testing.assert_array_equal(p0[name], ref[name], err_msg=name)
    assert p0["returns"].shape == (3, 1, 2) and np.abs(p0["actor_weights"]).max() > 0
    assert (p0["timings"] == p1["timings"]).all()  # the timings too are the same everywhere


def test_a2c_over_two_processes_equals_one_process(launched):
    tmp, _ = launched
    p0, p1 = _arrays(tmp / "lib0.npz"), _arrays(tmp / "lib1.npz")
    ref = _arrays(tmp / "ref_a2c.npz")
    for name in ("a2c_returns", "a2c_grad_cosine", "a2c_env_steps"):
        np.testing.assert_array_equal(p0[name], p1[name], err_msg=name)
        np.testing.assert_array_equal(p0[name], ref[name], err_msg=name)
    assert p0["a2c_returns"].shape == (3, 1, 2) and p0["a2c_env_steps"][0, 0, -1] > 0


def test_sweep_over_two_processes_equals_one_process(launched):
    tmp, _ = launched
    p0, p1 = _arrays(tmp / "lib0.npz"), _arrays(tmp / "lib1.npz")
    ref = _arrays(tmp / "ref_sweep.npz")
    assert p0["sweep_returns"].shape == (2, 3, 1, 2)  # (point, seed, repeat, epoch)
    # 2 points x 3 runs = 6 lanes over 2 devices: each process holds only its own 3 lanes
    # (in every gathered output: the chunk's per-epoch arrays, then the final weights)
    assert len(p0["sweep_shards"]) == 2 and (p0["sweep_shards"] == [[0, 3]]).all()
    assert len(p1["sweep_shards"]) == 2 and (p1["sweep_shards"] == [[3, 6]]).all()
    for got in (p0, p1):
        np.testing.assert_array_equal(got["sweep_returns"], ref["returns"])
        np.testing.assert_array_equal(got["sweep_actor"], ref["actor"])
    assert not np.array_equal(ref["returns"][0], ref["returns"][1])  # the points differ


def test_command_line_two_processes_two_devices_each(launched):
    tmp, done = launched
    p0, p1 = done["cli0"], done["cli1"]
    # process 0: the table and the folder on stdout; the other: nothing at all
    lines = p0.stdout.splitlines()
    assert len(lines) == 3 and lines[1].split()[:2] == ["pendulum-v0", "sf"], p0.stdout
    assert lines[2] == f"results: {tmp / 'out'}"
    assert "epoch 2/2" in p0.stderr
    assert p1.stdout == "" and p1.stderr == "", (p1.stdout, p1.stderr)
    # one folder, written by process 0, with what one process on 4 devices computes
    assert sorted(p.name for p in tmp.iterdir() if p.name.startswith(("out", ".out"))) == ["out"]
    import json
    config = json.loads((tmp / "out" / "config.json").read_text())
    assert (config["device"]["count"], config["device"]["processes"]) == (4, 2)
    got, ref = _arrays(tmp / "out" / "results.npz"), _arrays(tmp / "ref_cli.npz")
    # results.npz holds exactly the arrays the Result has (None ones are left out), as train's
    assert set(got) - {"estimators"} == set(ref) >= {"returns", "grad_variance"}
    for name in ref:
        np.testing.assert_array_equal(got[name], ref[name], err_msg=name)


def test_unreachable_coordinator_fails_in_bounded_time_with_one_line(tmp_path):
    port = _free_port()  # nobody listens there
    out = tmp_path / "out"
    # what starting the command costs on this machine now: its imports and JAX's CPU backend
    start = time.monotonic()
    subprocess.run([sys.executable, "-c", "import jax, jaxmvd.run; jax.devices()"],
                   env=_env(1), cwd=tmp_path, capture_output=True, timeout=REFERENCE_CAP)
    startup = time.monotonic() - start
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "jaxmvd.run", *CLI_ARGS, "--out", str(out),
                           "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
                           "--process-id", "1", "--distributed-timeout", "2"],
                          env=_env(1), cwd=tmp_path, capture_output=True, text=True,
                          timeout=REFERENCE_CAP)
    elapsed = time.monotonic() - start
    assert proc.returncode == 1, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and f"127.0.0.1:{port}" in lines[0], proc.stderr
    assert "cannot reach the coordinator" in lines[0] and "within 2 s" in lines[0]
    # 2 s plus starting the command, well below JAX's own default of 300 s
    assert elapsed < min(2 + 10 + 3 * startup, 200), (elapsed, startup)
    assert list(tmp_path.iterdir()) == []  # no folder, not even a temporary one


def test_coordinator_port_in_use_is_one_error_before_jax_starts():
    from jaxmvd import distributed

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(distributed.DistributedError, match=f"port {port} .* is in use"):
            distributed.initialize(f"127.0.0.1:{port}", num_processes=2, process_id=0,
                                   timeout=1)
    assert not distributed.is_initialized()


@pytest.mark.parametrize("argv, flag, words", [
    (["--process-id", "1"], "--process-id", "missing --coordinator and --num-processes"),
    (["--coordinator", "127.0.0.1:1234", "--num-processes", "2"], "--coordinator",
     "missing --process-id"),
    (["--coordinator", "127.0.0.1:1234", "--num-processes", "2", "--process-id", "2"],
     "--process-id", "process_id=2 must be in 0..1"),
    (["--coordinator", "127.0.0.1:1234", "--num-processes", "0", "--process-id", "0"],
     "--num-processes", "num_processes=0 must be >= 1"),
    (["--coordinator", "127.0.0.1", "--num-processes", "2", "--process-id", "0"],
     "--coordinator", "must be HOST:PORT"),
    (["--coordinator", "host:70000", "--num-processes", "2", "--process-id", "0"],
     "--coordinator", "port in 1..65535"),
    (["--distributed", "--process-id", "0"], "--process-id", "not both"),
    (["--distributed-timeout", "5"], "--distributed-timeout", "only used with"),
    (["--distributed", "--distributed-timeout", "0"], "--distributed-timeout", "must be >= 1"),
])
def test_bad_multi_process_flags_are_one_line_usage_errors(argv, flag, words, capsys):
    from jaxmvd import run

    code = run.main(["--epochs", "1", *argv])  # fails in the checks, before anything starts
    err = capsys.readouterr().err
    assert code == cli.EXIT_USAGE
    assert len(err.splitlines()) == 1 and f"argument {flag}:" in err and words in err, err


def test_parse_address():
    assert parse_address("10.0.0.1:1234") == ("10.0.0.1", 1234)
    assert parse_address("[::1]:99") == ("::1", 99)
    assert parse_address("node-7.cluster:8476") == ("node-7.cluster", 8476)
    for bad in ("10.0.0.1", ":1234", "host:0", "host:port", "a b:1"):
        with pytest.raises(ValueError, match="HOST:PORT"):
            parse_address(bad)


def test_one_process_takes_the_plain_path():
    # without jax.distributed, placing and fetching are device_put and np.asarray: no collective
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

    from jaxmvd import distributed
    assert not distributed.is_initialized() and distributed.is_main_process()
    sharding = NamedSharding(Mesh(np.array(jax.devices()), ("runs",)), P("runs"))
    keys = jax.random.split(jax.random.key(0), 4 * len(jax.devices()))
    placed = distributed.put_global(keys, sharding)
    assert placed.sharding == sharding and jax.dtypes.issubdtype(placed.dtype,
                                                                 jax.dtypes.prng_key)
    got = distributed.fetch({"a": jax.random.key_data(placed)})["a"]
    assert isinstance(got, np.ndarray)
    np.testing.assert_array_equal(got, np.asarray(jax.random.key_data(keys)))
    timings = dict(compile_seconds=1.0, cpu_seconds=2.0)
    assert distributed.combine_timings(timings, sharding) is timings
