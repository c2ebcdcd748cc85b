"""One `train` cell (or one sweep) in one process against the same in two processes.

    python benchmarks/distributed_time.py [--env pendulum] [--estimator mvd] [--epochs 500]
                                          [--devices 2] [--repeats 2] [--sweep 1e-5,1e-4,...]

Launches, alternately and --repeats times each, on this machine (127.0.0.1):
- one process with --devices CPU devices;
- two processes with --devices/2 CPU devices each, joined by `jaxmvd.distributed.initialize`;
and prints, per launch, the wall time from starting the processes to the last one's exit
(Python and JAX start-up, jax.distributed's rendezvous, compiling, training, gathering), and
what `Result.timings` says (compile_seconds, run_seconds: the slowest process; cpu_seconds: all
processes), with the medians, and whether the two launches' returns are bit-identical.
The cell is the paper preset's (`Config.paper(env, estimator)`, 10 seeds x 3 repeats); with
--sweep, it is `jaxmvd.sweep` of that cell over those actor_lr values (points x 30 runs).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def worker(args) -> None:
    sys.path.insert(0, str(ROOT))
    from jaxmvd import distributed
    if args.processes > 1:
        distributed.initialize(f"127.0.0.1:{args.port}", args.processes, args.process_id)
    import jax

    from jaxmvd import Config, sweep, train
    cfg = Config.paper(args.env, args.estimator, epochs=args.epochs)
    if args.sweep:
        r = sweep(cfg, jax.random.key(0), actor_lr=[float(x) for x in args.sweep.split(",")])
        reward = r.best()["reward_mean"]
    else:
        r = train(cfg, jax.random.key(0))
        reward = r.summary()["reward_mean"]
    if distributed.is_main_process():
        print(json.dumps(dict(r.timings, devices=jax.device_count(),
                              returns_sha1=hashlib.sha1(r.returns.tobytes()).hexdigest(),
                              reward_mean=reward)))
    distributed.shutdown()


def launch(args, processes: int) -> dict:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS=f"--xla_force_host_platform_device_count={args.devices // processes}")
    base = [sys.executable, __file__, "--env", args.env, "--estimator", args.estimator,
            "--epochs", str(args.epochs), "--worker", "--processes", str(processes),
            *(["--sweep", args.sweep] if args.sweep else []),
            "--port", str(port)]
    start = time.perf_counter()
    procs = [subprocess.Popen(base + ["--process-id", str(i)], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for i in range(processes)]
    try:
        outs = [p.communicate(timeout=600) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    wall = time.perf_counter() - start
    for p, (_, err) in zip(procs, outs):
        if p.returncode:
            sys.exit(f"a worker failed:\n{err[-2000:]}")
    return dict(json.loads(outs[0][0].strip().splitlines()[-1]), launch_wall=wall)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="pendulum")
    p.add_argument("--estimator", default="mvd")
    p.add_argument("--epochs", type=int, default=500)
    p.add_argument("--devices", type=int, default=os.cpu_count() or 2,
                   help="CPU devices in all (one process: all; two: half each; default: cores)")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--sweep", default=None, metavar="LR,LR,...",
                   help="time jaxmvd.sweep over these actor_lr values instead of one train cell")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--processes", type=int, default=1, help=argparse.SUPPRESS)
    p.add_argument("--process-id", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--port", type=int, default=0, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        return worker(args)
    if args.devices < 2 or args.devices % 2:
        sys.exit(f"--devices={args.devices} must be even and >= 2")

    rows = {1: [], 2: []}
    for _ in range(args.repeats):
        for processes in (1, 2):
            rows[processes].append(r := launch(args, processes))
            print(f"{processes} process(es) x {args.devices // processes} device(s): "
                  f"launch {r['launch_wall']:.1f} s, compile {r['compile_seconds']:.1f} s, "
                  f"train {r['run_seconds']:.2f} s, CPU {r['cpu_seconds']:.2f} s", flush=True)
    same = len({r["returns_sha1"] for rs in rows.values() for r in rs}) == 1
    what = f"a sweep of actor_lr {args.sweep}, " if args.sweep else ""
    print(f"\n{args.env} {args.estimator}, paper preset, {what}30 runs x {args.epochs} epochs, "
          f"{args.devices} CPU devices in all; medians of {args.repeats}\n")
    print("| processes x devices | launch wall s | compile s | train (run_seconds) s | CPU s |")
    print("|---|---|---|---|---|")
    for processes, rs in rows.items():
        med = {k: statistics.median(r[k] for r in rs)
               for k in ("launch_wall", "compile_seconds", "run_seconds", "cpu_seconds")}
        print(f"| {processes} x {args.devices // processes} | {med['launch_wall']:.1f} | "
              f"{med['compile_seconds']:.1f} | {med['run_seconds']:.2f} | "
              f"{med['cpu_seconds']:.2f} |")
    print(f"\nreturns bit-identical across all launches: {same}")


if __name__ == "__main__":
    main()
