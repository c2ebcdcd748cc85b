"""Config's fields without JAX: their names, defaults, help and presets (`ConfigFields`), the
allowed values of its str fields and the built-in names of the registries, and the checks of
one plain value (`check_value`). `jaxmvd.config.Config` is `ConfigFields` registered as a pytree,
with the checks that need the registries and the env; the command line parses and checks its
flags with this module alone, before JAX is imported.

Nothing here imports JAX (or NumPy): a module of jaxmvd/ that does may import this one.
"""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import field
from typing import Optional

from jaxmvd.checks import check_int, check_real

SIGMA_SCHEDULES = ("std", "variance", "learn")
# Where the MVD (and pathwise) branch actions are stepped from, and where the variance probe
# looks (see Config's docstring; "current" and "frozen" are the paper's text).
BRANCH_STATES = ("current", "next")
PROBES = ("frozen", "mixed")
Q_SOURCES = ("critic", "rollout", "oracle")
# The built-in names of the registries: jaxmvd.estimators, jaxmvd.algorithms,
# jaxmvd.parametrisations (whose "mlp" has ACTIVATIONS) and jaxmvd.optim register exactly
# these at import (`check_built_in`); `registered` reads a registry that is loaded.
ESTIMATORS = ("sf", "sf-nobaseline", "mvd", "mvd-uncoupled", "pathwise")
ALGORITHMS = ("ac", "a2c")
PARAMETRISATIONS = ("rbf", "linear", "mlp", "quadratic")
OPTIMIZERS = ("sgd", "adam", "rmsprop")
ACTIVATIONS = ("tanh", "relu")
# The most the runs of one computation may hold by default (the command line's --max-memory).
MAX_WEIGHT_BYTES = 8 * 2**30
# The presets: --preset NAME -> the ConfigFields classmethod it calls (None: the class itself).
PRESET_METHODS = {"paper": "paper", "authors": "authors_code", "a2c": "a2c", "lqr": "lqr",
                  "none": None}

# registry -> (its module, the attribute there that lists its names, the built-in names)
_REGISTRIES = {"estimator": ("jaxmvd.estimators", "names", ESTIMATORS),
               "algorithm": ("jaxmvd.algorithms", "names", ALGORITHMS),
               "parametrisation": ("jaxmvd.parametrisations", "names", PARAMETRISATIONS),
               "optimizer": ("jaxmvd.optim", "names", OPTIMIZERS),
               "activation": ("jaxmvd.parametrisations.mlp", "ACTIVATIONS", ACTIVATIONS),
               "preset": ("jaxmvd.config", "PRESETS", tuple(PRESET_METHODS))}


def registered(registry: str) -> tuple:
    """The names in `registry` ("estimator", "algorithm", "parametrisation", "optimizer",
    "activation", "preset"): the registry's own where its module is loaded (with what was
    registered at run time), else its built-in names, without importing it."""
    module, attr, built_in = _REGISTRIES[registry]
    names = getattr(sys.modules.get(module), attr, None)
    if names is None:
        return built_in
    return tuple(names() if callable(names) else names)


def check_estimator(kind) -> None:
    """A one-line ValueError unless `kind` is a registered estimator (`registered`)."""
    allowed = registered("estimator")
    if kind not in allowed:
        raise ValueError(f"unknown estimator {kind!r}; allowed: {', '.join(allowed)}")


def check_built_in(registry: str, names) -> None:
    """What a registry module runs once it has registered its built-ins: they must be this
    module's names for it, in order (the command line offers those before the module loads)."""
    built_in = _REGISTRIES[registry][2]
    if tuple(names) != built_in:
        raise ImportError(f"the built-in {registry} names {tuple(names)} differ from "
                          f"jaxmvd.fields' {built_in}: change both")


# name -> the lowest integer allowed; None allowed for the optional ones
_INTS = {"num_seeds": 1, "num_repeats": 1, "epochs": 1, "rbf_per_dim": 1, "episode_length": 1,
         "branch_horizon": 1, "truth_samples": 2}
_OPTIONAL = ("episode_length", "branch_horizon", "truth_samples", "max_grad_norm")
# name -> (lo, hi, lo_open) of check_real
_REALS = {"actor_lr": (0.0, None, False), "critic_lr": (0.0, None, False),
          "sigma_lr": (0.0, None, False), "gamma": (0.0, 1.0, False),
          "sigma_init": (0.0, None, True), "sigma_final": (0.0, None, True),
          "rbf_width": (0.0, None, True), "max_grad_norm": (0.0, None, True)}
_BOOLS = ("mvd_constant", "bootstrap_on_truncation", "critic_first", "critic_time")
CHECKED = ("grad_variance_samples", *_INTS, *_REALS, *_BOOLS)


def check_value(name: str, value) -> None:
    """One-line ValueError where `value` is not allowed for Config field `name` whatever the
    other fields are (integer and real ranges, booleans); nothing for a field not in CHECKED."""
    if value is None and name in _OPTIONAL:
        return
    if name == "grad_variance_samples":
        if isinstance(value, bool) or not isinstance(value, int) or value == 1 or value < 0:
            raise ValueError(f"grad_variance_samples={value!r} must be 0 (no variance probe) or "
                             "an integer >= 2 (its variance has ddof=1)")
    elif name in _INTS:
        check_int(name, value, _INTS[name])
    elif name in _REALS:
        lo, hi, lo_open = _REALS[name]
        check_real(name, value, lo=lo, hi=hi, lo_open=lo_open)
    elif name in _BOOLS and not isinstance(value, bool):
        raise ValueError(f"{name}={value!r} must be True or False")


@dataclasses.dataclass(frozen=True)
class ConfigFields:
    """Config's fields and presets as a plain dataclass (`jaxmvd.config.Config` is the class to
    use: a pytree, with `validate`)."""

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
        "ddof=1, where the authors' code uses np.var, ddof=0); 0 turns the probe off (its "
        "arrays are then None: for throughput runs)")})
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
        "give the critic the time left tau = (T - t)/T, so that it can represent a value with "
        "a finite horizon (general path): appended to a linear or MLP critic's input; the "
        "quadratic critic's features times tau^k, k = 0..3")})
    truth_samples: Optional[int] = field(default=None, metadata={"static": True, "help": (
        "draws per epoch of the gradient truth probe on envs with an exact gradient (none = "
        "100 there; independent of grad_variance_samples)")})


    def __post_init__(self):
        if isinstance(self.hidden, list):  # e.g. read back from a config.json
            object.__setattr__(self, "hidden", tuple(self.hidden))

    @classmethod
    def paper(cls, env: str = "pendulum", estimator: str = "mvd", **overrides) -> "ConfigFields":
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
    def a2c(cls, env: str = "pendulum", estimator: str = "mvd", **overrides) -> "ConfigFields":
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
            **overrides) -> "ConfigFields":
        """The LQR's settings (issue 25's targets): the linear policy (the class of the exact
        gradient and of the optimal gain), a quadratic critic with the time left (critic_time:
        its features times tau^k; under "rollout" SF's baseline and a finite branch's bootstrap,
        under "oracle" trained but unused), Adam for both (actor 1e-2, critic 1e-2; the actor's
        from a pilot on lqr-4x2 over 3e-3 .. 3e-2 with SF rollout, MVD rollout and MVD oracle),
        no bootstrap at the time limit (the LQR's horizon is the task's: V_T = 0), sigma
        annealed 0.5 -> 0.1, 100 truth draws per epoch, 5 seeds x 1 repeat x 200 epochs.

        With algorithm="a2c" among the overrides, an epoch is one update from num_envs = 16
        whole episodes side by side (rollout_length = the env's horizon T, so SF's "rollout"
        return is the reward-to-go to the episode's end), the critic's targets the returns
        (gae_lambda 1), advantages not normalised, and the quadratic critic without the time
        left (critic_time is not built for "a2c"); the rest as above. 16 is `Config.a2c`'s
        num_envs. Any of these can be overridden too."""
        base = dict(env=env, estimator=estimator, q_source=q_source, algorithm="ac",
                    policy="linear", critic="quadratic", critic_time=True,
                    actor_optimizer="adam", critic_optimizer="adam", actor_lr=1e-2,
                    critic_lr=1e-2, bootstrap_on_truncation=False, critic_first=False,
                    mvd_constant=True, sigma_schedule="std", sigma_init=0.5, sigma_final=0.1,
                    num_seeds=5, num_repeats=1, epochs=200)
        if overrides.get("algorithm") == "a2c":
            import envs   # the horizon T (imports JAX: Config.lqr runs after the flags' checks)
            base.update(num_envs=16, rollout_length=int(envs.make(env).max_episode_steps),
                        gae_lambda=1.0, normalize_advantage=False, critic_time=False)
        base.update(overrides)
        return cls(**base)

    def replace(self, **changes) -> "ConfigFields":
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

    @property
    def general(self) -> bool:
        """Whether the config needs the general path (parametrisations other than rbf, or an
        optimiser other than sgd, or algorithm a2c); an env with several actions needs it too."""
        return self.algorithm != "ac" or self.q_source != "critic" or self.critic_time or (
            self.policy, self.critic, self.actor_optimizer, self.critic_optimizer) != (
            "rbf", "rbf", "sgd", "sgd")


__all__ = ["ConfigFields", "check_value", "registered", "check_built_in", "check_estimator",
           "ESTIMATORS", "ALGORITHMS", "PARAMETRISATIONS", "OPTIMIZERS", "ACTIVATIONS",
           "SIGMA_SCHEDULES", "BRANCH_STATES", "PROBES", "Q_SOURCES", "MAX_WEIGHT_BYTES",
           "PRESET_METHODS", "CHECKED"]
