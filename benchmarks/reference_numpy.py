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
) -> dict:
    """Train AC-SF or AC-MVD for ``epochs`` episodes and time it.

    Returns a dict with ``returns`` (per-episode sum of the trajectory's rewards, np.ndarray),
    ``wall_s`` and ``cpu_s`` (the whole training loop, ``time.perf_counter`` and
    ``time.process_time``), ``s_per_epoch`` (wall seconds per epoch), ``epoch_wall_s`` (per
    episode), ``steps`` (environment steps of the trajectory per episode), ``sigmas``, and the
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
                q = []
                for a_branch in (mu + w, mu - w):
                    env.state = state.copy()
                    action[0] = a_branch
                    obs_b, r_b, term_b, _, _ = env.step(action)
                    q.append(r_b if term_b else r_b + GAMMA * (eta @ features(obs_b)))
                env.state = state_next  # back on the trajectory
                theta += (ACTOR_LR * (q[0] - q[1])) * phi
            else:
                theta += (ACTOR_LR * delta * (a - mu) * inv_var) * phi
            phi = phi_next
            if terminated:
                break
        returns[ep] = total
        steps[ep] = t + 1
        epoch_wall[ep] = time.perf_counter() - t_ep
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    env.close()

    return {
        "returns": returns,
        "wall_s": wall,
        "cpu_s": cpu,
        "s_per_epoch": wall / epochs,
        "cpu_s_per_epoch": cpu / epochs,
        "epoch_wall_s": epoch_wall,
        "steps": steps,
        "sigmas": sigmas,
        "env": gym_id,
        "estimator": estimator,
        "epochs": epochs,
        "episode_length": episode_length,
        "seed": seed,
        "n_features": m,
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="Per-step NumPy AC-SF / AC-MVD baseline (gymnasium)")
    p.add_argument("--env", choices=sorted(ENVS), default="pendulum")
    p.add_argument("--estimator", choices=ESTIMATORS, default="mvd")
    p.add_argument("--epochs", type=int, default=5)
    p.add_argument("--episode-length", type=int, default=None,
                   help="steps per episode (default: 200 pendulum, 999 mountaincar)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    try:
        out = run(args.env, args.estimator, args.epochs, args.episode_length, args.seed)
    except ValueError as e:
        p.error(str(e))
    print(f"{out['env']} {out['estimator']}: {out['epochs']} epochs x {out['episode_length']} "
          f"steps, seed {out['seed']}, {out['n_features']} features")
    print(f"seconds per epoch: {out['s_per_epoch']:.4f} wall, {out['cpu_s_per_epoch']:.4f} CPU "
          f"(total {out['wall_s']:.2f} s wall, {out['cpu_s']:.2f} s CPU)")
    print("returns:", np.array2string(out["returns"], precision=1, max_line_width=100))


if __name__ == "__main__":
    main()
