"""The run configuration: an immutable dataclass registered as a pytree.

Loop sizes and switches are static fields; scalar hyperparameters (learning rates, gamma, sigma,
RBF width) are pytree leaves, so a sweep over them is one more `vmap` (`jaxmvd.sweep`), and a
`train` call that changes only them reuses the compiled program.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Optional

import jax

import envs
from jaxmvd import algorithms, optim, parametrisations
from jaxmvd import estimators as est
from jaxmvd.checks import check_int, check_real
from jaxmvd.estimators import ESTIMATORS, check_kind
from jaxmvd.parametrisations import ACTIVATIONS
from jaxmvd.spec import MAX_WEIGHT_BYTES

STATIC = {"static": True}
SIGMA_SCHEDULES = ("std", "variance", "learn")
# Where the MVD (and pathwise) branch actions are stepped from, and where the variance probe
# looks (see Config's docstring; "current" and "frozen" are the paper's text).
BRANCH_STATES = ("current", "next")
PROBES = ("frozen", "mixed")
# Parametrisations of the policy's mean and the critic, and optimisers: their registries'
# names (`jaxmvd.parametrisations.names()`, `jaxmvd.optim.names()`); ACTIVATIONS is the mlp's,
# MAX_WEIGHT_BYTES `jaxmvd.spec`'s. The algorithms: `jaxmvd.algorithms.names()`.
PARAMETRISATIONS = parametrisations.names()
OPTIMIZERS = optim.names()
ALGORITHMS = algorithms.names()  # re-export for the cli helper, removed at merge


@dataclasses.dataclass(frozen=True)
class Config:
    """Hyperparameters of one experiment cell; defaults follow the paper's Table 1 and Algorithms.

    env: an `envs.make` name (`envs.NAMES`, or "gymnax:ID" / "brax:ID").
    estimator: one of `jaxmvd.estimators.ESTIMATORS`.
    num_seeds x num_repeats independent runs (keys: `fold_in(fold_in(key, seed), repeat)`).
    epochs: training episodes. episode_length: None = the env's registered time limit.
    max_grad_norm: None, or clip each actor and critic update to this global norm (optax's
      clip_by_global_norm, in closed form for the rank-one updates).
    sigma_init, sigma_final: the policy's standard deviation at the first and last epoch;
      sigma_schedule "std" anneals sigma linearly per epoch, "variance" anneals sigma^2 linearly.
      "learn": sigma is a learned, state-independent parameter of each run, stored as log sigma,
      starting at sigma_init and kept >= sigma_final (the floor); every step ascends
      log sigma <- log sigma + sigma_lr * sigma * [the run's estimate of dQ/dsigma] (clipped by
      max_grad_norm like the other updates), from the same Q-hat as the mean's update (for
      MVD, two more branch actions mu + sigma M and mu + sigma N in the same env step). Update
      order: a step's three updates (critic, mean, sigma) are all computed from the values
      before the step (a_t, mu(s_t), sigma, the critic before its TD step), except that with
      critic_first the branches' V(s') use the critic already updated by this step's TD error,
      for sigma's branches as for the mean's; the new sigma acts from the next step on.
    sigma_lr: the step size of log sigma (used only by sigma_schedule "learn"; the default 1e-4
      is what the study's pilot chose in most cells, see docs/study/STUDY.md).
    rbf_per_dim, rbf_width: RBF centres per observation dimension and kernel width sigma_r.
    mvd_constant: multiply the MVD update by c = 1/(sqrt(2 pi) sigma), as the paper writes
      (True), or leave it out as the authors' code does (False: an actor step larger by 1/c).
      c is the mean's constant only: a learned sigma's MVD step always keeps the 1/sigma of its
      own (Maxwell, normal) decomposition, so its gradient is unbiased either way.
    bootstrap_on_truncation: use V(s') when the time limit ends an episode (True), or take it as
      0 as the authors' code does (False). A true termination always takes V(s') = 0.
    critic_first: the MVD and pathwise branch values Q(s, a+-) use the critic already updated by
      this step's TD error (the authors' code) rather than the one before it (Algorithm 2's
      order). SF's TD error uses the critic before the update either way.
    grad_variance_samples: estimates of dJ/dmu drawn at each epoch's first state for the
      variance probe (the paper's Figures 2 and 4); their variance is logged with ddof=1 under
      either probe (the authors' code uses np.var, ddof=0: a factor 0.9 for 10 samples).
    mvd_branch_state: where a+ and a- are stepped from, for mvd, mvd-uncoupled and pathwise.
      "current": from s_t (Algorithm 2). "next": from s_{t+1}, the state the executed action
      reached (the authors' public code: its branch envs copy the env after `env.step`), still
      with mu = mu(s_t) and the update still multiplying phi(s_t); the branches bootstrap
      V(s''+-) unless their own step terminates, as the code's fresh envs never report the time
      limit. An error for SF, which has no branches.
    probe: the state of the variance probe. "frozen": every estimate at the epoch's first state
      s_0 (the paper's description). "mixed": mu and V(s) from s_0, but the env stepped from
      the previous episode's last state (the authors' public code); the first epoch uses its
      own s_0. Training is the same under both: the probe updates nothing.
    policy, critic: the parametrisation of the policy's mean and of the critic
      (`jaxmvd.parametrisations`): "rbf" (the paper's, linear in the RBF grid), "linear"
      (weights on the raw observation plus a bias) or "mlp" (`hidden` layer sizes, a tuple,
      `activation` "tanh" or "relu"). Anything but rbf with sgd for both, or an env with more
      than one action, trains on the general path (`jaxmvd.algorithms.ac_general`); rbf + sgd with one
      action on the factorised fast path, the same updates.
    actor_optimizer, critic_optimizer: "sgd" (the paper's updates), "adam" or "rmsprop"
      (optax's, without their learning rate: actor_lr and critic_lr scale them and stay
      leaves, so a sweep over them compiles once); max_grad_norm clips each step first
      (optax.clip_by_global_norm). A learned sigma's log sigma steps with the actor's
      optimiser at sigma_lr.
    algorithm: "ac", the paper's one-sample online actor-critic (an epoch is one training
      episode), or "a2c", the batched advantage actor-critic of `jaxmvd.algorithms.a2c` (an epoch is
      ceil(L / rollout_length) updates, L the episode length). The following fields are a2c's
      only (an "ac" config must leave them at their defaults):
    num_envs: the envs each run steps side by side (a2c).
    rollout_length: the steps of each env per update (a2c).
    gae_lambda: the critic's targets and SF's advantages are GAE(lambda): 0 the one-step TD
      target, 1 the return to the rollout's end (a2c; a leaf, so a sweep over it compiles once).
    normalize_advantage: SF's advantages (w - mean) / std over the batch, MVD's differences
      Q+ - Q- divided by their batch std per coordinate (a2c; a leaf bool).
    branch_horizon: H, the steps each MVD branch runs under the policy before it bootstraps,
      the first included (a2c; 1: Q(s, a+-) = r+- + gamma V(s'+-)).
      The other toggles of variance reduction are the estimator (a baseline: "sf" against
      "sf-nobaseline"; MVD's coupling: "mvd" against "mvd-uncoupled") and sigma's schedule.
    switch_estimator, switch_epoch: None, or the estimator used from epoch switch_epoch on
      (epochs before it use `estimator`; the weights and a learned sigma carry over): the
      paper's Section 7 "start with a cheap SF, then switch to MVD".
    """

    env: str = field(default="pendulum", metadata=STATIC)
    estimator: str = field(default="mvd", metadata=STATIC)
    num_seeds: int = field(default=10, metadata=STATIC)
    num_repeats: int = field(default=3, metadata=STATIC)
    epochs: int = field(default=500, metadata=STATIC)
    episode_length: Optional[int] = field(default=None, metadata=STATIC)
    gamma: float = 0.99
    actor_lr: float = 1e-4
    critic_lr: float = 5e-3
    max_grad_norm: Optional[float] = field(default=None, metadata=STATIC)
    sigma_init: float = 0.5
    sigma_final: float = 0.1
    sigma_schedule: str = field(default="std", metadata=STATIC)
    rbf_per_dim: int = field(default=15, metadata=STATIC)
    rbf_width: float = 0.1
    mvd_constant: bool = field(default=True, metadata=STATIC)
    bootstrap_on_truncation: bool = field(default=True, metadata=STATIC)
    critic_first: bool = field(default=False, metadata=STATIC)
    grad_variance_samples: int = field(default=10, metadata=STATIC)
    sigma_lr: float = 1e-4
    switch_estimator: Optional[str] = field(default=None, metadata=STATIC)
    switch_epoch: Optional[int] = field(default=None, metadata=STATIC)
    mvd_branch_state: str = field(default="current", metadata=STATIC)
    probe: str = field(default="frozen", metadata=STATIC)
    policy: str = field(default="rbf", metadata=STATIC)
    critic: str = field(default="rbf", metadata=STATIC)
    hidden: tuple = field(default=(64, 64), metadata=STATIC)
    activation: str = field(default="tanh", metadata=STATIC)
    actor_optimizer: str = field(default="sgd", metadata=STATIC)
    critic_optimizer: str = field(default="sgd", metadata=STATIC)
    algorithm: str = field(default="ac", metadata=STATIC)
    num_envs: int = field(default=16, metadata=STATIC)
    rollout_length: int = field(default=8, metadata=STATIC)
    gae_lambda: float = 0.95
    normalize_advantage: bool = True
    branch_horizon: int = field(default=1, metadata=STATIC)

    def __post_init__(self):
        if isinstance(self.hidden, list):  # e.g. read back from a config.json
            object.__setattr__(self, "hidden", tuple(self.hidden))

    @classmethod
    def paper(cls, env: str = "pendulum", estimator: str = "mvd", **overrides) -> "Config":
        """The settings that reproduce the paper's Table 2 (10 seeds x 3 repeats x 500 epochs).

        Where Table 1 is ambiguous or contradicted by the authors' public code, the code wins,
        except where the table itself shows that the code behind it differs from the public
        one (c), and except the public code's two slips (`Config.authors_code` has them):
        - env "pendulum" means gym's Pendulum-v0, the paper's (gym 0.17): "pendulum-v0".
        - sigma_schedule "std": the code anneals the standard deviation 0.5 -> 0.1 (Table 1 says
          sigma^2).
        - max_grad_norm None: Table 1 lists 0.5, but the code clips nothing, and clipping each
          update to norm 0.5 stops both estimators from learning (REFERENCE.md).
        - mvd_constant True: c = 1/(sqrt(2 pi) sigma), as Algorithm 2 writes. The public code
          leaves c out, but Table 2's Pendulum MVD fits code with c: pooled over root keys
          0, 1, 2 (30 seeds; `python -m jaxmvd.reproduce --fidelity`), this preset gives
          -174.4 ± 5.3 with c and -193.8 ± 9.3 without, against the paper's -167 ± 11. On
          MountainCar, whose code is not public, c costs about 1 (87.3 ± 0.4 with, 88.2 ± 0.3
          without), outside the paper's 92 ± 0 either way, so Pendulum decides.
        - bootstrap_on_truncation False: the code takes V(s') = 0 at the time limit.
        - critic_first True: the code updates the critic before the actor.
        - episode_length None: gym's registered limits, 200 (Pendulum) and 999 (MountainCar);
          a return near 90 on MountainCar needs the 999-step limit.
        """
        if env in ("pendulum", "Pendulum-v1"):
            env = "pendulum-v0"
        base = dict(env=env, estimator=estimator, sigma_schedule="std", max_grad_norm=None,
                    mvd_constant=True, bootstrap_on_truncation=False, critic_first=True)
        base.update(overrides)
        return cls(**base)

    @classmethod
    def authors_code(cls, env: str = "pendulum", estimator: str = "mvd",
                     **overrides) -> "Config":
        """The authors' public code as it runs, slips included: `Config.paper` plus

        - mvd_constant False: the code leaves out c = 1/(sqrt(2 pi) sigma) (`Config.paper`
          applies it; override mvd_constant=True for the public code with c).
        - mvd_branch_state "next" (mvd, mvd-uncoupled, pathwise; SF has no branches and keeps
          "current"): the code's branch envs copy the env after `env.step`, so a+ and a- are
          stepped from s_{t+1} while mu and the update's phi are those of s_t. (With c this
          gives Pendulum MVD -166.8 ± 2.5 over 30 seeds, the paper's -167 ± 11; `Config.paper`
          keeps Algorithm 2's s_t, whose -174.4 ± 5.3 is inside the interval too.)
        - probe "mixed": the code's variance probe takes mu and V(s) from a fresh reset state
          but steps the training env, which holds the previous episode's last state.
        The public code is Pendulum-v0 only; for MountainCar this applies the same switches to
        `Config.paper("mountaincar", ...)`, which no published code of the authors' backs.
        """
        base = dict(mvd_constant=False, probe="mixed",
                    mvd_branch_state="next" if est.values_other_actions(estimator) else "current")
        base.update(overrides)
        return cls.paper(env, estimator, **base)

    @classmethod
    def a2c(cls, env: str = "pendulum", estimator: str = "mvd", **overrides) -> "Config":
        """A batched advantage actor-critic (`jaxmvd.algorithms.a2c`) as today's practice runs it: 16 envs
        x 8 steps per update, GAE(0.95) targets, normalised advantages, tanh MLPs (64, 64) for
        policy mean and critic, Adam (actor 3e-4, critic 1e-3), V(s') bootstrapped at the time
        limit, sigma annealed 0.5 -> 0.1, 10 seeds x 1 repeat x 100 epochs. Untuned defaults:
        `jaxmvd.omission` pilots each estimator's actor_lr per task. "pendulum" is gymnasium's
        Pendulum-v1 here (the paper preset maps it to the paper's Pendulum-v0)."""
        base = dict(env=env, estimator=estimator, algorithm="a2c", num_envs=16,
                    rollout_length=8, gae_lambda=0.95, normalize_advantage=True,
                    policy="mlp", critic="mlp", hidden=(64, 64), activation="tanh",
                    actor_optimizer="adam", critic_optimizer="adam", actor_lr=3e-4,
                    critic_lr=1e-3, bootstrap_on_truncation=True, critic_first=False,
                    sigma_schedule="std", sigma_init=0.5, sigma_final=0.1, num_seeds=10,
                    num_repeats=1, epochs=100)
        base.update(overrides)
        return cls(**base)

    def replace(self, **changes) -> "Config":
        return dataclasses.replace(self, **changes)

    @property
    def num_runs(self) -> int:
        return self.num_seeds * self.num_repeats

    @property
    def cell_name(self) -> str:
        """The estimator, or "sf>mvd@250" for a switch from sf to mvd at epoch 250."""
        if self.switch_estimator is None:
            return self.estimator
        return f"{self.estimator}>{self.switch_estimator}@{self.switch_epoch}"

    def phases(self) -> list:
        """[(first epoch, number of epochs, Config of the phase)]: one phase, or two for a switch;
        a phase's Config has no switch and the phase's estimator."""
        if self.switch_estimator is None:
            return [(0, self.epochs, self)]
        first = self.replace(switch_estimator=None, switch_epoch=None)
        return [(0, self.switch_epoch, first),
                (self.switch_epoch, self.epochs - self.switch_epoch,
                 first.replace(estimator=self.switch_estimator))]

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def validate(self) -> None:
        """Raise ValueError naming the first bad value; cheap, runs before anything is compiled."""
        envs.check_name(self.env)
        check_kind(self.estimator)
        for name in ("num_seeds", "num_repeats", "epochs", "rbf_per_dim"):
            check_int(name, getattr(self, name), 1)
        check_int("grad_variance_samples", self.grad_variance_samples, 2)
        if self.episode_length is not None:
            check_int("episode_length", self.episode_length, 1)
        for name in ("actor_lr", "critic_lr", "sigma_lr"):
            check_real(name, getattr(self, name), lo=0.0, lo_open=False)
        check_real("gamma", self.gamma, lo=0.0, hi=1.0, lo_open=False)
        for name in ("sigma_init", "sigma_final", "rbf_width"):
            check_real(name, getattr(self, name), lo=0.0)
        if self.max_grad_norm is not None:
            check_real("max_grad_norm", self.max_grad_norm, lo=0.0)
        if self.mvd_branch_state not in BRANCH_STATES:
            raise ValueError(f"mvd_branch_state={self.mvd_branch_state!r}; allowed: "
                             f"{', '.join(BRANCH_STATES)}")
        if self.mvd_branch_state != "current" and not est.values_other_actions(self.estimator):
            raise ValueError(f"mvd_branch_state={self.mvd_branch_state!r} needs branch actions; "
                             f"estimator={self.estimator!r} has none: use 'current'")
        if self.probe not in PROBES:
            raise ValueError(f"probe={self.probe!r}; allowed: {', '.join(PROBES)}")
        if self.sigma_schedule not in SIGMA_SCHEDULES:
            raise ValueError(f"sigma_schedule={self.sigma_schedule!r}; allowed: "
                             f"{', '.join(SIGMA_SCHEDULES)}")
        for name in ("mvd_constant", "bootstrap_on_truncation", "critic_first"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}={getattr(self, name)!r} must be True or False")
        self._validate_switch()
        self._validate_general()
        self._validate_algorithm()

    @property
    def general(self) -> bool:
        """Whether the config needs the general path (parametrisations other than rbf, or an
        optimiser other than sgd, or algorithm a2c); an env with several actions needs it too."""
        return self.algorithm != "ac" or (
            self.policy, self.critic, self.actor_optimizer, self.critic_optimizer) != (
            "rbf", "rbf", "sgd", "sgd")

    def _validate_algorithm(self) -> None:
        """cfg.algorithm registered (`jaxmvd.algorithms`), the fields only other algorithms use
        at their defaults, and the algorithm's own checks (`Runner.validate`)."""
        runner = algorithms.get(self.algorithm)
        plain = Config()
        for name, owners in algorithms.fields_of_others(self.algorithm).items():
            value, default = getattr(self, name), getattr(plain, name)
            if not isinstance(value, jax.core.Tracer) and not _same_value(value, default):
                allowed = " or ".join(f"algorithm={o!r}" for o in owners)
                raise ValueError(f"{name}={value!r} applies to {allowed} only; with "
                                 f"algorithm={self.algorithm!r} leave it at {default!r}")
        runner.validate(self)

    def _validate_general(self) -> None:
        for name in ("policy", "critic"):
            if getattr(self, name) not in PARAMETRISATIONS:
                raise ValueError(f"{name}={getattr(self, name)!r} is unknown; allowed: "
                                 f"{', '.join(PARAMETRISATIONS)}")
        for name in ("actor_optimizer", "critic_optimizer"):
            if getattr(self, name) not in OPTIMIZERS:
                raise ValueError(f"{name}={getattr(self, name)!r} is unknown; allowed: "
                                 f"{', '.join(OPTIMIZERS)}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation={self.activation!r} is unknown; allowed: "
                             f"{', '.join(ACTIVATIONS)}")
        hidden = self.hidden
        if (not isinstance(hidden, tuple) or not hidden
                or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in hidden)):
            raise ValueError(f"hidden={hidden!r} must be a non-empty tuple of layer sizes >= 1, "
                             "e.g. (64, 64)")

    def _validate_switch(self) -> None:
        kind, epoch = self.switch_estimator, self.switch_epoch
        if kind is None and epoch is None:
            return
        if kind is None:
            raise ValueError(f"switch_epoch={epoch!r} needs a switch_estimator (one of "
                             f"{', '.join(ESTIMATORS)}), or set switch_epoch=None")
        if kind not in ESTIMATORS:
            raise ValueError(f"switch_estimator={kind!r} is unknown; allowed: "
                             f"{', '.join(ESTIMATORS)} or None")
        if kind == self.estimator:
            raise ValueError(f"switch_estimator={kind!r} is the estimator itself; name another "
                             "one, or None for no switch")
        if epoch is None:
            raise ValueError(f"switch_estimator={kind!r} needs a switch_epoch in "
                             f"1..{self.epochs - 1} (epochs={self.epochs})")
        if isinstance(epoch, bool) or not isinstance(epoch, int) or not 1 <= epoch < self.epochs:
            raise ValueError(f"switch_epoch={epoch!r} must be an integer in 1..{self.epochs - 1} "
                             f"(epochs={self.epochs})")


def _same_value(value, default) -> bool:
    """value equals default (numbers to 1e-6 relative; anything else by ==)."""
    try:
        return math.isclose(float(value), float(default), rel_tol=1e-6)
    except (TypeError, ValueError):
        return value == default


jax.tree_util.register_dataclass(
    Config,
    data_fields=[f.name for f in dataclasses.fields(Config) if not f.metadata.get("static")],
    meta_fields=[f.name for f in dataclasses.fields(Config) if f.metadata.get("static")],
)

__all__ = ["Config", "ESTIMATORS", "SIGMA_SCHEDULES", "BRANCH_STATES", "PROBES", "PARAMETRISATIONS",
           "OPTIMIZERS", "ACTIVATIONS", "MAX_WEIGHT_BYTES"]
