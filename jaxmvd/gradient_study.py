"""An estimator's policy gradient against the truth at a given linear policy:
`gradient_draws(cfg, K, b, sigma, n)` returns n draws of the gradient estimate of cfg's
estimator and value source (`Config.q_source`) at the policy a ~ N(K x + b, diag(sigma^2)),
the exact gradient (`env.exact_gradient`), the env steps each draw costs, and their diagnostics
(`GradientDraws.diagnostics`: bias with its noise floor, tr Cov, the cosine of the mean of
1, 10, 100, 1000 draws, the env steps per draw).

The draws are those of the per-epoch truth probe and of training (`GeneralAC.truth_draws`:
whole episodes of the runner's own `episode(frozen=True)`, each from its own s_0): under
q_source "rollout" and "oracle" a draw is sum_t gamma^t [step t's ascent direction], under
"critic" their plain sum, as training applies them (`jaxmvd.algorithms.general_ac`). The
critic, where a draw reads it, is first fitted to the fixed policy: `fit_epochs` (default
FIT_EPOCHS, the epochs of `Config.lqr`'s training) training episodes of the runner's own
`episode` with the actor's step size 0 (theta, sigma and the actor's optimiser state are put
back unchanged afterwards), so that the critic has had as many TD(0) updates as in a whole
training run, at this policy. A draw reads the critic under q_source "critic" (Q-hat = r +
gamma V(s')), and under "rollout" where a branch stops before the episode's end (a
branch_horizon: the bootstrap gamma^H V) or the estimator has a baseline (SF's V(s_t)); never
under "oracle". Elsewhere no fit is run (fit_epochs is then 0 in the result).

Env steps per draw (`env_steps_per_draw`; the LQRs run every episode to their horizon T): the
episode's T steps plus, per step, what its values need: under "critic" one step per branch
action (and one differentiated step for pathwise's dQ/da); under "rollout" each of the mean's
branches runs min(H, T - t) steps at step t (H = branch_horizon, None: to the episode's end);
under "oracle" nothing more (the exact Q comes from the model, not from simulation). The critic's
fit costs `fit_env_steps` more, once per policy (amortised over training, so not in a draw's
count).
"""
from __future__ import annotations

import dataclasses
from typing import Optional

import jax
import jax.flatten_util  # noqa: F401  (jax.flatten_util.ravel_pytree)
import jax.numpy as jnp
import numpy as np

import envs
from jaxmvd import algorithms, diagnostics
from jaxmvd import estimators as est
from jaxmvd.algorithms import shared
from jaxmvd.algorithms.general_ac import GeneralAC
from jaxmvd.config import Config
from jaxmvd.schedule import learns_sigma
from jaxmvd.trainer import check

# Training episodes of critic-only learning before the draws, where a draw reads the critic.
FIT_EPOCHS = 200
# The numbers of draws whose mean's cosine with g* the diagnostics report.
CHECK_NS = (1, 10, 100, 1000)
# XLA's CPU options for the draws' programs: LLVM's optimisation off compiles them in about half
# the time, and the draws are cheap to run (they agree with the default's to float32 rounding).
FAST_COMPILE = {"xla_backend_optimization_level": 0}
# Compiled programs of this process: (cfg's static structure, env, n, fit) -> function.
_PROGRAMS: dict = {}


def reads_critic(cfg: Config) -> bool:
    """Whether cfg's draws read the learned critic (the module's docstring)."""
    if cfg.q_source == "critic":
        return True
    if cfg.q_source == "rollout":
        e = est.get(cfg.estimator)
        return e.uses_baseline or (cfg.branch_horizon is not None and e.has_branches)
    return False


def _branch_counts(cfg: Config, action_dim: int) -> tuple:
    """(all branch actions per step, the mean's) of cfg's estimator."""
    e = est.get(cfg.estimator)
    shape = (action_dim,)
    key = jax.random.key(0)
    noise = e.mean.noise(key, shape) if e.mean.noise else None
    std_noise = e.std.noise(key, shape) if (learns_sigma(cfg) and e.std.noise) else None
    _, actions, n_mean = e.step_actions(jnp.zeros(shape), jnp.ones(shape), jnp.zeros(shape),
                                        noise, std_noise)
    return int(actions.shape[0]) - 1, int(n_mean)


def env_steps_per_draw(cfg: Config, env) -> int:
    """The env steps one whole-episode draw of cfg on env needs (the module's docstring)."""
    length = algorithms.make_runner(cfg, env).length
    every, mean = _branch_counts(cfg, int(env.action_size))
    if cfg.q_source == "oracle":
        return length
    if cfg.q_source == "critic":
        return length * (1 + every + int(est.get(cfg.estimator).pathwise))
    horizon = cfg.branch_horizon or length
    return length + mean * sum(min(horizon, length - t) for t in range(length))


def _matrix(name, value, shape):
    try:
        arr = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r} must be an array of numbers") from None
    if arr.shape != shape:
        raise ValueError(f"{name} has shape {arr.shape}; it must be {shape} for this env")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}={value!r} must be finite")
    return arr


def _key(key):
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        return jax.random.key(int(key))
    if isinstance(key, jax.Array) and jnp.issubdtype(key.dtype, jax.dtypes.prng_key) \
            and key.shape == ():
        return key
    raise ValueError(f"key={key!r} must be an int seed or a jax.random.key(seed)")


def check_inputs(cfg: Config, K, b, sigma, n, fit_epochs):
    """The env and (K, b, sigma) as float64 arrays after every check `gradient_draws` makes
    (one-line ValueError naming the bad value), before anything compiles."""
    env = check(cfg)
    if cfg.algorithm != "ac":
        raise ValueError(f"algorithm={cfg.algorithm!r}: the gradient study draws the frozen "
                         "episodes of algorithm 'ac'; use Config.lqr or algorithm='ac'")
    runner = algorithms.make_runner(cfg, env)
    if not (isinstance(runner, GeneralAC) and runner.truth):
        raise ValueError(f"env={cfg.env!r}, policy={cfg.policy!r}: the gradient study needs "
                         "policy='linear' on an env with exact_gradient (lqr-1d, lqr-4x2) and "
                         "episode_length = its horizon; try Config.lqr")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n={n!r} must be an integer >= 2 (the covariance needs two draws)")
    if isinstance(fit_epochs, bool) or not isinstance(fit_epochs, (int, np.integer)) \
            or fit_epochs < 0:
        raise ValueError(f"fit_epochs={fit_epochs!r} must be an integer >= 0")
    m, d = int(env.action_size), int(env.observation_size)
    K = _matrix("K", K, (m, d))
    b = _matrix("b", b, (m,))
    sigma = np.asarray(sigma, np.float64) if np.ndim(sigma) else np.full((m,), sigma, np.float64)
    sigma = _matrix("sigma", sigma, (m,))
    if np.any(sigma <= 0):
        raise ValueError(f"sigma={sigma.tolist()} must be > 0 in every action")
    return env, K, b, sigma


def _program(cfg: Config, env, n: int, fit: bool):
    """The jitted (cfg, theta, sigma, key, fit_epochs) -> (draws, sq, truth) of cfg's static
    structure; fit: whether it fits the critic (fit_epochs a traced count: one program for any)."""
    cache_key = (jax.tree.structure(cfg), env, n, fit)
    if cache_key in _PROGRAMS:
        return _PROGRAMS[cache_key]
    runner = algorithms.make_runner(cfg, env)

    def run(cfg, theta, sigma, key, fit_epochs):
        nets, txs = shared.nets(runner, cfg), shared.optimisers(cfg)
        k_init, k_fit, k_draws = jax.random.split(key, 3)
        log_sigma = jnp.log(sigma)
        params = jax.tree.map(lambda x: x[0], shared.initial_params(
            runner, cfg, log_sigma[:1], k_init[None]))
        params = params._replace(theta=theta, log_sigma=log_sigma)
        if fit:
            # the actor's step size 0 (and a learned log sigma's): only the critic learns
            fit_cfg = cfg.replace(actor_lr=0.0 * cfg.actor_lr, **(
                dict(sigma_lr=0.0 * cfg.sigma_lr) if learns_sigma(cfg) else {}))

            def epoch(i, p):
                k_reset, _, k_steps, _ = jax.random.split(jax.random.fold_in(k_fit, i), 4)
                end = runner.episode(fit_cfg, nets, txs, p, runner.env.reset(k_reset), sigma,
                                     k_steps)
                return p._replace(eta=end.params.eta, critic_state=end.params.critic_state)
            params = jax.lax.fori_loop(0, fit_epochs, epoch, params)
        draws, sq = runner.truth_draws(cfg, nets, txs, params, sigma, k_draws, n)
        return draws, sq, shared.true_gradient(runner, cfg, theta, sigma)
    options = dict(FAST_COMPILE) if jax.default_backend() == "cpu" else None
    _PROGRAMS[cache_key] = fn = jax.jit(run, compiler_options=options)
    return fn


@dataclasses.dataclass(frozen=True)
class GradientDraws:
    """n draws of an estimate of g* = (dJ/dK, dJ/db) at one linear policy (`gradient_draws`).

    grad_K (n, m, d), grad_b (n, m): the draws; true_K, true_b: the exact gradient;
    env_steps_per_draw: what one draw cost (`env_steps_per_draw`); fit_epochs, fit_env_steps:
    the critic's fit before the draws (0 where none ran); critic_value_error: under q_source
    "critic" the relative RMS error of the critic's V against V^pi over the draws' states."""
    config: Config
    K: np.ndarray
    b: np.ndarray
    sigma: np.ndarray
    grad_K: np.ndarray
    grad_b: np.ndarray
    true_K: np.ndarray
    true_b: np.ndarray
    env_steps_per_draw: int
    fit_epochs: int
    fit_env_steps: int
    critic_value_error: Optional[float] = None

    @property
    def n(self) -> int:
        return int(self.grad_b.shape[0])

    def _trees(self):
        return dict(K=self.grad_K, b=self.grad_b), dict(K=self.true_K, b=self.true_b)

    def cosine_at(self, ns=CHECK_NS) -> np.ndarray:
        """The cosine with g* of the mean of n draws, for each n of ns, averaged over the
        disjoint blocks of n draws (`diagnostics.mean_cosine_at`; NaN where n > self.n)."""
        draws, truth = self._trees()
        return np.asarray(diagnostics.mean_cosine_at(draws, truth, tuple(int(x) for x in ns)),
                          np.float64)

    def draws_for(self, env_steps: int) -> int:
        """The draws a budget of env_steps buys (0 where it buys none)."""
        return int(env_steps) // self.env_steps_per_draw

    def cosine_at_budget(self, env_steps: int) -> float:
        """The cosine with g* of the mean of the draws env_steps buy (`draws_for`); NaN where
        it buys none or more than were drawn."""
        k = self.draws_for(env_steps)
        return float(self.cosine_at([k])[0]) if 1 <= k <= self.n else float("nan")

    def diagnostics(self, ns=CHECK_NS) -> dict:
        """bias and noise_floor (`jaxmvd.diagnostics`; relative to ||g*||), bias_floors (bias
        / noise_floor: within ~3, no bias shown), tr_cov (the trace of one draw's covariance,
        ddof=1) and tr_cov_relative (/ ||g*||^2), snr_unbiased, cosine_at {n: cosine of the
        mean of n draws}, true_norm, n, env_steps_per_draw, fit_epochs, fit_env_steps,
        critic_value_error; plain floats."""
        draws, truth = self._trees()
        flat = np.asarray(jax.vmap(diagnostics.flatten)(draws), np.float64)
        norm = float(np.linalg.norm(np.asarray(diagnostics.flatten(truth), np.float64)))
        tr_cov = float(np.sum(np.var(flat, axis=0, ddof=1)))
        bias = float(diagnostics.bias(draws, truth))
        floor = float(diagnostics.noise_floor(draws, truth))
        return dict(bias=bias, noise_floor=floor,
                    bias_floors=bias / floor if floor > 0 else float("nan"),
                    tr_cov=tr_cov, tr_cov_relative=tr_cov / norm**2 if norm > 0 else float("nan"),
                    snr_unbiased=float(diagnostics.snr_unbiased(draws)),
                    cosine_at={int(k): float(c) for k, c in zip(ns, self.cosine_at(ns))},
                    true_norm=norm, n=self.n, env_steps_per_draw=self.env_steps_per_draw,
                    fit_epochs=self.fit_epochs, fit_env_steps=self.fit_env_steps,
                    critic_value_error=self.critic_value_error)


def gradient_draws(cfg: Config, K, b, sigma, n: int = 1000, key=0,
                   fit_epochs: int = FIT_EPOCHS) -> GradientDraws:
    """n draws of cfg's policy-gradient estimate at a ~ N(K x + b, diag(sigma^2)) on cfg.env
    (an env with an exact gradient, policy "linear", algorithm "ac": e.g. `Config.lqr`), with
    the exact gradient and the env steps per draw (the module's docstring). K: (m, d), b: (m,),
    sigma: a number or (m,), > 0. key: an int seed or a jax.random.key; the critic's fit (where
    a draw reads the critic, `reads_critic`) takes fit_epochs training episodes with the actor
    frozen. Bad input is a one-line ValueError before anything compiles."""
    env, K, b, sigma = check_inputs(cfg, K, b, sigma, n, fit_epochs)
    key = _key(key)
    fit = int(fit_epochs) if reads_critic(cfg) else 0
    theta = dict(w=jnp.asarray(K.T, jnp.float32), b=jnp.asarray(b, jnp.float32))
    draws, sq, truth = _program(cfg, env, int(n), reads_critic(cfg))(
        cfg, theta, jnp.asarray(sigma, jnp.float32), key, jnp.asarray(fit, jnp.int32))
    steps = env_steps_per_draw(cfg, env)
    err = None
    if sq is not None:
        err = float(np.sqrt(np.sum(np.asarray(sq[0], np.float64))
                            / np.sum(np.asarray(sq[1], np.float64))))
    to_k = lambda w: np.swapaxes(np.asarray(w), -1, -2)  # noqa: E731  (w = K')
    return GradientDraws(config=cfg, K=K, b=b, sigma=sigma, grad_K=to_k(draws["w"]),
                         grad_b=np.asarray(draws["b"]), true_K=to_k(truth["w"]),
                         true_b=np.asarray(truth["b"]), env_steps_per_draw=steps,
                         fit_epochs=fit, fit_env_steps=fit * steps, critic_value_error=err)


def final_returns(result, env=None) -> np.ndarray:
    """(seeds, repeats) float64: the exact J at sigma = 0 (`env.exact_return`) of each run's
    final linear policy (`Result.actor_weights`, theta = {w = K', b} flattened in
    `jax.flatten_util.ravel_pytree`'s order) of a `train` result on an LQR."""
    cfg = result.config
    env = env if env is not None else envs.make(cfg.env)
    if cfg.policy != "linear" or not callable(getattr(env, "exact_return", None)):
        raise ValueError(f"final_returns needs policy='linear' on an env with exact_return; got "
                         f"policy={cfg.policy!r}, env={cfg.env!r}")
    m, d = int(env.action_size), int(env.observation_size)
    _, unravel = jax.flatten_util.ravel_pytree(dict(w=jnp.zeros((d, m)), b=jnp.zeros(m)))
    weights = np.asarray(result.actor_weights)
    out = np.full(weights.shape[:2], np.nan)
    for i in np.ndindex(*out.shape):
        theta = unravel(jnp.asarray(weights[i], jnp.float32))
        out[i] = float(env.exact_return(theta["w"].T, theta["b"], jnp.zeros(m), cfg.gamma))
    return out


__all__ = ["gradient_draws", "final_returns", "GradientDraws", "env_steps_per_draw", "reads_critic",
           "check_inputs", "FIT_EPOCHS", "CHECK_NS"]
