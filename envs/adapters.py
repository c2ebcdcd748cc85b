"""gymnax's and brax's own environments behind the same brax `Env` interface as envs/'s.

`envs.make("gymnax:Reacher-misc")` and `envs.make("brax:inverted_pendulum")` (any id those
libraries register with continuous actions and vector observations: `gymnax_ids()`,
`brax_ids()`) return an adapter with `observation_low` / `observation_high` (the library's
declared bounds where every one is finite, else None), `max_episode_steps`, `action_size` and
`action_low` / `action_high`. Steps never auto-reset, so that stepping one State twice is
branching:

- gymnax: the step is the library's `step_env` (its `step` resets at the end of an episode).
  `pipeline_state` is (gymnax's env state, a key); a step splits the key as gymnax's own `step`
  does, k_step, k_next = split(key), calls step_env(k_step, ...) and carries k_next (an env
  whose step_env does not read its key, such as Pendulum-v1, carries the key unsplit, and its
  reset is reset_env(key) itself). done is
  gymnax's `terminated` (`terminates_early`: whether step_env can report it at all; the time
  limit is the trainer's episode length, max_episode_steps =
  params.max_steps_in_episode). Needs gymnax >= 1.1 (whose step_env reports termination only):
  `pip install 'jaxmvd[envs]'`. Environments whose transitions are differentiable are made
  with gymnax's `with_transition_gradients()` (the pathwise estimator needs dQ/da).
- brax: the env of `brax.envs.get_environment(name, backend=...)`, without brax's training
  wrappers (EpisodeWrapper, AutoResetWrapper); max_episode_steps defaults to brax's
  `envs.create` episode length, 1000. The default backend is "mjx": brax's own "generalized",
  "positional" and "spring" pipelines fail on mujoco >= 4 (`MjModel` has no `geom_solmix`).
  brax is a core dependency, mujoco-mjx comes with it.

Importing this module imports neither library: each is imported when such an id is made.
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
from typing import Optional

import jax
import jax.numpy as jnp
from jax.extend import core as jax_core
import numpy as np

from envs._base import Env, State
from envs.ids import EXTRA, PREFIXES, is_adapter_id  # noqa: F401 (adapters.PREFIXES)
# Box bounds at least this large (gymnax writes float32's max for "unbounded") are not bounds.
UNBOUNDED = 1e30
BRAX_EPISODE_LENGTH = 1000   # brax.envs.create's default episode_length
BRAX_BACKEND = "mjx"


def make(name: str, **params) -> Env:
    """The adapter of "gymnax:ID" or "brax:ID"; one-line ValueError for anything else."""
    if not is_adapter_id(name):
        raise ValueError(f"{name!r} is not a gymnax:ID or brax:ID name")
    library, ident = name.split(":", 1)
    return GymnaxEnv(ident, **params) if library == "gymnax" else BraxEnv(ident, **params)


def _strong(tree):
    """Every leaf with a strong dtype (no weak types), so that a State is a fixed carry type."""
    return jax.tree.map(lambda x: jnp.asarray(x, dtype=jnp.asarray(x).dtype), tree)


def _bounds(space, shape):
    """(low, high) float32 vectors of a Box space whose every bound is finite, else (None,
    None)."""
    low, high = getattr(space, "low", None), getattr(space, "high", None)
    if low is None or high is None:
        return None, None
    low = np.broadcast_to(np.asarray(low, np.float64), shape).reshape(-1)
    high = np.broadcast_to(np.asarray(high, np.float64), shape).reshape(-1)
    if not (np.all(np.abs(low) < UNBOUNDED) and np.all(np.abs(high) < UNBOUNDED)):
        return None, None
    return low.astype(np.float32), high.astype(np.float32)


class _Adapter(Env):
    """What both adapters share: the observation size (from an abstract reset), equality."""

    id: str
    observation_low: Optional[np.ndarray] = None
    observation_high: Optional[np.ndarray] = None
    action_low = None
    action_high = None
    max_episode_steps: int

    @property
    def observation_size(self) -> int:
        return self._observation_size

    @property
    def action_size(self) -> int:
        return self._action_size

    @property
    def backend(self) -> str:
        return "jax"

    def _key(self):
        return (type(self), self.id, self._options)

    def __eq__(self, other) -> bool:
        return isinstance(other, _Adapter) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.id!r})"


# ----------------------------------------------------------------------------------------------
# gymnax
# ----------------------------------------------------------------------------------------------
def _import_gymnax(name):
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import gymnax
    except ImportError:
        raise ValueError(f"env {name!r} needs gymnax, an optional extra: {EXTRA}") from None
    return gymnax


def _supported_spaces(env, env_params) -> bool:
    """Whether a gymnax env has continuous (Box) actions and vector (1-D Box) observations."""
    from gymnax.environments import spaces
    obs = env.observation_space(env_params)
    return (isinstance(env.action_space(env_params), spaces.Box)
            and isinstance(obs, spaces.Box) and len(tuple(obs.shape)) == 1)


@functools.lru_cache(maxsize=None)
def _gymnax_ids(registered: tuple) -> tuple:
    import inspect

    import gymnax
    from gymnax.environments import spaces
    factories = getattr(getattr(gymnax, "registration", None), "_registry", {})
    out = []
    for ident in registered:
        # an env class whose action_space is annotated Discrete is left out unbuilt (building
        # some costs seconds, MNISTBandit downloads its data)
        method = getattr(factories.get(ident), "action_space", None)
        ret = inspect.signature(method).return_annotation if callable(method) else None
        if isinstance(ret, type) and issubclass(ret, spaces.Discrete):
            continue
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                env, env_params = gymnax.make(ident)
            if _supported_spaces(env, env_params):
                out.append(ident)
        except Exception:   # an env that cannot even be built here is not one we can run
            continue
    return tuple(out)


def gymnax_ids() -> list:
    """The gymnax ids this adapter runs: continuous (Box) actions and vector observations
    (gymnax.registered_envs filtered by each env's action and observation space; cached)."""
    gymnax = _import_gymnax("gymnax:")
    return list(_gymnax_ids(tuple(gymnax.registered_envs)))


class GymnaxEnv(_Adapter):
    """gymnax's environment `ident` as a brax Env; `params` override gymnax's EnvParams
    fields (e.g. max_steps_in_episode)."""

    def __init__(self, ident: str, **params):
        name = f"gymnax:{ident}"
        gymnax = _import_gymnax(name)
        from gymnax.environments import spaces

        if ident not in gymnax.registered_envs:
            raise ValueError(f"unknown gymnax env {ident!r}; the gymnax envs with continuous "
                             f"actions and vector observations: {', '.join(gymnax_ids())}")
        env, env_params = gymnax.make(ident)
        fields = [f.name for f in dataclasses.fields(env_params)]
        for key in params:
            if key not in fields:
                raise ValueError(f"unknown parameter {key!r} for {name}; its EnvParams fields: "
                                 f"{', '.join(fields)}")
        env_params = env_params.replace(**params)
        if getattr(env, "supports_transition_gradients", False):
            env = env.with_transition_gradients()
        action_space = env.action_space(env_params)
        if not isinstance(action_space, spaces.Box):
            raise ValueError(f"{name} has a {type(action_space).__name__} action space; only "
                             "continuous (Box) actions are supported")
        obs_space = env.observation_space(env_params)
        if not isinstance(obs_space, spaces.Box) or len(tuple(obs_space.shape)) != 1:
            raise ValueError(f"{name} observes {type(obs_space).__name__} of shape "
                             f"{getattr(obs_space, 'shape', None)}; only vector observations "
                             "are supported")
        self.id, self.env, self.params = name, env, env_params
        self._options = tuple(sorted((k, repr(v)) for k, v in params.items()))
        self.action_shape = tuple(action_space.shape)
        self._action_size = int(np.prod(self.action_shape, dtype=np.int64))
        self._observation_size = int(obs_space.shape[0])
        self.observation_low, self.observation_high = _bounds(obs_space, obs_space.shape)
        self.action_low, self.action_high = _bounds(action_space, self.action_shape)
        self.max_episode_steps = int(env_params.max_steps_in_episode)

    def reset(self, rng: jax.Array) -> State:
        """gymnax's reset_env(k_reset); the State carries k_next for the steps' keys, where
        step_env reads one (`step_uses_key`: k_reset, k_next = split(rng)), else rng itself
        (k_reset = rng, carried unread)."""
        k_reset, k_next = jax.random.split(rng) if self.step_uses_key else (rng, rng)
        obs, env_state = self.env.reset_env(k_reset, self.params)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=_strong((env_state, k_next)),
                     obs=jnp.asarray(obs, jnp.float32), reward=zero, done=zero)

    @functools.cached_property
    def _step_facts(self) -> tuple:
        """(whether gymnax's step_env reads its key, whether it can report a termination),
        read off its jaxpr, traced once: an equation or output that takes the key; a
        `terminated` output other than the constant False."""
        key = jax.random.PRNGKey(0)
        _, env_state = jax.eval_shape(self.env.reset_env, key, self.params)
        action = jax.ShapeDtypeStruct(self.action_shape, jnp.float32)
        step = lambda k, s, a: self.env.step_env(k, s, a, self.params)  # noqa: E731
        closed, shapes = jax.make_jaxpr(step, return_shape=True)(key, env_state, action)
        jaxpr = closed.jaxpr
        k = jaxpr.invars[0]
        uses_key = any(v is k for eqn in jaxpr.eqns for v in eqn.invars) or \
            any(v is k for v in jaxpr.outvars)
        outs = jax.tree.unflatten(jax.tree.structure(shapes), jaxpr.outvars)
        terminated = outs[3]
        never = isinstance(terminated, jax_core.Literal) and not bool(terminated.val)
        return uses_key, not never

    @property
    def step_uses_key(self) -> bool:
        """Whether gymnax's step_env reads its key (most continuous-control envs do not)."""
        return self._step_facts[0]

    @property
    def terminates_early(self) -> bool:
        """Whether an episode can end before the time limit: gymnax's step_env can report
        `terminated` (Pendulum-v1's is the constant False)."""
        return self._step_facts[1]

    def step(self, state: State, action: jax.Array) -> State:
        """gymnax's step_env (never a reset), with the key gymnax's step would use; where
        step_env does not read it (`step_uses_key`), the key is carried as it is (the same
        transitions, and no split per step)."""
        env_state, key = state.pipeline_state
        k_step, k_next = jax.random.split(key) if self.step_uses_key else (key, key)
        action = jnp.reshape(jnp.asarray(action, jnp.float32), self.action_shape)
        obs, env_state, reward, terminated, _ = self.env.step_env(k_step, env_state, action,
                                                                  self.params)
        return state.replace(pipeline_state=_strong((env_state, k_next)),
                             obs=jnp.asarray(obs, jnp.float32),
                             reward=jnp.asarray(reward, jnp.float32).reshape(()),
                             done=jnp.asarray(terminated, jnp.float32).reshape(()))


# ----------------------------------------------------------------------------------------------
# brax
# ----------------------------------------------------------------------------------------------
def brax_ids() -> list:
    """The environment ids brax registers (ours, "jaxmvd/...", left out)."""
    from brax import envs as brax_envs
    return sorted(k for k in brax_envs._envs if not k.startswith("jaxmvd/"))


class BraxEnv(_Adapter):
    """brax's environment `ident`, built by brax.envs.get_environment(ident, backend=backend,
    **kwargs) and stepped as it is (no training wrappers). Actions are in [-1, 1] (brax scales
    them to the actuators' range)."""

    def __init__(self, ident: str, max_episode_steps: int = BRAX_EPISODE_LENGTH,
                 backend: str = BRAX_BACKEND, **kwargs):
        name = f"brax:{ident}"
        with contextlib.redirect_stdout(io.StringIO()):
            from brax import envs as brax_envs
        if ident not in brax_ids():
            raise ValueError(f"unknown brax env {ident!r}; brax.envs registers: "
                             f"{', '.join(brax_ids())}")
        if isinstance(max_episode_steps, bool) or not isinstance(
                max_episode_steps, (int, np.integer)) or max_episode_steps < 1:
            raise ValueError(f"{name} max_episode_steps={max_episode_steps!r} must be an "
                             "integer >= 1")
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                env = brax_envs.get_environment(ident, backend=backend, **kwargs)
        except (TypeError, ValueError, KeyError) as err:
            message = " ".join(str(err).split())
            given = ", ".join(f"{k}={v!r}" for k, v in {"backend": backend, **kwargs}.items())
            raise ValueError(f"{name} with {given}: {message}") from None
        self.id, self.env, self.max_episode_steps = name, env, int(max_episode_steps)
        self._options = (("backend", backend), ("max_episode_steps", self.max_episode_steps)) \
            + tuple(sorted((k, repr(v)) for k, v in kwargs.items()))
        self._action_size = int(env.action_size)
        self._observation_size = int(jax.eval_shape(env.reset, jax.random.PRNGKey(0)).obs.size)
        self.action_low = np.full(self._action_size, -1.0, np.float32)
        self.action_high = np.full(self._action_size, 1.0, np.float32)

    @staticmethod
    def _legacy(rng):
        if jnp.issubdtype(rng.dtype, jax.dtypes.prng_key):
            return jax.random.key_data(rng)
        return rng

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(self._legacy(rng))
        return state.replace(reward=jnp.asarray(state.reward, jnp.float32),
                             done=jnp.asarray(state.done, jnp.float32))

    def step(self, state: State, action: jax.Array) -> State:
        action = jnp.reshape(jnp.asarray(action, jnp.float32), (self._action_size,))
        nxt = self.env.step(state, action)
        return nxt.replace(reward=jnp.asarray(nxt.reward, jnp.float32).reshape(()),
                           done=jnp.asarray(nxt.done, jnp.float32).reshape(()))
