"""jaxmvd's batched actor-critic (`Config.a2c`) beside rejax's PPO run as an A2C, in one process.

    python benchmarks/a2c_peer.py [--rounds 3] [--steps 192000] [--seeds 10]
                                  [--sides rejax,sf,mvd] [--out benchmarks/results/a2c_peer.md]

Both sides: gymnax Pendulum-v1 (200-step episodes), --seeds seeds as one jitted, vmapped
computation split over the CPU devices (one per core, jaxmvd's default, JAX_NUM_CPU_DEVICES),
16 envs x 8 steps per update, (64, 64) tanh MLPs for the policy's mean and for the critic,
Adam 3e-4 for both, gamma 0.99, GAE(0.95), normalised advantages, no gradient clipping, the time
limit taken as a termination (no bootstrap there), a state-independent log sigma learned from
sigma = 1 by the actor's Adam, --steps agent steps per seed.

- rejax (the `bench` extra): `rejax.PPO` with 1 epoch, 1 minibatch, no entropy term and
  vf_coef 1: one gradient step per rollout at ratio 1, where the clipped objectives (ratio and
  value) equal the plain ones and so do their gradients, i.e. A2C. rejax normalises the
  advantages over the minibatch (the whole batch here), counts 16 agent steps per env step
  (total_timesteps), and takes gymnax's `done` as a termination in its GAE; its env is
  `DoneEnv`, gymnax's env with the 5-value step rejax 0.1.3 unpacks (done = terminated or
  truncated; gymnax >= 1.0 returns 6 values). Evaluation: once, after training (eval_freq =
  the whole run), one episode of the clipped mean action per seed.
- jaxmvd: `Config.a2c` through `jaxmvd.train` (`peer_config`), estimator "sf" (the same
  gradient as PPO's at ratio 1) and "mvd", grad_variance_samples=0 (no variance probe); an
  epoch is 25 updates and ends with one mean-action evaluation episode (rejax evaluates once;
  jaxmvd's 60 episodes are run and timed, a small share of an epoch).

Printed per side: agent steps/s (the policy's own env steps), all steps/s (MVD's branch steps
counted, `Result.env_steps`), the compile seconds, and the final mean-action return, mean and
95% Student-t interval over the seeds. Rounds run the sides in turn (the order rotated each
round, every side compiled in round 1); the table gives the medians over rounds of the
throughput (compile: round 1's) and of each round's ratio to rejax's rate in that round. The Markdown table is written whole to --out.

Differences that remain (the script cannot remove them):
- initialisation: rejax's flax Dense layers are LeCun-normal throughout, log std 0; jaxmvd's
  MLP has a zero output layer (the mean starts at 0), sigma_init 1;
- normalisation: rejax divides by std + 1e-8, jaxmvd by max(std, 1e-8);
- sigma: jaxmvd floors the learned sigma at sigma_final (1e-3 here; rejax has no floor);
- rejax clips the executed action to [-2, 2] before gymnax's step (which clips it again),
  jaxmvd passes it unclipped to gymnax's step_env, which clips it: the same transition;
- rejax's step computes a reset every step (gymnax's auto-reset), as jaxmvd's rollout does;
- MVD on the jaxmvd side learns sigma from 4 more branch actions per step (2D for the mean,
  2D for sigma); its "all steps" count them.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

from benchmark_output import write_whole

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ENV_ID = "Pendulum-v1"
NUM_ENVS, ROLLOUT, HIDDEN, LR, GAMMA, LAMBDA = 16, 8, (64, 64), 3e-4, 0.99, 0.95
SIGMA_INIT, SIGMA_FLOOR = 1.0, 1e-3
SIDES = ("rejax", "sf", "mvd")


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    p.add_argument("--steps", type=int, default=192_000,
                   help="agent steps per seed, a multiple of 3200 (an epoch; default 192000)")
    p.add_argument("--seeds", type=int, default=10, help="seeds (default 10)")
    p.add_argument("--sides", default=",".join(SIDES),
                   help=f"comma list of {', '.join(SIDES)} (default all)")
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "a2c_peer.md"),
                   help="the Markdown table, written whole ('' for none)")
    args = p.parse_args(argv)
    for name in ("rounds", "steps", "seeds"):
        if getattr(args, name) < 1:
            p.error(f"--{name}={getattr(args, name)} must be >= 1")
    per_epoch = NUM_ENVS * ROLLOUT * (-(-200 // ROLLOUT))
    if args.steps % per_epoch:
        p.error(f"--steps={args.steps} must be a multiple of {per_epoch} (one epoch)")
    args.sides = [s for s in args.sides.split(",") if s]
    bad = [s for s in args.sides if s not in SIDES]
    if bad or not args.sides:
        p.error(f"--sides={','.join(args.sides)!r}: allowed {', '.join(SIDES)}")
    return args


# ----------------------------------------------------------------------------------------------
# jaxmvd's side
# ----------------------------------------------------------------------------------------------
def peer_config(estimator: str, steps: int, seeds: int):
    """`Config.a2c` at the comparison's settings (see the module's docstring)."""
    from jaxmvd import Config
    epochs = steps // (NUM_ENVS * ROLLOUT * (-(-200 // ROLLOUT)))
    return Config.a2c(f"gymnax:{ENV_ID}", estimator, num_seeds=seeds, epochs=epochs,
                      num_envs=NUM_ENVS, rollout_length=ROLLOUT, hidden=HIDDEN,
                      activation="tanh", actor_lr=LR, critic_lr=LR, gamma=GAMMA,
                      gae_lambda=LAMBDA, normalize_advantage=True, max_grad_norm=None,
                      bootstrap_on_truncation=False, critic_first=False,
                      sigma_schedule="learn", sigma_init=SIGMA_INIT, sigma_final=SIGMA_FLOOR,
                      sigma_lr=LR, grad_variance_samples=0)


def run_ours(cfg, key: int = 0) -> dict:
    from jaxmvd import train
    res = train(cfg, key)
    agent = cfg.num_runs * cfg.epochs * (-(-res.env_info["episode_length"] // ROLLOUT)) \
        * NUM_ENVS * ROLLOUT
    final = res.eval_returns[:, 0, -1]
    return dict(compile_s=res.timings["compile_seconds"], run_s=res.timings["run_seconds"],
                agent_steps=agent, all_steps=float(res.env_steps[:, :, -1].sum()), final=final)


# ----------------------------------------------------------------------------------------------
# rejax's side
# ----------------------------------------------------------------------------------------------
class DoneEnv:
    """A gymnax env with the old 5-value step rejax 0.1.3 unpacks: (obs, state, reward, done,
    info), done = terminated or truncated (gymnax's step auto-resets at either); everything else
    is the wrapped env's."""

    def __init__(self, env):
        self._env = env

    def __getattr__(self, name):
        if name.startswith("__") or name == "_env":   # copying, before _env is set
            raise AttributeError(name)
        return getattr(self._env, name)

    def step(self, key, state, action, params=None):
        obs, state, reward, terminated, truncated, info = self._env.step(key, state, action,
                                                                         params)
        return obs, state, reward, terminated | truncated, info

    def reset(self, key, params=None):
        return self._env.reset(key, params)


def rejax_algo(steps: int):
    """rejax's PPO as A2C at the comparison's settings, evaluated once after training by one
    episode of the clipped mean action."""
    import gymnax
    import jax.numpy as jnp
    from rejax import PPO
    from rejax.evaluate import evaluate

    env, params = gymnax.make(ENV_ID)
    env = DoneEnv(env)
    algo = PPO.create(env=env, env_params=params, num_envs=NUM_ENVS, num_steps=ROLLOUT,
                      num_epochs=1, num_minibatches=1, learning_rate=LR, gamma=GAMMA,
                      gae_lambda=LAMBDA, ent_coef=0.0, vf_coef=1.0, max_grad_norm=jnp.inf,
                      total_timesteps=steps, eval_freq=steps, skip_initial_evaluation=True,
                      normalize_observations=False, normalize_rewards=False,
                      agent_kwargs=dict(activation="tanh", hidden_layer_sizes=HIDDEN))
    low, high = params.max_torque * -1.0, params.max_torque

    def mean_episode(algo, ts, rng):
        def act(obs, _):
            mean = algo.actor.apply(ts.actor_ts.params, obs[None],
                                    method=lambda m, o: m._action_dist(o).loc)
            return jnp.clip(mean[0], low, high)
        return evaluate(act, rng, algo.env, algo.env_params, 1, params.max_steps_in_episode)[1]

    return algo.replace(eval_callback=mean_episode)


def rejax_program(algo, seeds: int):
    """(compile seconds, the compiled seeds' training) over the CPU devices."""
    import jax
    import numpy as np
    from jax.sharding import Mesh, PartitionSpec as P

    devices = jax.devices()
    if seeds % len(devices):
        raise ValueError(f"--seeds={seeds} must be a multiple of the {len(devices)} devices for "
                         "rejax's side")
    mesh = Mesh(np.array(devices), ("runs",))
    fn = jax.jit(jax.shard_map(jax.vmap(algo.train), mesh=mesh, in_specs=P("runs"),
                               out_specs=P("runs"), check_vma=False))
    keys = jax.random.split(jax.random.PRNGKey(0), seeds)
    t0 = time.perf_counter()
    compiled = fn.lower(keys).compile()
    return time.perf_counter() - t0, compiled, keys


def run_rejax(compiled, keys, steps: int) -> dict:
    import jax
    import numpy as np
    t0 = time.perf_counter()
    ts, evaluation = jax.block_until_ready(compiled(keys))
    run_s = time.perf_counter() - t0
    n = keys.shape[0]
    return dict(run_s=run_s, agent_steps=n * steps, all_steps=float(n * steps),
                final=np.asarray(evaluation).reshape(n, -1)[:, -1])


# ----------------------------------------------------------------------------------------------
def table(rows: dict, args, load: tuple) -> str:
    from jaxmvd.output import cpu_model
    from jaxmvd.stats import t_ci95
    import jax
    lines = [f"# A2C beside rejax's PPO-as-A2C (`benchmarks/a2c_peer.py`)", "",
             f"`python benchmarks/a2c_peer.py --rounds {args.rounds} --steps {args.steps} "
             f"--seeds {args.seeds}`", "",
             f"{cpu_model()}, {jax.device_count()} CPU devices; load average (1 min) "
             f"{load[0]:.2f} before, {load[1]:.2f} after. gymnax {ENV_ID}, {args.seeds} seeds x "
             f"{args.steps} agent steps, 16 envs x 8 steps per update; medians over "
             f"{args.rounds} interleaved rounds (min-max in brackets).", "",
             "| side | agent steps/s | all steps/s | compile s | final mean-action return "
             "(95% CI) | vs rejax (agent steps/s, paired by round) |", "|---|---|---|---|---|---|"]
    base = rows["rejax"]["agent_rate"] if "rejax" in rows else None
    for side, r in rows.items():
        ag, al = r["agent_rate"], r["all_rate"]
        mean, half = t_ci95(r["final"])
        # paired: each round's rate over rejax's in the same round (the load drifts)
        ratio = f"{statistics.median(a / b for a, b in zip(ag, base)):.2f}x" if base else "-"
        lines.append(f"| {r['name']} | {statistics.median(ag):,.0f} ({min(ag):,.0f}-"
                     f"{max(ag):,.0f}) | {statistics.median(al):,.0f} | {r['compile_s']:.1f} | "
                     f"{mean:.1f} ± {half:.1f} | {ratio} |")
    return "\n".join(lines) + "\n"


NAMES = {"rejax": "rejax PPO, 1 epoch x 1 minibatch (A2C)", "sf": "jaxmvd a2c, sf",
         "mvd": "jaxmvd a2c, mvd"}


def main(argv=None) -> None:
    args = parse(argv)
    import jaxmvd  # noqa: F401  (one CPU device per core, before JAX starts)
    from jaxmvd import backend
    backend.start_jax()
    load0 = os.getloadavg()[0]
    rows = {s: dict(name=NAMES[s], agent_rate=[], all_rate=[], compile_s=None, final=None)
            for s in args.sides}
    cfgs = {s: peer_config(s, args.steps, args.seeds)
            for s in args.sides if s != "rejax"}
    program = None
    for r in range(args.rounds):
        order = args.sides[r % len(args.sides):] + args.sides[:r % len(args.sides)]
        for side in order:
            if side == "rejax":
                if program is None:
                    compile_s, *program = rejax_program(rejax_algo(args.steps), args.seeds)
                    rows[side]["compile_s"] = compile_s
                out = run_rejax(*program, args.steps)
            else:
                out = run_ours(cfgs[side])
                if rows[side]["compile_s"] is None:
                    rows[side]["compile_s"] = out["compile_s"]
            rows[side]["agent_rate"].append(out["agent_steps"] / out["run_s"])
            rows[side]["all_rate"].append(out["all_steps"] / out["run_s"])
            rows[side]["final"] = out["final"]
            print(f"round {r + 1} {side}: {out['agent_steps'] / out['run_s']:,.0f} agent steps/s,"
                  f" {out['all_steps'] / out['run_s']:,.0f} all steps/s, run {out['run_s']:.2f} s",
                  flush=True)
    md = table(rows, args, (load0, os.getloadavg()[0]))
    print(md)
    if args.out:
        write_whole(args.out, md)


if __name__ == "__main__":
    main()
