"""How long each `python -m jaxmvd.*` command takes to answer a usage error (issue 26, item 3).

    python benchmarks/usage_error.py               # every command, 5 fresh interpreters each
    python benchmarks/usage_error.py --repeats 10

Each command is started in a fresh interpreter with one bad flag value (the same kind a user
types: an unknown policy, estimator or task) and timed from the start of the process to its exit;
it must exit with status 2 and one line on stderr naming the flag. Printed per command: the
median and the slowest wall time, and whether JAX was imported on the way (`-X importtime`'s
list, read from a separate run). Also printed: a bare `python -c pass`, the interpreter's own
start-up, and the machine's load average before and after. The target (issue 26) is 1 s on an
idle 2-core machine.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# command -> a bad argument vector (each answered by the command's own flag check)
COMMANDS = {
    "jaxmvd.run": ["--env", "pendulum", "--policy", "foo"],
    "jaxmvd.grid": ["--env", "pendulum", "--estimator", "foo"],
    "jaxmvd.reproduce": ["--epochs", "0"],
    "jaxmvd.study": ["--seeds", "0"],
    "jaxmvd.omission": ["--tasks", "foo"],
    "jaxmvd.truth": ["--draws", "0"],
}


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def time_once(argv: list) -> tuple:
    """(seconds, returncode, stderr) of one fresh interpreter running argv."""
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, *argv], capture_output=True, text=True, env=_env(),
                          cwd=ROOT, timeout=600)
    return time.perf_counter() - t, proc.returncode, proc.stderr


def imports_jax(argv: list) -> bool:
    proc = subprocess.run([sys.executable, "-X", "importtime", *argv], capture_output=True,
                          text=True, env=_env(), cwd=ROOT, timeout=600)
    return any(line.split("|")[-1].strip() == "jax" for line in proc.stderr.splitlines())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="fresh interpreters per command (5)")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"{os.cpu_count()} cores; {sys.executable}")
    bare = [time_once(["-c", "pass"])[0] for _ in range(args.repeats)]
    print(f"{'python -c pass':<24} median {statistics.median(bare):6.3f} s  "
          f"slowest {max(bare):6.3f} s")
    failed = []
    for module, bad in COMMANDS.items():
        runs = [time_once(["-m", module, *bad]) for _ in range(args.repeats)]
        seconds = [s for s, _, _ in runs]
        rc, err = runs[-1][1], runs[-1][2].strip().splitlines()
        if not (rc == 2 and len(err) == 1):   # the usage error: exit 2 and one line
            failed.append(module)
        print(f"{'python -m ' + module:<24} median {statistics.median(seconds):6.3f} s  "
              f"slowest {max(seconds):6.3f} s  exit {rc}  jax imported: "
              f"{'yes' if imports_jax(['-m', module, *bad]) else 'no'}  "
              f"stderr's last line: {err[-1] if err else '(none)'}")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if failed:
        print(f"not a usage error (exit 2 with one line): {', '.join(failed)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
