"""The interface between the executor (`jaxmvd.trainer`) and a learning algorithm, and the
registry from algorithm name (`Config.algorithm`) to its runner class.

A runner is the per-run program of one algorithm: the executor vmaps it over the runs (seed x
repeat, one lane each) and scans it over the epochs. It is built once per `train` call as
`cls(cfg, env, spec)` (spec: `jaxmvd.spec.EnvSpec`, the env's bounds and episode length) and
defines, beside the lane plumbing given here once (`chunk`, `grouped_chunk`, `continuation`):

- `FIELDS`: the Config fields it uses beyond the shared ones (e.g. A2C's num_envs); a config of
  another algorithm must leave them at their defaults (`Config.validate` checks it, generically);
- `validate(cfg)` (classmethod): one-line ValueError for a bad value of its own fields, or of a
  shared field it does not support (before anything compiles; default: nothing to check);
- `variant(cfg, env)` (classmethod): the class that runs cfg on env (default: itself; algorithm
  "ac" takes `FastAC` where `jaxmvd.spec.uses_fast_path`, else `GeneralAC`);
- `initial_carry(cfg, log_sigma, run_keys)`: what `epoch` carries, one per lane (a pytree with
  a leading lane axis; log_sigma: (N,) the log of each lane's sigma_init);
- `epoch(cfg, run_key, carry, i) -> (carry, outputs)`: epoch i of one run; outputs maps names
  of `jaxmvd.result.Result` array fields (`OUTPUTS`, and the optional ones it adds) to values,
  plus "finite" (`result.within_bound` of its return and weights: diverged_epoch);
- `final_weights(carry) -> (actor, critic)` the carry's weights, and `weights(cfg, w)` a lane
  stack of them as (N, F) NumPy (Result.actor_weights, critic_weights);
- `feature_count(cfg)`: the actor's features or parameters per run (env_info num_features);
- `env_steps_per_epoch(cfg)`: the env steps of one epoch where the algorithm counts them
  (Result.env_steps; default None: not reported);
- `lanes_per_group(cfg, devices)`: the most lanes of a group its program runs best with on
  those devices (default None: the executor's choice, `jaxmvd.trainer.lane_layout`);
- `memory_per_run(cfg, env)` (classmethod): what one run holds, as `MemoryPart`s (default: the
  weights, `jaxmvd.spec.weight_bytes`); `bytes_per_run` sums them, and `check_memory` refuses a
  config whose runs together hold more than max_weight_bytes, before anything compiles.

`register(name, cls)` adds an algorithm; `jaxmvd.algorithms` registers the built-in ones.
"""
from __future__ import annotations

import abc
from typing import NamedTuple, Optional

import jax

from jaxmvd.spec import EnvSpec, RunMemoryError, bare_env, weight_bytes

# The Result arrays every runner's epoch gives (beside "finite").
OUTPUTS = ("returns", "eval_returns", "grad_variance", "sigma")


class MemoryPart(NamedTuple):
    """A part of what one run holds: `what` (a phrase naming the Config fields that set its
    size, e.g. "the rollout batch of num_envs=16 x rollout_length=8 x 21 floats"), its bytes,
    and `fields`, the fields that lower it."""
    what: str
    bytes: int
    fields: tuple = ()


class Runner(abc.ABC):
    """The per-run program of one algorithm (see the module's docstring)."""

    FIELDS: tuple = ()
    OUTPUTS: tuple = OUTPUTS

    def __init__(self, cfg, env, spec: EnvSpec):
        self.env = env
        self.base = bare_env(env)  # where the env says what it is
        self.spec = spec
        self.low, self.high, self.length = spec

    # --- what an algorithm declares -----------------------------------------------------------
    @classmethod
    def validate(cls, cfg) -> None:
        """One-line ValueError for a value this algorithm cannot run (default: none)."""

    @classmethod
    def variant(cls, cfg, env) -> type:
        """The runner class that runs cfg on env (default: this one)."""
        return cls

    @abc.abstractmethod
    def initial_carry(self, cfg, log_sigma, run_keys):
        """What `epoch` carries, with a leading lane axis."""

    @abc.abstractmethod
    def epoch(self, cfg, run_key, carry, i):
        """Epoch i of one run: (carry, outputs)."""

    @abc.abstractmethod
    def final_weights(self, carry):
        """(actor, critic): the weights of a carry (as `weights` takes them)."""

    @abc.abstractmethod
    def weights(self, cfg, params):
        """(N, F) NumPy: a lane stack of one of `final_weights`' entries, flattened."""

    @abc.abstractmethod
    def feature_count(self, cfg) -> int:
        """The actor's features (or parameters) per run."""

    def env_steps_per_epoch(self, cfg) -> Optional[int]:
        """The env steps of one epoch, the same for every run; None where not counted."""
        return None

    def terminates_early(self) -> bool:
        """Whether the env's episodes can end before the episode length (the env's
        `terminates_early`; an env that does not say is taken to)."""
        return bool(getattr(self.base, "terminates_early", True))

    def lanes_per_group(self, cfg, devices) -> Optional[int]:
        """The most lanes of a group (one `vmap`, the groups one after the other) this program
        runs best with on `devices`; None: the executor's choice."""
        return None

    @classmethod
    def memory_per_run(cls, cfg, env) -> list:
        """[MemoryPart]: what one run of cfg on env holds (default: its float32 weights and
        optimiser states, as `jaxmvd.spec.weight_bytes` counts them)."""
        return [MemoryPart("the weights", weight_bytes(cfg, env) // cfg.num_runs,
                           ("policy", "critic", "rbf_per_dim"))]

    # --- given once -----------------------------------------------------------------------------
    @classmethod
    def bytes_per_run(cls, cfg, env) -> int:
        """The bytes one run of cfg on env holds (the sum of `memory_per_run`)."""
        return sum(part.bytes for part in cls.memory_per_run(cfg, env))

    @classmethod
    def check_memory(cls, cfg, env, max_weight_bytes: int) -> None:
        """`RunMemoryError` (one line, naming the largest part and its fields) where cfg's runs
        together hold more than max_weight_bytes."""
        parts = cls.memory_per_run(cfg, env)
        per_run = sum(part.bytes for part in parts)
        if per_run * cfg.num_runs > max_weight_bytes:
            raise RunMemoryError(cfg, max(parts, key=lambda p: p.bytes), per_run,
                                 max_weight_bytes)

    def continuation(self, cfg, done, t):
        """1 where V(s') bootstraps: 0 at a true termination, and at the time limit unless
        bootstrap_on_truncation."""
        keep = 1.0 - done
        if not cfg.bootstrap_on_truncation:
            keep = keep * (t < self.length - 1)
        return keep

    def chunk(self, cfg, lane_values, run_keys, carry, epoch_ids):
        """Epochs `epoch_ids` for every lane (the leading axis of lane_values' arrays, run_keys
        and every leaf of carry, `initial_carry`'s). A lane is one run; lane_values maps Config
        leaf names to one value per lane (a sweep's points), the other leaves are cfg's."""
        def one(values, run_key, c):
            lane_cfg = cfg.replace(**values) if values else cfg
            return jax.lax.scan(lambda c, i: self.epoch(lane_cfg, run_key, c, i), c, epoch_ids)
        return jax.vmap(one)(lane_values, run_keys, carry)

    def grouped_chunk(self, groups, cfg, lane_values, run_keys, carry, epoch_ids):
        """`chunk` for `groups` groups of lanes one after the other (a `lax.map` over groups of
        a vmapped chunk): each group's weights stay in the CPU's cache for the whole chunk,
        where one vmap over hundreds of lanes would stream every lane's weights from memory at
        every step (measured slower, see benchmarks/results/HISTORY.md). groups == 1 is the
        plain vmap."""
        if groups == 1:
            return self.chunk(cfg, lane_values, run_keys, carry, epoch_ids)
        split = lambda x: x.reshape((groups, -1) + x.shape[1:])  # noqa: E731
        merge = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731
        out = jax.lax.map(lambda xs: self.chunk(cfg, *xs, epoch_ids),
                          jax.tree.map(split, (lane_values, run_keys, carry)))
        return jax.tree.map(merge, out)


# ----------------------------------------------------------------------------------------------
# The registry: algorithm name -> Runner class
# ----------------------------------------------------------------------------------------------
_REGISTRY: dict = {}


def register(name: str, runner_cls: type) -> None:
    """Make `Config(algorithm=name)` run `runner_cls` (a `Runner` subclass); a name registered
    again is replaced."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"algorithm name={name!r} must be a non-empty string")
    if not (isinstance(runner_cls, type) and issubclass(runner_cls, Runner)):
        raise ValueError(f"runner_cls={runner_cls!r} must be a subclass of "
                         "jaxmvd.algorithms.Runner")
    _REGISTRY[name] = runner_cls


def names() -> tuple:
    """The registered algorithms' names, in registration order."""
    return tuple(_REGISTRY)


def get(name: str) -> type:
    """The runner class registered as `name` (one-line ValueError for an unknown name)."""
    if name not in _REGISTRY:
        raise ValueError(f"algorithm={name!r} is unknown; allowed: {', '.join(names())}")
    return _REGISTRY[name]


def fields_of_others(name: str) -> dict:
    """Config field -> the algorithms declaring it, for the fields of algorithms other than
    `name` that `name`'s runner does not declare itself (they must stay at their defaults)."""
    own = set(get(name).FIELDS) if name in _REGISTRY else set()
    out: dict = {}
    for other, cls in _REGISTRY.items():
        for field in cls.FIELDS:
            if other != name and field not in own:
                out.setdefault(field, []).append(other)
    return out


__all__ = ["Runner", "MemoryPart", "OUTPUTS", "register", "names", "get", "fields_of_others"]
