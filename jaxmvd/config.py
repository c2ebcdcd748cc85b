"""The run configuration: an immutable dataclass registered as a pytree.

Loop sizes and switches are static fields; scalar hyperparameters (learning rates, gamma, sigma,
RBF width) are pytree leaves, so a sweep over them is one more `vmap` (`jaxmvd.sweep`), and a
`train` call that changes only them reuses the compiled program.
"""
from __future__ import annotations

import dataclasses

import jax

import envs
from jaxmvd import algorithms, parametrisations
from jaxmvd import estimators as est
from jaxmvd.checks import is_tracer, same_value
from jaxmvd.estimators import check_kind
from jaxmvd.fields import (ACTIVATIONS, ALGORITHMS, BRANCH_STATES, ESTIMATORS, MAX_WEIGHT_BYTES,
                           OPTIMIZERS, PARAMETRISATIONS, PRESET_METHODS, PROBES, Q_SOURCES,
                           SIGMA_SCHEDULES, ConfigFields, check_value)

@dataclasses.dataclass(frozen=True)
class Config(ConfigFields):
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

    # The docstring's per-field part is the fields' help: one text for it and for --help.
    __doc__ += "\n    Fields:\n\n" + "".join(
        f"    {f.name}: {f.metadata['help']}\n" for f in dataclasses.fields(ConfigFields))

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

    def validate(self) -> None:
        """Raise ValueError naming the first bad value; cheap, runs before anything is compiled."""
        envs.check_name(self.env)
        check_kind(self.estimator)
        for name in ("num_seeds", "num_repeats", "epochs", "rbf_per_dim", "grad_variance_samples",
                     "episode_length", "actor_lr", "critic_lr", "sigma_lr", "gamma", "sigma_init",
                     "sigma_final", "rbf_width", "max_grad_norm"):
            check_value(name, getattr(self, name))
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
            check_value(name, getattr(self, name))
        self._validate_switch()
        self._validate_general()
        parametrisations.check_fields(self)
        self._validate_sigma_lr()
        self._validate_q_source()
        self._validate_algorithm()

    def _validate_q_source(self) -> None:
        """q_source, branch_horizon, critic_time, truth_samples (the env-dependent checks, e.g.
        oracle on an env without exact Q, run in `jaxmvd.trainer.check`)."""
        if self.q_source not in Q_SOURCES:
            raise ValueError(f"q_source={self.q_source!r} is unknown; allowed: "
                             f"{', '.join(Q_SOURCES)}")
        if self.branch_horizon is not None:
            check_value("branch_horizon", self.branch_horizon)
            if self.q_source != "rollout":
                raise ValueError(
                    f"branch_horizon={self.branch_horizon} applies to q_source='rollout' only "
                    f"(branches continuing under the policy); with q_source={self.q_source!r} "
                    f"leave it at None, or use q_source='rollout', "
                    f"branch_horizon={self.branch_horizon}")
            if not est.get(self.estimator).has_branches:
                raise ValueError(f"branch_horizon={self.branch_horizon} needs MVD's branches; "
                                 f"estimator={self.estimator!r} has none: leave it at None")
        check_value("critic_time", self.critic_time)
        check_value("truth_samples", self.truth_samples)

    def _validate_algorithm(self) -> None:
        """cfg.algorithm registered (`jaxmvd.algorithms`), the fields only other algorithms use
        at their defaults, and the algorithm's own checks (`Runner.validate`)."""
        runner = algorithms.get(self.algorithm)
        plain = Config()
        for name, owners in algorithms.fields_of_others(self.algorithm).items():
            value, default = getattr(self, name), getattr(plain, name)
            if not is_tracer(value) and not same_value(value, default):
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
        if self.sigma_schedule != "learn" and not is_tracer(self.sigma_lr) \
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

__all__ = ["Config", "ESTIMATORS", "SIGMA_SCHEDULES", "BRANCH_STATES", "PROBES", "Q_SOURCES",
           "PARAMETRISATIONS", "OPTIMIZERS", "ACTIVATIONS", "ALGORITHMS", "MAX_WEIGHT_BYTES",
           "PRESETS"]

# The presets: name -> a factory (env, estimator, **overrides) -> Config. The command line's
# --preset and jaxmvd.reproduce's deviations read this one table (its names:
# `jaxmvd.fields.PRESET_METHODS`).
PRESETS = {name: getattr(Config, method) if method else Config
           for name, method in PRESET_METHODS.items()}
