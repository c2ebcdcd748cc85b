"""Shared machinery for the classic-control environments behind brax's `Env` interface.

An environment here is a pure function of (params, physical state, action). The env object only
holds the immutable params pytree; the physical state `q` lives in `State.pipeline_state`, so
"reset to any state" is `reset_to(q)`.
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

# Importing brax imports mujoco, whose MJX module prints "Failed to import warp" on stdout when the
# optional warp package is missing. Our users' stdout carries only our own output.
with contextlib.redirect_stdout(io.StringIO()):
    from brax.envs.base import Env, State  # noqa: E402


def params_dataclass(cls):
    """A frozen dataclass registered as a pytree whose every field is a leaf (so it vmaps)."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    return jax.tree_util.register_dataclass(
        cls, data_fields=[f.name for f in dataclasses.fields(cls)], meta_fields=[])


def validated_params(params_cls, positive: tuple[str, ...], overrides: dict[str, Any], env_name: str):
    """Build `params_cls(**overrides)` after checking every key and value, with one-line errors."""
    names = [f.name for f in dataclasses.fields(params_cls)]
    for key, value in overrides.items():
        if key not in names:
            raise ValueError(f"unknown parameter {key!r} for {env_name}; allowed: {', '.join(names)}")
        if isinstance(value, jax.core.Tracer):
            continue
        arr = np.asarray(value)
        if not np.issubdtype(arr.dtype, np.number) or arr.dtype == bool:
            raise ValueError(f"{env_name} parameter {key}={value!r} must be a number")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{env_name} parameter {key}={value!r} must be finite")
        if key in positive and not np.all(arr > 0):
            raise ValueError(f"{env_name} parameter {key}={value!r} must be > 0")
    return params_cls(**overrides)


class ClassicControlEnv(Env):
    """A brax `Env` over a 2-d physical state `q` with a scalar action.

    Subclasses define `params_cls`, `positive_params`, `initial_q(params, rng)`,
    `dynamics(params, q, u) -> (q_next, reward, done)` and `observe(q)`, plus the
    observation and action bounds and gym's registered time limit `max_episode_steps`.
    """

    name: ClassVar[str]
    params_cls: ClassVar[type]
    positive_params: ClassVar[tuple[str, ...]] = ()
    max_episode_steps: ClassVar[int]
    # Whether an episode can end before the time limit (a goal or a failure state).
    terminates_early: ClassVar[bool] = True
    observation_low: ClassVar[np.ndarray]
    observation_high: ClassVar[np.ndarray]
    action_low: ClassVar[float]
    action_high: ClassVar[float]

    def __init__(self, params=None, **overrides):
        if params is not None and overrides:
            raise ValueError("pass either a params object or keyword overrides, not both")
        if params is None:
            params = validated_params(self.params_cls, self.positive_params, overrides, self.name)
        self.params = params

    # --- the physics, pure functions of (params, q, u) -------------------------------------------
    @staticmethod
    def initial_q(params, rng):  # pragma: no cover - abstract
        raise NotImplementedError

    @staticmethod
    def dynamics(params, q, u):  # pragma: no cover - abstract
        raise NotImplementedError

    @staticmethod
    def observe(q):  # pragma: no cover - abstract
        raise NotImplementedError

    # --- brax's Env interface --------------------------------------------------------------------
    def reset(self, rng: jax.Array) -> State:
        """A State drawn from gym's reset distribution; `rng` may be a typed or a legacy key."""
        return self.reset_to(self.initial_q(self.params, rng))

    def reset_to(self, q: jax.Array) -> State:
        """A State at the exact physical state `q` (what `pipeline_state` holds)."""
        q = jnp.asarray(q)
        if not jnp.issubdtype(q.dtype, jnp.floating):
            q = q.astype(jnp.float32)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=q, obs=self.observe(q), reward=zero, done=zero)

    def step(self, state: State, action: jax.Array) -> State:
        """One transition; `info` and `metrics` of the incoming state are kept."""
        q = state.pipeline_state
        u = jnp.reshape(jnp.asarray(action, q.dtype), ())
        q_next, reward, done = self.dynamics(self.params, q, u)
        return state.replace(pipeline_state=q_next, obs=self.observe(q_next),
                             reward=reward.astype(jnp.float32), done=done.astype(jnp.float32))

    @property
    def observation_size(self) -> int:
        return int(len(self.observation_low))

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "jax"

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params})"

    # Two envs of the same class with equal scalar params are the same env (what the trainer's
    # cache of compiled programs relies on); params holding arrays compare by identity.
    def _value_key(self):
        values = dataclasses.astuple(self.params) if dataclasses.is_dataclass(self.params) else None
        if values is None or not all(isinstance(v, (int, float, np.integer, np.floating))
                                     for v in values):
            return None
        return type(self), tuple(float(v) for v in values)

    def __eq__(self, other) -> bool:
        mine = self._value_key()
        if mine is None or not isinstance(other, ClassicControlEnv):
            return self is other
        return mine == other._value_key()

    def __hash__(self) -> int:
        key = self._value_key()
        return hash(key) if key is not None else object.__hash__(self)
