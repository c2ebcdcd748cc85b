"""Environment steps per second: our jitted JAX envs (vmapped, inside `lax.scan`) vs gymnasium.

    python benchmarks/env_throughput.py [--steps 1000] [--batch-sizes 1,100,10000] [--json out.json]

Ours: for each batch size N, one jitted function resets N environments and runs `--steps` steps of
`jax.vmap(env.step)` inside a `lax.scan`, with uniform random actions drawn before the clock
starts, as for gymnasium (`--actions predrawn`, the default), drawn with jax.random inside the
scan (`--actions random`), or a fixed sinusoid (`--actions fixed`). The envs are sharded over one
CPU device per core (the script asks XLA for them unless XLA_FLAGS sets a count). Episodes are not reset inside the scan (Pendulum never
terminates; a MountainCar car that reaches the flag keeps stepping), the same as the gymnasium loop.
Compilation is timed separately (lower + compile); the run is timed with `block_until_ready`, the
best of `--repeats` runs; steps/s counts N * steps environment transitions.

gymnasium: the same number of steps from a Python loop, actions pre-drawn in numpy (so only the
environment's `step` is timed). "unwrapped" is `gymnasium.make(id).unwrapped`, the bare env with
no wrapper overhead, and is the baseline of the ratio; "wrapped" is `gymnasium.make(id)` as users
get it (TimeLimit, OrderEnforcing, PassiveEnvChecker), resetting when an episode ends.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    # one CPU device per core, so the batch of envs is stepped on every core
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                               + f" --xla_force_host_platform_device_count={os.cpu_count()}")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import Mesh, PartitionSpec as P  # noqa: E402

import envs  # noqa: E402

ENVS = {"pendulum": "Pendulum-v1", "mountaincar": "MountainCarContinuous-v0"}


def make_rollout(env, n: int, steps: int, actions: str):
    """A jitted (keys (n,), actions (steps, n, 1)) -> (total reward, final obs) rollout of n envs.

    The envs are sharded over all JAX devices when n is a multiple of their count (each device
    steps its share, no communication); otherwise everything runs on one device.
    """
    low, high = float(env.action_low), float(env.action_high)

    def rollout(keys, acts):
        states = jax.vmap(env.reset)(keys)
        m = keys.shape[0]

        def body(carry, xs):
            s, k, total = carry
            t, a = xs
            if actions == "random":
                k, sub = jax.random.split(k)
                a = jax.random.uniform(sub, (m, 1), minval=low, maxval=high)
            elif actions == "fixed":
                a = jnp.full((m, 1), high * jnp.sin(0.1 * t.astype(jnp.float32)))
            s = jax.vmap(env.step)(s, a)
            return (s, k, total + s.reward), None   # per env: no reduction in the loop

        (s, _, total), _ = jax.lax.scan(body, (states, keys[0], jnp.zeros((m,), jnp.float32)),
                                        (jnp.arange(steps), acts))
        return total, s.obs  # both used, so nothing is optimised away

    devices = jax.devices()
    if n % len(devices) == 0 and len(devices) > 1:
        mesh = Mesh(np.array(devices), ("envs",))
        rollout = jax.shard_map(rollout, mesh=mesh, in_specs=(P("envs"), P(None, "envs")),
                                out_specs=(P("envs"), P("envs")), check_vma=False)
    return jax.jit(rollout)


def time_ours(name: str, n: int, steps: int, repeats: int, actions: str) -> dict:
    env = envs.make(name)
    fn = make_rollout(env, n, steps, actions)

    def inputs(seed):
        k_reset, k_act = jax.random.split(jax.random.PRNGKey(seed))
        acts = jax.random.uniform(k_act, (steps, n, 1), minval=float(env.action_low),
                                  maxval=float(env.action_high))
        return jax.block_until_ready((jax.random.split(k_reset, n), acts))

    args = inputs(0)
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))  # warm-up run
    times = []
    for r in range(repeats):
        args = inputs(r + 1)               # drawn before the clock starts, as for gymnasium
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    best = min(times)
    return {"compile_s": compile_s, "run_s": best, "steps_per_s": n * steps / best,
            "median_steps_per_s": n * steps / float(np.median(times))}


def time_gymnasium(env_id: str, steps: int, repeats: int, wrapped: bool) -> dict:
    import gymnasium
    env = gymnasium.make(env_id)
    if not wrapped:
        env = env.unwrapped
    env.reset(seed=0)
    space = env.action_space
    acts = np.random.default_rng(0).uniform(space.low, space.high, (steps, 1)).astype(np.float32)
    step, reset = env.step, env.reset
    times = []
    for _ in range(repeats + 1):  # the first run warms up
        env.reset(seed=0)
        t0 = time.perf_counter()
        if wrapped:
            for a in acts:
                _, _, term, trunc, _ = step(a)
                if term or trunc:
                    reset()
        else:
            for a in acts:
                step(a)
        times.append(time.perf_counter() - t0)
    env.close()
    times = times[1:]
    best = min(times)
    return {"run_s": best, "steps_per_s": steps / best,
            "median_steps_per_s": steps / float(np.median(times))}


def fmt_rate(x: float) -> str:
    return f"{x:,.0f}"


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000, help="steps per environment (scan length)")
    ap.add_argument("--batch-sizes", default="1,100,10000",
                    help="comma-separated numbers of parallel environments (vmap width)")
    ap.add_argument("--envs", default=",".join(ENVS), help=f"comma-separated subset of {list(ENVS)}")
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats; the best is reported")
    ap.add_argument("--actions", choices=["predrawn", "random", "fixed"], default="predrawn",
                    help="uniform random actions drawn before the clock starts (as for "
                         "gymnasium), drawn with jax.random inside the scan, or a fixed sinusoid")
    ap.add_argument("--gym-steps", type=int, default=None,
                    help="steps of the gymnasium loop (default: --steps)")
    ap.add_argument("--gym-repeats", type=int, default=20,
                    help="timed repeats of the (short, cheap) gymnasium loop; the best is reported")
    ap.add_argument("--json", type=Path, default=None, help="write the figures to this file")
    args = ap.parse_args(argv)

    batch_sizes = [int(b) for b in args.batch_sizes.split(",") if b.strip()]
    names = [e.strip() for e in args.envs.split(",") if e.strip()]
    for nm in names:
        if nm not in ENVS:
            ap.error(f"unknown env {nm!r}; choose from {list(ENVS)}")
    gym_steps = args.gym_steps or args.steps

    import gymnasium
    meta = {
        "jax": jax.__version__, "gymnasium": gymnasium.__version__, "numpy": np.__version__,
        "python": platform.python_version(), "device": str(jax.devices()[0]),
        "backend": jax.default_backend(), "cpu_count": os.cpu_count(),
        "machine": platform.machine(), "steps": args.steps, "gym_steps": gym_steps,
        "repeats": args.repeats, "gym_repeats": args.gym_repeats, "actions": args.actions, "float": "float32",
    }
    print(f"jax {meta['jax']} on {meta['device']} ({meta['cpu_count']} CPUs), gymnasium "
          f"{meta['gymnasium']}; {args.steps} steps per env, best of {args.repeats}, "
          f"{args.actions} actions")

    rows = []
    t_start = time.perf_counter()
    for name in names:
        g_unw = time_gymnasium(ENVS[name], gym_steps, args.gym_repeats, wrapped=False)
        g_wr = time_gymnasium(ENVS[name], gym_steps, args.gym_repeats, wrapped=True)
        for n in batch_sizes:
            ours = time_ours(name, n, args.steps, args.repeats, args.actions)
            rows.append({
                "env": name, "gym_id": ENVS[name], "batch": n,
                "compile_s": ours["compile_s"], "ours_run_s": ours["run_s"],
                "ours_steps_per_s": ours["steps_per_s"],
                "ours_median_steps_per_s": ours["median_steps_per_s"],
                "gym_unwrapped_steps_per_s": g_unw["steps_per_s"],
                "gym_unwrapped_median_steps_per_s": g_unw["median_steps_per_s"],
                "gym_wrapped_steps_per_s": g_wr["steps_per_s"],
                "gym_wrapped_median_steps_per_s": g_wr["median_steps_per_s"],
                "ratio_vs_unwrapped": ours["steps_per_s"] / g_unw["steps_per_s"],
                "ratio_vs_wrapped": ours["steps_per_s"] / g_wr["steps_per_s"],
            })
    total_s = time.perf_counter() - t_start

    header = ("env", "N", "compile s", "ours steps/s", "gym unwrapped steps/s", "ours/gym",
              "gym wrapped steps/s", "ours/gym wrapped")
    table = [(r["env"], str(r["batch"]), f"{r['compile_s']:.2f}", fmt_rate(r["ours_steps_per_s"]),
              fmt_rate(r["gym_unwrapped_steps_per_s"]), f"{r['ratio_vs_unwrapped']:,.1f}x",
              fmt_rate(r["gym_wrapped_steps_per_s"]), f"{r['ratio_vs_wrapped']:,.1f}x")
             for r in rows]
    widths = [max(len(h), *(len(row[i]) for row in table)) for i, h in enumerate(header)]
    line = lambda cells: "| " + " | ".join(c.rjust(w) for c, w in zip(cells, widths)) + " |"  # noqa: E731
    print(line(header))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for row in table:
        print(line(row))
    print(f"(ours: jit(scan({args.steps} x vmap(step))) over N envs, N*{args.steps} steps per run, "
          f"best of {args.repeats}; gymnasium: one env, {gym_steps} steps from a Python loop, best "
          f"of {args.gym_repeats}; ratio = ours / gymnasium; total {total_s:.1f} s)")

    result = {"meta": meta, "rows": rows, "total_s": total_s}
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
        print(f"wrote {args.json}")
    return result


if __name__ == "__main__":
    main()
