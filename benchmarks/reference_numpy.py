"""Per-step NumPy baseline of AC-SF and AC-MVD on gymnasium's environments.

This is the loop a user would write without jaxmvd: one gymnasium environment, one step at a
time, dense radial-basis features computed with NumPy, and the authors' update rules (see
/work/shared/REFERENCE.md). It is a benchmark baseline, not part of the library; it does not use
JAX.

Algorithm (both estimators):
- features: the observation is scaled to [-1, 1] with the observation-space bounds; a full grid
  of 15 centres per dimension from ``linspace(-1, 1, 15)``;
  ``phi_i(z) = exp(-||z - c_i||^2 / (2 * 0.1^2)) / (0.1 * sqrt(2 pi))``.
- policy ``a ~ N(mu, sigma^2)`` with ``mu = theta . phi(s)``; critic ``V(s) = eta . phi(s)``;
  ``theta`` and ``eta`` start at zero. ``sigma`` (the standard deviation) is annealed linearly
  once per episode from 0.5 (first episode) to 0.1 (last episode).
- every step: ``delta = r + gamma V(s') (1 - done) - V(s)``, where ``done`` is termination or the
  episode's last step (truncation treated as terminal, as in the authors' code); critic first,
  ``eta += 5e-3 delta phi(s)``; then the actor:
  SF  ``theta += 1e-4 delta (a - mu) / sigma^2 phi(s)``;
  MVD one draw ``W ~ Weibull(shape 2, scale sqrt(2))``, ``a+- = mu +- sigma W``, each branch one
  environment step from the same state ``s``, ``Q+- = r+- + gamma V(s'+-)`` with the updated
  critic (0 bootstrap if that branch terminated), ``theta += 1e-4 (Q+ - Q-) phi(s)`` (the
  authors' code leaves out the constant ``1 / (sqrt(2 pi) sigma)``).
- an episode stops early on termination (MountainCar's flag). No gradient clipping.

Each epoch does the same three things as an epoch of `jaxmvd.train`, so that their times per
epoch compare like with like (each part is timed on its own as well):
- the variance probe (``probe_samples`` estimates, default 10, 0 to skip): at the episode's first
  state, frozen, with nothing updated, ``probe_samples`` draws of the actor's signal (SF
  ``(Q(a) - V(s)) (a - mu) / sigma^2``, ``a`` fresh; MVD ``Q+ - Q-``, ``W`` fresh), each branch
  one environment step from that state; their variance (ddof 1) is logged;
- the training episode above;
- the evaluation episode (``evaluate``, default on): from a fresh initial state, the mean action
  ``mu(s)`` until termination or the episode length; its summed reward is logged.

Usage::

    python benchmarks/reference_numpy.py --env pendulum --estimator mvd --epochs 5
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np

GAMMA = 0.99
ACTOR_LR = 1e-4
CRITIC_LR = 5e-3
SIGMA_START = 0.5
SIGMA_END = 0.1
RBF_PER_DIM = 15
RBF_WIDTH = 0.1

# name -> (gymnasium id, observation low, observation high, default episode length)
ENVS = {
    "pendulum": ("Pendulum-v1", [-1.0, -1.0, -8.0], [1.0, 1.0, 8.0], 200),
    "mountaincar": ("MountainCarContinuous-v0", [-1.2, -0.07], [0.6, 0.07], 999),
}
ESTIMATORS = ("sf", "mvd")


def rbf_centres(dim: int, n: int = RBF_PER_DIM) -> np.ndarray:
    """Full grid of ``n**dim`` centres in [-1, 1]^dim, shape ``(n**dim, dim)``."""
    axis = np.linspace(-1.0, 1.0, n)
    grid = np.meshgrid(*([axis] * dim), indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


def run(
    env_name: str,
    estimator: str,
    epochs: int,
    episode_length: int | None = None,
    seed: int = 0,
    evaluate: bool = True,
    probe_samples: int = 10,
) -> dict:
    """Train AC-SF or AC-MVD for ``epochs`` episodes and time it.

    Returns a dict with ``returns`` (per-episode sum of the trajectory's rewards, np.ndarray),
    ``eval_returns`` and ``grad_variance`` (NaN where skipped), ``wall_s`` and ``cpu_s`` (the
    whole loop, ``time.perf_counter`` and ``time.process_time``), ``s_per_epoch`` and
    ``cpu_s_per_epoch`` (all three parts), ``train_s_per_epoch`` (the training episodes' wall
    time alone), ``epoch_wall_s`` (per epoch), ``part_wall_s`` (total wall seconds of probe,
    train and eval), ``steps`` (environment steps of the trajectory per episode), ``sigmas``,
    the final weights ``theta`` and ``eta`` (full-grid order, as ``rbf_centres``), and the
    configuration used.
    """
    if env_name not in ENVS:
        raise ValueError(f"env_name must be one of {sorted(ENVS)}, got {env_name!r}")
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {list(ESTIMATORS)}, got {estimator!r}")
    if isinstance(epochs, bool) or not isinstance(epochs, (int, np.integer)) or epochs < 1:
        raise ValueError(f"epochs must be a positive integer, got {epochs!r}")
    gym_id, low, high, default_len = ENVS[env_name]
    if episode_length is None:
        episode_length = default_len
    if (
        isinstance(episode_length, bool)
        or not isinstance(episode_length, (int, np.integer))
        or episode_length < 1
    ):
        raise ValueError(f"episode_length must be a positive integer, got {episode_length!r}")
    if isinstance(probe_samples, bool) or not isinstance(probe_samples, (int, np.integer)) or (
            probe_samples < 0 or probe_samples == 1):
        raise ValueError(f"probe_samples must be 0 or an integer >= 2, got {probe_samples!r}")
    epochs, episode_length = int(epochs), int(episode_length)
    mvd = estimator == "mvd"

    env = gymnasium.make(gym_id).unwrapped  # no TimeLimit: we control the episode length
    low = np.asarray(low, dtype=np.float64)
    high = np.asarray(high, dtype=np.float64)
    scale = 2.0 / (high - low)
    # Centres stored as (dim, m), contiguous per dimension: the broadcast subtraction and the
    # reduction then run over long contiguous rows (about 3x faster than the (m, dim) layout).
    centres_t = np.ascontiguousarray(rbf_centres(low.size).T)
    neg_inv_two_w2 = -1.0 / (2.0 * RBF_WIDTH**2)
    norm = 1.0 / (RBF_WIDTH * np.sqrt(2.0 * np.pi))

    def features(obs: np.ndarray) -> np.ndarray:
        z = (obs - low) * scale - 1.0  # float32 observation -> float64, scaled to [-1, 1]
        d = centres_t - z[:, None]  # differences to all centres, (dim, m)
        return norm * np.exp(np.einsum("ij,ij->j", d, d) * neg_inv_two_w2)

    m = centres_t.shape[1]
    theta = np.zeros(m)
    eta = np.zeros(m)
    sigmas = np.linspace(SIGMA_START, SIGMA_END, epochs)
    rng = np.random.default_rng(seed)
    returns = np.zeros(epochs)
    steps = np.zeros(epochs, dtype=np.int64)
    epoch_wall = np.zeros(epochs)
    action = np.zeros(1)  # reused action buffer for env.step

    eval_returns = np.full(epochs, np.nan)
    grad_variance = np.full(epochs, np.nan)
    parts = np.zeros(3)  # wall seconds of probe, training episodes, evaluation episodes

    def q_branch(state, a_branch):
        """Q(s, a) = r + gamma V(s'): one step from `state` (restored afterwards by the caller)."""
        env.state = state.copy()
        action[0] = a_branch
        obs_b, r_b, term_b, _, _ = env.step(action)
        return r_b if term_b else r_b + GAMMA * (eta @ features(obs_b))

    def probe(state, phi, sigma):
        """Variance of probe_samples actor signals at the frozen state; nothing is updated."""
        mu, v = theta @ phi, eta @ phi
        draws = np.empty(probe_samples)
        for i in range(probe_samples):
            if mvd:
                w = sigma * np.sqrt(2.0) * rng.weibull(2.0)
                draws[i] = q_branch(state, mu + w) - q_branch(state, mu - w)
            else:
                a = mu + sigma * rng.standard_normal()
                draws[i] = (q_branch(state, a) - v) * (a - mu) / sigma**2
        env.state = state.copy()  # back at the episode's first state
        return np.var(draws, ddof=1)

    def evaluation():
        """One episode with the mean action from a fresh initial state; its summed reward."""
        obs, _ = env.reset()
        total = 0.0
        for _ in range(episode_length):
            action[0] = theta @ features(obs)
            obs, r, terminated, _, _ = env.step(action)
            total += r
            if terminated:
                break
        return total

    wall0, cpu0 = time.perf_counter(), time.process_time()
    for ep in range(epochs):
        t_ep = time.perf_counter()
        sigma = sigmas[ep]
        inv_var = 1.0 / sigma**2
        noise = rng.standard_normal(episode_length)
        if mvd:
            weib = np.sqrt(2.0) * rng.weibull(2.0, episode_length)
        obs, _ = env.reset(seed=seed if ep == 0 else None)
        phi = features(obs)
        if probe_samples:
            grad_variance[ep] = probe(env.state.copy(), phi, sigma)
        t_train = time.perf_counter()
        parts[0] += t_train - t_ep
        total = 0.0
        t = 0
        for t in range(episode_length):
            mu = theta @ phi
            a = mu + sigma * noise[t]
            if mvd:
                state = env.state.copy()  # the trajectory's current state s
            action[0] = a
            obs_next, r, terminated, _, _ = env.step(action)
            total += r
            phi_next = features(obs_next)
            done = terminated or t == episode_length - 1
            v_next = 0.0 if done else eta @ phi_next
            delta = r + GAMMA * v_next - eta @ phi
            eta += (CRITIC_LR * delta) * phi  # critic first
            if mvd:
                state_next = env.state  # the trajectory's s' (step made a fresh array)
                w = sigma * weib[t]
                q = [q_branch(state, a_branch) for a_branch in (mu + w, mu - w)]
                env.state = state_next  # back on the trajectory
                theta += (ACTOR_LR * (q[0] - q[1])) * phi
            else:
                theta += (ACTOR_LR * delta * (a - mu) * inv_var) * phi
            phi = phi_next
            if terminated:
                break
        returns[ep] = total
        steps[ep] = t + 1
        t_eval = time.perf_counter()
        parts[1] += t_eval - t_train
        if evaluate:
            eval_returns[ep] = evaluation()
        parts[2] += time.perf_counter() - t_eval
        epoch_wall[ep] = time.perf_counter() - t_ep
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    env.close()

    return {
        "returns": returns,
        "eval_returns": eval_returns,
        "grad_variance": grad_variance,
        "wall_s": wall,
        "cpu_s": cpu,
        "s_per_epoch": wall / epochs,
        "cpu_s_per_epoch": cpu / epochs,
        "train_s_per_epoch": parts[1] / epochs,
        "part_wall_s": {"probe": parts[0], "train": parts[1], "eval": parts[2]},
        "epoch_wall_s": epoch_wall,
        "steps": steps,
        "sigmas": sigmas,
        "env": gym_id,
        "estimator": estimator,
        "epochs": epochs,
        "episode_length": episode_length,
        "seed": seed,
        "evaluate": evaluate,
        "probe_samples": probe_samples,
        "n_features": m,
        "theta": theta,
        "eta": eta,
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Per-step NumPy AC-SF / AC-MVD baseline (gymnasium)")
    p.add_argument("--env", choices=sorted(ENVS), default="pendulum")
    p.add_argument("--estimator", choices=ESTIMATORS, default="mvd")
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--episode-length", type=int, default=None,
                   help="steps per episode (default: 200 pendulum, 999 mountaincar)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-eval", action="store_true", help="skip the evaluation episode")
    p.add_argument("--probe-samples", type=int, default=10,
                   help="variance-probe estimates per epoch (0 skips the probe; default 10)")
    args = p.parse_args(argv)
    try:
        out = run(args.env, args.estimator, args.epochs, args.episode_length, args.seed,
                  evaluate=not args.no_eval, probe_samples=args.probe_samples)
    except ValueError as e:
        p.error(str(e))
    print(f"{out['env']} {out['estimator']}: {out['epochs']} epochs x {out['episode_length']} "
          f"steps, seed {out['seed']}, {out['n_features']} features")
    print(f"seconds per epoch: {out['s_per_epoch']:.4f} wall, {out['cpu_s_per_epoch']:.4f} CPU "
          f"(total {out['wall_s']:.2f} s wall, {out['cpu_s']:.2f} s CPU)")
    parts = ", ".join(f"{k} {v / out['epochs'] * 1e3:.2f}" for k, v in out["part_wall_s"].items())
    print(f"ms per epoch by part: {parts}")
    print("returns:", np.array2string(out["returns"], precision=1, max_line_width=100))
    if args.probe_samples:
        print("grad variance:", np.array2string(out["grad_variance"], precision=3,
                                                max_line_width=100))


if __name__ == "__main__":
    main()
