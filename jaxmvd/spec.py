"""What the env says of itself, and the set-up checks of env and config that run before anything
compiles: `env_spec` (the observation bounds and episode length, as an `EnvSpec`), the memory
check (`weight_bytes`, `WeightMemoryError`; `RunMemoryError` for what a runner counts beyond
the weights, `jaxmvd.algorithms.Runner.memory_per_run`) and which form of actor-critic a config takes
(`uses_fast_path`).

The algorithms see the environment only through brax's `Env` interface (`reset`, `step`,
`action_size`) plus what the env says of itself: `observation_low` / `observation_high` (the RBF
scaling) and `max_episode_steps` (the default episode length); `reset_to` is not needed, since a
brax `State` is a value and stepping it twice is branching.
"""
from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np

from jaxmvd import estimators as est
from jaxmvd import optim, parametrisations
from jaxmvd.fields import MAX_WEIGHT_BYTES

# The most env steps per episode that q_source "rollout" with branch_horizon None may take
# (2 D branches from each of the T steps, each to the episode's end: about 2 D T^2).
MAX_ROLLOUT_STEPS = 2**22


def bare_env(env):
    """The env beneath brax's wrappers (their `unwrapped`), or env itself where it is bare: where
    the env says what it is (max_episode_steps, observation bounds, terminates_early,
    exact_gradient, ...)."""
    return getattr(env, "unwrapped", env)


class EnvSpec(NamedTuple):
    """The env's observation bounds (float32 vectors, None where the env has none or the config
    needs none) and the episode length."""
    low: Optional[np.ndarray]
    high: Optional[np.ndarray]
    length: int


class WeightMemoryError(ValueError):
    """A config whose runs' float32 weights (actor and critic) exceed the memory limit; its
    attributes say what sets the size (num_seeds, num_repeats, rbf_per_dim, obs_dim)."""

    def __init__(self, cfg, obs_dim: int, limit: int):
        self.num_seeds, self.num_repeats = cfg.num_seeds, cfg.num_repeats
        self.rbf_per_dim, self.obs_dim, self.limit = cfg.rbf_per_dim, obs_dim, limit
        self.features = cfg.rbf_per_dim ** obs_dim
        self.bytes = 2 * 4 * self.features * cfg.num_runs
        super().__init__(
            f"the weights of num_seeds={cfg.num_seeds} x num_repeats={cfg.num_repeats} = "
            f"{cfg.num_runs} runs x {self.features} features (rbf_per_dim={cfg.rbf_per_dim} ** "
            f"{obs_dim} observation dims) x 2 (actor, critic) float32 take "
            f"{self.bytes / 2**30:.1f} GiB, more than max_weight_bytes={limit / 2**30:.3g} GiB")


class RunMemoryError(ValueError):
    """A config whose runs together hold more than the memory limit, counted by its runner
    (`jaxmvd.algorithms.Runner.memory_per_run`: e.g. A2C's rollout batch); the message names the
    largest part, its fields and the figures. Attributes: part (the largest `MemoryPart`),
    per_run and bytes (all runs), limit."""

    def __init__(self, cfg, part, per_run: int, limit: int):
        self.part, self.per_run, self.limit = part, per_run, limit
        self.bytes = per_run * cfg.num_runs
        lower = " or ".join(part.fields + ("num_seeds", "num_repeats"))
        super().__init__(
            f"{part.what} take {_gib(part.bytes)} per run ({_gib(per_run)} with the rest it "
            f"holds) x num_seeds={cfg.num_seeds} x num_repeats={cfg.num_repeats} = "
            f"{_gib(self.bytes)}, more than max_weight_bytes={limit / 2**30:.3g} GiB "
            f"(--max-memory); lower {lower}")


def _gib(size: int) -> str:
    gib = size / 2**30
    return f"{gib:.0f} GiB" if gib >= 100 else f"{gib:.3g} GiB"


def uses_fast_path(cfg, env) -> bool:
    """Whether cfg on env takes the factorised fast path (`jaxmvd.algorithms.fast_ac.FastAC`):
    algorithm "ac" with rbf + sgd for both nets and one action (`Config.general` false); else the
    general form (`jaxmvd.algorithms.general_ac`, and every other algorithm)."""
    return not (cfg.general or int(env.action_size) != 1)


def episode_length(env, cfg) -> int:
    """cfg.episode_length, else the env's own max_episode_steps (one-line error if neither)."""
    if cfg.episode_length is not None:
        return int(cfg.episode_length)
    base = bare_env(env)
    length = getattr(base, "max_episode_steps", None)
    if length is None:
        raise ValueError(f"env {type(base).__name__} has no max_episode_steps; "
                         "set episode_length")
    return int(length)


def env_spec(env, cfg, max_weight_bytes: int = MAX_WEIGHT_BYTES) -> EnvSpec:
    """The env's `EnvSpec` for cfg, after the checks of its interface, bounds and memory
    (one-line ValueError, `WeightMemoryError` for the memory)."""
    base = bare_env(env)
    if not all(hasattr(env, name) for name in ("reset", "step", "action_size")):
        raise ValueError(f"env={type(env).__name__} is not a brax Env: it needs reset, step and "
                         "action_size")
    if not uses_fast_path(cfg, env):
        return _general_spec(env, cfg, max_weight_bytes)
    low = getattr(base, "observation_low", None)
    high = getattr(base, "observation_high", None)
    if low is None or high is None:
        raise ValueError(f"env {type(base).__name__} has no observation_low/observation_high; "
                         "the RBF features need finite observation bounds: use policy and "
                         "critic 'linear' or 'mlp' (--policy linear --critic linear)")
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    if low.ndim != 1 or low.shape != high.shape or not np.all(np.isfinite(low) & np.isfinite(high)
                                                              & (high > low)):
        raise ValueError(f"observation bounds low={low.tolist()} high={high.tolist()} must be "
                         "finite vectors with high > low")
    length = episode_length(env, cfg)
    if weight_bytes(cfg, env) > max_weight_bytes:
        raise WeightMemoryError(cfg, len(low), max_weight_bytes)
    return EnvSpec(low, high, int(length))


def _general_spec(env, cfg, max_weight_bytes: int = MAX_WEIGHT_BYTES) -> EnvSpec:
    """The general path's checks: bounds only where an rbf parametrisation needs them, the
    parameters (and optimiser states) of the chosen parametrisations within max_weight_bytes."""
    base = bare_env(env)
    action_dim = int(env.action_size)
    if action_dim < 1:
        raise ValueError(f"env action_size={action_dim}; the Gaussian policy needs at least 1")
    obs_dim = getattr(env, "observation_size", None)
    if not isinstance(obs_dim, (int, np.integer)) or obs_dim < 1:
        raise ValueError(f"env {type(base).__name__} has observation_size={obs_dim!r}; the "
                         "general path needs a vector observation")
    if cfg.mvd_branch_state != "current":
        raise ValueError(f"mvd_branch_state={cfg.mvd_branch_state!r} is the fast path's only "
                         f"(policy=critic='rbf', sgd, one action); use 'current' with "
                         f"policy={cfg.policy!r}")
    low = getattr(base, "observation_low", None)
    high = getattr(base, "observation_high", None)
    if low is not None and high is not None:
        low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
        if low.shape != (obs_dim,) or high.shape != (obs_dim,) or not np.all(
                np.isfinite(low) & np.isfinite(high) & (high > low)):
            low = high = None
    else:
        low = high = None
    for what, name, out in (("policy", cfg.policy, action_dim), ("critic", cfg.critic, 1)):
        parametrisations.check(name, what, cfg, int(obs_dim), low, high)
    length = episode_length(env, cfg)
    _check_q_source(cfg, base, action_dim, length)
    floats = _general_floats(cfg, env)
    size = 4 * floats * cfg.num_runs
    if size > max_weight_bytes:
        raise ValueError(f"policy={cfg.policy!r}, critic={cfg.critic!r} hold {floats} floats per "
                         f"run with their optimiser states ({size / 2**30:.1f} GiB for "
                         f"{cfg.num_runs} runs); at most max_weight_bytes="
                         f"{max_weight_bytes / 2**30:.3g} GiB")
    return EnvSpec(low, high, int(length))


def _check_q_source(cfg, base, action_dim: int, length: int) -> None:
    """The env-dependent checks of q_source: "oracle" needs the env's exact_q (and exact_value)
    over its whole horizon; "rollout" to the episode's end within MAX_ROLLOUT_STEPS."""
    name = getattr(base, "name", type(base).__name__)
    if cfg.q_source == "oracle":
        if not all(callable(getattr(base, f, None)) for f in ("exact_q", "exact_value")):
            raise ValueError(f"q_source='oracle' needs an env with exact_q and exact_value (the "
                             f"LQRs, e.g. lqr-1d, lqr-4x2); env {name} has none: use 'rollout' "
                             "or 'critic'")
        horizon = getattr(base, "max_episode_steps", None)
        if length != horizon:
            raise ValueError(f"q_source='oracle' needs episode_length = the env's horizon "
                             f"{horizon} (its exact Q counts the steps left), got "
                             f"episode_length={length}")
    if (cfg.q_source == "rollout" and cfg.branch_horizon is None
            and est.get(cfg.estimator).has_branches):
        steps = 2 * action_dim * length * length
        if steps > MAX_ROLLOUT_STEPS:
            suggest = max(1, MAX_ROLLOUT_STEPS // (2 * action_dim * length))
            raise ValueError(f"q_source='rollout' with branch_horizon=None takes about {steps} "
                             f"env steps per episode (2 x {action_dim} actions x {length}^2 "
                             f"steps), more than {MAX_ROLLOUT_STEPS}: set a branch_horizon, "
                             f"e.g. {suggest}")


def _general_floats(cfg, env) -> int:
    """The floats of one run's parameters and optimiser states on the general path."""
    obs_dim, action_dim = int(env.observation_size), int(env.action_size)
    # the critic's input has the time left appended under critic_time (shared.critic_input)
    return sum(parametrisations.num_params(name, cfg, dim, out) * (1 + optim.STATE_PER_PARAM[opt])
               for name, dim, out, opt in (
                   (cfg.policy, obs_dim, action_dim, cfg.actor_optimizer),
                   (cfg.critic, obs_dim + int(cfg.critic_time), 1, cfg.critic_optimizer)))


def weight_bytes(cfg, env) -> int:
    """The float32 weights (actor and critic, with the general path's optimiser states) of cfg's
    runs, as `check` counts them against max_weight_bytes."""
    if not uses_fast_path(cfg, env):
        return 4 * _general_floats(cfg, env) * cfg.num_runs
    base = bare_env(env)
    return 2 * 4 * cfg.rbf_per_dim ** len(np.asarray(base.observation_low)) * cfg.num_runs


__all__ = ["EnvSpec", "MAX_WEIGHT_BYTES", "MAX_ROLLOUT_STEPS", "RunMemoryError", "WeightMemoryError",
           "env_spec", "episode_length",
           "uses_fast_path", "weight_bytes"]
