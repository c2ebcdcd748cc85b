"""The run configuration: an immutable dataclass registered as a pytree.

Loop sizes and switches are static fields; scalar hyperparameters (learning rates, gamma, sigma,
RBF width) are pytree leaves, so a sweep over them is one more `vmap` (`jaxmvd.sweep`), and a
`train` call that changes only them reuses the compiled program.
"""
from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Optional

import jax

import envs
from jaxmvd import algorithms, optim, parametrisations
from jaxmvd import estimators as est
from jaxmvd.checks import check_int, check_real, same_value
from jaxmvd.estimators import ESTIMATORS, check_kind
from jaxmvd.parametrisations import ACTIVATIONS
from jaxmvd.spec import MAX_WEIGHT_BYTES

STATIC = {"static": True}
SIGMA_SCHEDULES = ("std", "variance", "learn")
# Where the MVD (and pathwise) branch actions are stepped from, and where the variance probe
# looks (see Config's docstring; "current" and "frozen" are the paper's text).
BRANCH_STATES = ("current", "next")
PROBES = ("frozen", "mixed")
Q_SOURCES = ("critic", "rollout", "oracle")
# Parametrisations of the policy's mean and the critic, and optimisers: their registries'
# names (`jaxmvd.parametrisations.names()`, `jaxmvd.optim.names()`); ACTIVATIONS is the mlp's,
# MAX_WEIGHT_BYTES `jaxmvd.spec`'s. The algorithms: `jaxmvd.algorithms.names()`.
PARAMETRISATIONS = parametrisations.names()
OPTIMIZERS = optim.names()


@dataclasses.dataclass(frozen=True)
class Config:
    """Hyperparameters of one experiment cell; defaults follow the paper's Table 1 and Algorithms.

    Loop sizes and switches are static fields (a new value compiles a new program); the scalar
    hyperparameters are pytree leaves. Each field's help text is its `metadata["help"]`, listed
    under "Fields" below and shown by the command line's `--help`. What spans several fields:

    - A learned sigma (sigma_schedule "learn") is a state-independent parameter of each run,
      stored as log sigma, from sigma_init and kept >= sigma_final; every step ascends
      log sigma <- log sigma + sigma_lr * sigma * [the run's estimate of dQ/dsigma] (clipped by
      max_grad_norm), from the same Q-hat as the mean's update (for MVD, two more branch
      actions mu + sigma M and mu + sigma N in the same env step). A step's three updates
      (critic, mean, sigma) are all computed from the values before the step, except that with
      critic_first the branches' V(s') use the critic already updated by this step's TD error;
      the new sigma acts from the next step on. The mean's constant c (mvd_constant) never
      applies to sigma's MVD step, which keeps its own 1/sigma, so it is unbiased either way.
    - Anything but rbf with sgd for both policy and critic, or an env with more than one action,
      trains on the general path (`jaxmvd.algorithms.general_ac`); rbf + sgd with one action on
      the factorised fast path, the same updates. Optimisers come without their learning rate:
      actor_lr and critic_lr scale them and stay leaves, so a sweep over them compiles once;
      max_grad_norm clips each step first (optax.clip_by_global_norm, in closed form for the
      rank-one updates); a learned log sigma steps with the actor's optimiser at sigma_lr.
    - The fields marked "a2c:" are algorithm "a2c"'s only (an "ac" config must leave them at
      their defaults), as must a parametrisation's own fields where neither net uses it
      (rbf_per_dim, rbf_width: "rbf"; hidden, activation: "mlp") and sigma_lr where sigma is not
      learned: `validate` refuses a field that would do nothing, in one line. The other
      toggles of variance reduction are the estimator (a baseline: "sf" against
      "sf-nobaseline"; MVD's coupling: "mvd" against "mvd-uncoupled") and sigma's schedule.
    """

    env: str = field(default="pendulum", metadata={"static": True, "help": (
        "the environment: an `envs.make` name (`envs.NAMES`, or 'gymnax:ID' / 'brax:ID'); "
        "Config.paper reads 'pendulum' and 'Pendulum-v1' as the paper's Pendulum-v0")})
    estimator: str = field(default="mvd", metadata={"static": True, "help": (
        f"the actor-gradient estimator ({', '.join(ESTIMATORS)}); the command line takes a "
        "comma list of them to compare")})
    num_seeds: int = field(default=10, metadata={"static": True, "help": (
        "independent seeds (the units of the 95% CI); run (seed i, repeat j) uses the key "
        "fold_in(fold_in(key, i), j)")})
    num_repeats: int = field(default=3, metadata={"static": True, "help": (
        "repeats of each seed")})
    epochs: int = field(default=500, metadata={"static": True, "help": (
        "training episodes per run (algorithm 'a2c': epochs of ceil(L / rollout_length) "
        "updates, L the episode length)")})
    episode_length: Optional[int] = field(default=None, metadata={"static": True, "help": (
        "steps per episode; none = the env's registered time limit")})
    gamma: float = field(default=0.99, metadata={"help": "discount factor"})
    actor_lr: float = field(default=1e-4, metadata={"help": "actor SGD step size"})
    critic_lr: float = field(default=5e-3, metadata={"help": "critic SGD step size"})
    max_grad_norm: Optional[float] = field(default=None, metadata={"static": True, "help": (
        "clip each actor and critic update to this global norm; none = no clipping")})
    sigma_init: float = field(default=0.5, metadata={"help": "policy std at the first epoch"})
    sigma_final: float = field(default=0.1, metadata={"help": (
        "policy std at the last epoch; with sigma schedule 'learn', its floor")})
    sigma_schedule: str = field(default="std", metadata={"static": True, "help": (
        "anneal sigma ('std') or sigma^2 ('variance') linearly per epoch, or learn it "
        "('learn': the estimator's gradient for the std, a step of sigma_lr on log sigma)")})
    rbf_per_dim: int = field(default=15, metadata={"static": True, "help": (
        "RBF centres per observation dimension")})
    rbf_width: float = field(default=0.1, metadata={"help": "RBF kernel width sigma_r"})
    mvd_constant: bool = field(default=True, metadata={"static": True, "help": (
        "scale the MVD update by c = 1/(sqrt(2 pi) sigma), as the paper writes (False: left "
        "out as in the authors' code, an actor step larger by 1/c)")})
    bootstrap_on_truncation: bool = field(default=True, metadata={"static": True, "help": (
        "bootstrap V(s') when the time limit ends an episode (False: V(s') = 0, the authors' "
        "code); a true termination always takes V(s') = 0")})
    critic_first: bool = field(default=False, metadata={"static": True, "help": (
        "MVD and pathwise branch values Q(s, a+-) use the critic already updated by this "
        "step's TD error (the authors' code), not the one before it (Algorithm 2); SF's TD "
        "error uses the critic before the update either way")})
    grad_variance_samples: int = field(default=10, metadata={"static": True, "help": (
        "gradient estimates per epoch for the variance probe (Figures 2 and 4; variance with "
        "ddof=1, where the authors' code uses np.var, ddof=0)")})
    sigma_lr: float = field(default=1e-4, metadata={"help": (
        "SGD step size of log sigma (sigma schedule 'learn' only; the default is what the "
        "study's pilot chose in most cells, docs/study/STUDY.md)")})
    switch_estimator: Optional[str] = field(default=None, metadata={"static": True, "help": (
        "estimator used from switch_epoch on, the weights and a learned sigma carried over "
        f"(none = no switch; one of {', '.join(ESTIMATORS)}): the paper's Section 7 'start "
        "with a cheap SF, then switch to MVD'")})
    switch_epoch: Optional[int] = field(default=None, metadata={"static": True, "help": (
        "first epoch of switch_estimator, in 1..epochs-1 (none = no switch)")})
    mvd_branch_state: str = field(default="current", metadata={"static": True, "help": (
        "where the MVD/pathwise branches a+- are stepped from: 'current' = s_t (Algorithm 2) "
        "or 'next' = s_{t+1}, the state the executed action reached (the authors' code), "
        "still with mu(s_t) and phi(s_t); not for SF, which has no branches")})
    probe: str = field(default="frozen", metadata={"static": True, "help": (
        "variance probe: 'frozen' = every estimate at the epoch's first state (the paper) or "
        "'mixed' = mu and V(s) from it but the env stepped from the previous episode's last "
        "state (the authors' code); the probe updates nothing")})
    policy: str = field(default="rbf", metadata={"static": True, "help": (
        "parametrisation of the policy's mean: 'rbf' (the paper's, linear in the RBF grid), "
        "'linear' (raw observation plus bias) or 'mlp' (hidden, activation)")})
    critic: str = field(default="rbf", metadata={"static": True, "help": (
        "parametrisation of the critic V(s): 'rbf', 'linear' or 'mlp'")})
    hidden: tuple = field(default=(64, 64), metadata={"static": True, "help": (
        "the MLP's hidden layer sizes, e.g. 64,64 (in a sweep: 64x64,32 sweeps two shapes)")})
    activation: str = field(default="tanh", metadata={"static": True, "help": (
        "the MLP's activation")})
    actor_optimizer: str = field(default="sgd", metadata={"static": True, "help": (
        "optax optimiser of the actor (and of a learned log sigma), scaled by actor_lr")})
    critic_optimizer: str = field(default="sgd", metadata={"static": True, "help": (
        "optax optimiser of the critic, scaled by critic_lr")})
    algorithm: str = field(default="ac", metadata={"static": True, "help": (
        "'ac', the paper's one-sample online actor-critic (an epoch is an episode), or 'a2c', "
        "the batched advantage actor-critic (jaxmvd.algorithms.a2c; its preset gives its usual "
        "settings)")})
    num_envs: int = field(default=16, metadata={"static": True, "help": (
        "a2c: envs stepped side by side in each run")})
    rollout_length: int = field(default=8, metadata={"static": True, "help": (
        "a2c: steps of each env per update")})
    gae_lambda: float = field(default=0.95, metadata={"help": (
        "a2c: GAE(lambda) of the critic's targets and SF's advantages (0 = one-step TD target, "
        "1 = the return to the rollout's end)")})
    normalize_advantage: bool = field(default=True, metadata={"help": (
        "a2c: normalise SF's advantages (and MVD's Q+ - Q-, per coordinate) over the batch")})
    q_source: str = field(default="critic", metadata={"static": True, "help": (
        "where the actor's Q-values come from: 'critic' (Q(s, a) = r + gamma V(s') with the "
        "learned critic, the paper's), 'rollout' (simulated returns: SF's discounted return from "
        "the step on, MVD's "
        "+ and - branches continuing under the policy with common random numbers, the critic "
        "only where a branch stops before the episode ends) or 'oracle' (the exact Q^pi of the "
        "current policy, on envs that provide it: the LQRs with the linear policy); anything "
        "but 'critic' trains on the general path")})
    branch_horizon: Optional[int] = field(default=None, metadata={"static": True, "help": (
        "q_source 'rollout': the steps each MVD branch runs under the policy, the first "
        "included, before it bootstraps with the critic (none = to the episode's end, no "
        "bootstrap); only with q_source 'rollout' and an estimator with branches")})
    critic_time: bool = field(default=False, metadata={"static": True, "help": (
        "append the time left (T - t)/T to the critic's input, so that it can represent a "
        "value with a finite horizon (general path)")})
    truth_samples: Optional[int] = field(default=None, metadata={"static": True, "help": (
        "draws per epoch of the gradient truth probe on envs with an exact gradient (none = "
        "100 there; independent of grad_variance_samples)")})

    # The docstring's per-field part is the fields' help: one text for it and for --help.
    __doc__ += "\n    Fields:\n\n" + "".join(
        f"    {name}: {value.metadata['help']}\n" for name, value in list(locals().items())
        if isinstance(value, dataclasses.Field))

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

    @classmethod
    def lqr(cls, env: str = "lqr-4x2", estimator: str = "mvd", q_source: str = "rollout",
            **overrides) -> "Config":
        """The LQR's settings (issue 25's targets): the linear policy (the class of the exact
        gradient and of the optimal gain), a quadratic critic with the time left as an input
        (critic_time; under "rollout" SF's baseline and a finite branch's bootstrap, under
        "oracle" trained but unused), Adam for both (actor 1e-2, critic 1e-2; the actor's from
        a pilot on lqr-4x2 over 3e-3 .. 3e-2 with SF rollout, MVD rollout and MVD oracle), no
        bootstrap at the time limit (the LQR's horizon is the task's: V_T = 0), sigma annealed
        0.5 -> 0.1, 100 truth draws per epoch, 5 seeds x 1 repeat x 200 epochs."""
        base = dict(env=env, estimator=estimator, q_source=q_source, algorithm="ac",
                    policy="linear", critic="quadratic", critic_time=True,
                    actor_optimizer="adam", critic_optimizer="adam", actor_lr=1e-2,
                    critic_lr=1e-2, bootstrap_on_truncation=False, critic_first=False,
                    mvd_constant=True, sigma_schedule="std", sigma_init=0.5, sigma_final=0.1,
                    num_seeds=5, num_repeats=1, epochs=200)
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
        parametrisations.check_fields(self)
        self._validate_sigma_lr()
        self._validate_q_source()
        self._validate_algorithm()

    @property
    def general(self) -> bool:
        """Whether the config needs the general path (parametrisations other than rbf, or an
        optimiser other than sgd, or algorithm a2c); an env with several actions needs it too."""
        return self.algorithm != "ac" or self.q_source != "critic" or self.critic_time or (
            self.policy, self.critic, self.actor_optimizer, self.critic_optimizer) != (
            "rbf", "rbf", "sgd", "sgd")

    def _validate_q_source(self) -> None:
        """q_source, branch_horizon, critic_time, truth_samples (the env-dependent checks, e.g.
        oracle on an env without exact Q, run in `jaxmvd.trainer.check`)."""
        if self.q_source not in Q_SOURCES:
            raise ValueError(f"q_source={self.q_source!r} is unknown; allowed: "
                             f"{', '.join(Q_SOURCES)}")
        if self.branch_horizon is not None:
            check_int("branch_horizon", self.branch_horizon, 1)
            if self.q_source != "rollout":
                raise ValueError(
                    f"branch_horizon={self.branch_horizon} applies to q_source='rollout' only "
                    f"(branches continuing under the policy); with q_source={self.q_source!r} "
                    f"leave it at None, or use q_source='rollout', "
                    f"branch_horizon={self.branch_horizon}")
            if not est.get(self.estimator).has_branches:
                raise ValueError(f"branch_horizon={self.branch_horizon} needs MVD's branches; "
                                 f"estimator={self.estimator!r} has none: leave it at None")
        if not isinstance(self.critic_time, bool):
            raise ValueError(f"critic_time={self.critic_time!r} must be True or False")
        if self.truth_samples is not None:
            check_int("truth_samples", self.truth_samples, 2)

    def _validate_algorithm(self) -> None:
        """cfg.algorithm registered (`jaxmvd.algorithms`), the fields only other algorithms use
        at their defaults, and the algorithm's own checks (`Runner.validate`)."""
        runner = algorithms.get(self.algorithm)
        plain = Config()
        for name, owners in algorithms.fields_of_others(self.algorithm).items():
            value, default = getattr(self, name), getattr(plain, name)
            if not isinstance(value, jax.core.Tracer) and not same_value(value, default):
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

    def _validate_sigma_lr(self) -> None:
        """sigma_lr only where sigma is learned (it does nothing otherwise)."""
        default = Config.__dataclass_fields__["sigma_lr"].default
        if self.sigma_schedule != "learn" and not isinstance(self.sigma_lr, jax.core.Tracer) \
                and not same_value(self.sigma_lr, default):
            raise ValueError(f"sigma_lr={self.sigma_lr!r} applies to sigma_schedule='learn' only "
                             f"(here {self.sigma_schedule!r}); leave it at {default!r}")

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


jax.tree_util.register_dataclass(
    Config,
    data_fields=[f.name for f in dataclasses.fields(Config) if not f.metadata.get("static")],
    meta_fields=[f.name for f in dataclasses.fields(Config) if f.metadata.get("static")],
)

__all__ = ["Config", "ESTIMATORS", "SIGMA_SCHEDULES", "BRANCH_STATES", "PROBES", "Q_SOURCES", "PARAMETRISATIONS",
           "OPTIMIZERS", "ACTIVATIONS", "MAX_WEIGHT_BYTES"]

# The presets: name -> a factory (env, estimator, **overrides) -> Config. The command line's
# --preset and jaxmvd.reproduce's deviations read this one table.
PRESETS = {"paper": Config.paper, "authors": Config.authors_code, "a2c": Config.a2c,
           "lqr": Config.lqr, "none": Config}
