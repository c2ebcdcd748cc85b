"""A linear-quadratic regulator whose policy gradient is known in closed form.

State x in R^n, action a in R^m, episode of T steps (no termination before T):

    x_0 ~ N(0, S0),   r_t = -(x_t' Q x_t + a_t' R a_t),   x_{t+1} = A x_t + B a_t (+ w_t),

w_t ~ N(0, W) process noise (off unless `noise_cov` is given). The observation is x itself.

For the linear Gaussian policy a ~ N(K x + b, diag(sigma^2)) the state stays Gaussian, so the
expected discounted return J = E sum_{t<T} gamma^t r_t follows from the recursion of the
state's mean m_t and covariance C_t (the second moment is C_t + m_t m_t'), with F = A + B K:

    m_0 = 0,  C_0 = S0,
    m_{t+1} = F m_t + B b,   C_{t+1} = F C_t F' + B diag(sigma^2) B' + W,
    E r_t = -(tr(Q (C_t + m_t m_t')) + tr(R (K C_t K' + diag(sigma^2))) + u_t' R u_t),
    u_t = K m_t + b.

`exact_return(K, b, sigma, gamma)` evaluates it (no sampling); `exact_gradient` is `jax.grad` of
it with respect to (K, b, sigma). Computed in the inputs' precision: float32 by default, float64
under `jax.enable_x64(True)` with float64 inputs.

Presets (`envs.make("lqr-1d")`, `envs.make("lqr-4x2")`; any matrix or `max_episode_steps`
overridden by keyword):

- "lqr-1d": A = B = Q = R = S0 = [[1]], T = 20. J(K=0, b=0, sigma=0) = -18.2 at gamma 0.99;
  the best linear gain, K = -0.62, gives about -1.6.
- "lqr-4x2": two coupled, linearised inverted pendulums (position, velocity) x 2, dt = 0.1,
  each driven in its velocity:
      A = [[1, .1, 0, 0], [.025, 1, .01, 0], [0, 0, 1, .1], [.01, 0, .025, 1]],
      B = 0.5 [[0, 0], [1, 0], [0, 0], [0, 1]], Q = I_4, R = 0.1 I_2, S0 = 0.25 I_4, T = 30.
  A is open-loop unstable (spectral radius 1.059); (A, B) is controllable, and the stationary
  LQR gain (about [[-1.43, -1.71, -0.02, 0], [-0.02, 0, -1.43, -1.71]]) puts the closed loop's
  spectral radius at 0.91. At gamma 0.99: J(K=0, sigma=0) = -105 (-243 at sigma = 0.5, where
  ||dJ/d(K, b)|| = 2185), the finite-horizon optimum -6.310 (time-varying gains), the best
  constant gain -6.325.

Values of a policy, with T - t steps left (t = 0..T; V_T = 0), from the backward recursion
with F = A + B K, Sigma = diag(sigma^2), P_T = 0, p_T = 0, c_T = 0:

    V_t(x) = x' P_t x + p_t' x + c_t,
    P_t = -(Q + K'RK) + gamma F'P F,   p_t = -2 K'R b + gamma F'(2 P B b + p),
    c_t = -(b'Rb + tr(R Sigma)) + gamma (b'B'P B b + p'B b + tr(P (B Sigma B' + W)) + c),
    Q_t(x, a) = -(x'Qx + a'Ra) + gamma (y'P y + p'y + tr(P W) + c),   y = A x + B a,

(P, p, c those of t + 1): `value_coefficients`, `exact_value`, `exact_q`. E_{x_0} V_0(x_0) =
tr(P_0 S0) + c_0 is `exact_return`. `optimal_return(gamma)` / `optimal_gains(gamma)`: the best
of all policies, the finite-horizon Riccati recursion's time-varying gains K_t at sigma = 0
(b = 0); `best_constant_gain(gamma)`: the best of the linear policy's class (one K for all t,
b = 0, sigma = 0), found by L-BFGS on `exact_return` with its exact gradient.
"""
from __future__ import annotations

import functools
from typing import ClassVar, Optional

import jax
import jax.numpy as jnp
import numpy as np

from envs._base import Env, State

PRESETS = {
    "1d": dict(A=[[1.0]], B=[[1.0]], Q=[[1.0]], R=[[1.0]], S0=[[1.0]], max_episode_steps=20),
    "4x2": dict(
        A=[[1.0, 0.1, 0.0, 0.0], [0.025, 1.0, 0.01, 0.0],
           [0.0, 0.0, 1.0, 0.1], [0.01, 0.0, 0.025, 1.0]],
        B=[[0.0, 0.0], [0.5, 0.0], [0.0, 0.0], [0.0, 0.5]],
        Q=np.eye(4).tolist(), R=(0.1 * np.eye(2)).tolist(), S0=(0.25 * np.eye(4)).tolist(),
        max_episode_steps=30),
}


def _matrix(name, value, shape, what):
    try:
        arr = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"LQR {name}={value!r} must be a matrix of numbers") from None
    if arr.shape != shape:
        raise ValueError(f"LQR {name} has shape {arr.shape}; it must be {shape} ({what})")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"LQR {name} must be finite, got {arr.tolist()}")
    return arr


def _symmetric(name, arr, definite: bool):
    if not np.allclose(arr, arr.T, rtol=1e-6, atol=1e-9):
        raise ValueError(f"LQR {name}={arr.tolist()} must be symmetric")
    low = float(np.linalg.eigvalsh(arr).min())
    tol = 1e-9 * max(1.0, float(np.abs(arr).max()))
    if definite and low <= tol:
        raise ValueError(f"LQR {name}={arr.tolist()} must be positive definite (smallest "
                         f"eigenvalue {low:.3g})")
    if not definite and low < -tol:
        raise ValueError(f"LQR {name}={arr.tolist()} must be positive semi-definite (smallest "
                         f"eigenvalue {low:.3g})")
    return arr


def _sqrt_psd(arr):
    """L with L L' = arr for a symmetric PSD arr (eigendecomposition: S0 may be singular)."""
    values, vectors = np.linalg.eigh(arr)
    return vectors * np.sqrt(np.maximum(values, 0.0))


class LQR(Env):
    """brax `Env` of the LQR above: pipeline_state = {"x": state, "key": noise key}.

    A, B, Q, R, S0 (and W, None without process noise) are float64 NumPy attributes;
    max_episode_steps is T. Steps never terminate (done = 0); the trainer's episode length is T.
    Branching (stepping one State twice) uses the same process noise: the key is in the State.
    """

    observation_low: ClassVar[Optional[np.ndarray]] = None   # unbounded observation
    observation_high: ClassVar[Optional[np.ndarray]] = None
    action_low: ClassVar[Optional[float]] = None              # unbounded action
    action_high: ClassVar[Optional[float]] = None

    def __init__(self, A, B, Q, R, S0, max_episode_steps: int = 20, noise_cov=None,
                 name: str = "lqr"):
        n = np.shape(A)[0] if np.ndim(A) == 2 else 0
        m = np.shape(B)[1] if np.ndim(B) == 2 else 0
        if np.ndim(A) != 2 or np.shape(A)[0] != np.shape(A)[1] or n < 1:
            raise ValueError(f"LQR A has shape {np.shape(A)}; it must be square, (n, n) with "
                             "n >= 1 the state size")
        if np.ndim(B) != 2 or np.shape(B)[0] != n or m < 1:
            raise ValueError(f"LQR B has shape {np.shape(B)}; it must be (n, m) = ({n}, m) with "
                             "n the size of A and m >= 1 the action size")
        A = _matrix("A", A, (n, n), "n x n")
        B = _matrix("B", B, (n, m), "n x m")
        self.A, self.B = A, B
        self.Q = _symmetric("Q", _matrix("Q", Q, (n, n), "n x n, the state cost"), False)
        self.R = _symmetric("R", _matrix("R", R, (m, m), "m x m, the action cost"), True)
        self.S0 = _symmetric("S0", _matrix("S0", S0, (n, n), "n x n, the covariance of x_0"),
                             False)
        self.W = None if noise_cov is None else _symmetric(
            "noise_cov", _matrix("noise_cov", noise_cov, (n, n), "n x n, the process noise's "
                                 "covariance"), False)
        if isinstance(max_episode_steps, bool) or not isinstance(
                max_episode_steps, (int, np.integer)) or max_episode_steps < 1:
            raise ValueError(f"LQR max_episode_steps={max_episode_steps!r} must be an integer "
                             ">= 1")
        self.max_episode_steps = int(max_episode_steps)
        self.name = name
        self._init_sqrt = _sqrt_psd(self.S0).astype(np.float32)
        self._noise_sqrt = None if self.W is None else _sqrt_psd(self.W).astype(np.float32)

    @classmethod
    def preset(cls, which: str, **overrides) -> "LQR":
        """The preset "1d" or "4x2" (module docstring), with any constructor argument
        overridden."""
        if which not in PRESETS:
            raise ValueError(f"unknown LQR preset {which!r}; allowed: {', '.join(PRESETS)}")
        allowed = ("A", "B", "Q", "R", "S0", "max_episode_steps", "noise_cov")
        for key in overrides:
            if key not in allowed:
                raise ValueError(f"unknown parameter {key!r} for lqr-{which}; allowed: "
                                 f"{', '.join(allowed)}")
        return cls(**{**PRESETS[which], **overrides}, name=f"lqr-{which}")

    # --- brax's Env interface --------------------------------------------------------------
    @property
    def observation_size(self) -> int:
        return self.A.shape[0]

    @property
    def action_size(self) -> int:
        return self.B.shape[1]

    @property
    def backend(self) -> str:
        return "jax"

    def reset(self, rng: jax.Array) -> State:
        """x_0 ~ N(0, S0); `rng` may be a typed or a legacy key."""
        k_x, k_noise = jax.random.split(rng)
        z = jax.random.normal(k_x, (self.observation_size,), jnp.float32)
        return self.reset_to(jnp.asarray(self._init_sqrt) @ z, k_noise)

    def reset_to(self, x, key=None) -> State:
        """A State at state x (key: the process noise's, default PRNGKey(0))."""
        x = jnp.asarray(x, jnp.float32).reshape(self.observation_size)
        key = jax.random.PRNGKey(0) if key is None else key
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=dict(x=x, key=key), obs=x, reward=zero, done=zero)

    def step(self, state: State, action: jax.Array) -> State:
        """r = -(x'Qx + a'Ra) at the current x; x <- A x + B a (+ w). Never done."""
        x, key = state.pipeline_state["x"], state.pipeline_state["key"]
        a = jnp.reshape(jnp.asarray(action, jnp.float32), (self.action_size,))
        Q, R = jnp.asarray(self.Q, jnp.float32), jnp.asarray(self.R, jnp.float32)
        reward = -(x @ Q @ x + a @ R @ a)
        x_next = jnp.asarray(self.A, jnp.float32) @ x + jnp.asarray(self.B, jnp.float32) @ a
        if self._noise_sqrt is not None:
            key, k_w = jax.random.split(key)
            w = jax.random.normal(k_w, (self.observation_size,), jnp.float32)
            x_next = x_next + jnp.asarray(self._noise_sqrt) @ w
        return state.replace(pipeline_state=dict(x=x_next, key=key), obs=x_next,
                             reward=reward.astype(jnp.float32),
                             done=jnp.zeros((), jnp.float32))

    # --- the closed form -------------------------------------------------------------------
    def _check_policy(self, K, b, sigma, gamma, per_step: bool = False):
        m, n = self.action_size, self.observation_size
        gains = [(m, n)] + ([(self.max_episode_steps, m, n)] if per_step else [])
        for name, value, shapes in (("K", K, gains), ("b", b, [(m,)]),
                                    ("sigma", sigma, [(m,), ()])):
            if isinstance(value, jax.core.Tracer):
                shape = value.shape
            else:
                try:
                    shape = np.shape(np.asarray(value, np.float64))
                except (TypeError, ValueError):
                    raise ValueError(f"{name}={value!r} must be an array of numbers") from None
            if shape not in shapes:
                allowed = " or ".join(str(s) for s in shapes)
                raise ValueError(f"{name} has shape {shape}; for {self.name} (n={n} states, "
                                 f"m={m} actions) it must be {allowed}")
        if not isinstance(gamma, jax.core.Tracer):
            if not np.isfinite(float(gamma)) or not 0.0 <= float(gamma) <= 1.0:
                raise ValueError(f"gamma={gamma!r} must be in [0, 1]")

    def exact_return(self, K, b, sigma, gamma):
        """E sum_{t<T} gamma^t r_t for a ~ N(K x + b, diag(sigma^2)), in closed form (the
        module docstring's recursion). K: (m, n), b: (m,), sigma: (m,) or a scalar (one std for
        every action). A JAX scalar, differentiable in K, b, sigma and gamma."""
        self._check_policy(K, b, sigma, gamma)
        K, b, sigma = _arrays(K, b, sigma)
        dtype = jnp.result_type(K, b, sigma, jnp.float32)
        args = [jnp.asarray(x, dtype) for x in (K, b, sigma, gamma)]
        mats = [jnp.asarray(x, dtype) for x in (self.A, self.B, self.Q, self.R, self.S0)]
        W = jnp.zeros_like(mats[0]) if self.W is None else jnp.asarray(self.W, dtype)
        return _exact_return(*args, *mats, W, self.max_episode_steps)

    def exact_gradient(self, K, b, sigma, gamma):
        """(dJ/dK, dJ/db, dJ/dsigma) of `exact_return`: jax.grad of the closed form, each of
        the shape it was given."""
        self._check_policy(K, b, sigma, gamma)
        K, b, sigma = _arrays(K, b, sigma)
        dtype = jnp.result_type(K, b, sigma, jnp.float32)
        K, b, sigma = (jnp.asarray(x, dtype) for x in (K, b, sigma))
        return jax.grad(self.exact_return, argnums=(0, 1, 2))(K, b, sigma, gamma)

    # --- values of a policy, and the optimum ------------------------------------------------
    def _dtype(self, *xs):
        return jnp.result_type(*_arrays(*xs), jnp.float32)

    def _mats(self, dtype):
        """A, B, Q, R, W (zeros without process noise) as JAX arrays of `dtype`."""
        A, B, Q, R = (jnp.asarray(x, dtype) for x in (self.A, self.B, self.Q, self.R))
        W = jnp.zeros_like(A) if self.W is None else jnp.asarray(self.W, dtype)
        return A, B, Q, R, W

    def value_coefficients(self, K, b, sigma, gamma):
        """(P, p, c), shapes (T+1, n, n), (T+1, n), (T+1,): V_t(x) = x'P_t x + p_t'x + c_t for
        a ~ N(K x + b, diag(sigma^2)), index t = steps taken (T - t left; P_T, p_T, c_T = 0).
        K: (m, n), or (T, m, n) for a gain per step. Jittable, differentiable."""
        self._check_policy(K, b, sigma, gamma, per_step=True)
        K, b, sigma = _arrays(K, b, sigma)
        dtype = self._dtype(K, b, sigma)
        K, b, sigma, gamma = (jnp.asarray(x, dtype) for x in (K, b, sigma, gamma))
        K = jnp.broadcast_to(K, (self.max_episode_steps,) + K.shape[-2:])
        return _value_coefficients(K, b, sigma, gamma, *self._mats(dtype))

    def _check_x(self, name, x, size):
        shape = jnp.shape(x)
        if not shape or shape[-1] != size:
            raise ValueError(f"{name} has shape {shape}; for {self.name} it must be (..., {size})")

    def _check_t(self, t, batch, last):
        if isinstance(t, jax.core.Tracer):
            if not jnp.issubdtype(t.dtype, jnp.integer):
                raise ValueError(f"t must be an integer array, got dtype {t.dtype}")
            return t
        arr = np.asarray(t)
        if not np.issubdtype(arr.dtype, np.integer) or arr.size == 0 or \
                arr.min() < 0 or arr.max() > last:
            raise ValueError(f"t={t!r} must be integers in [0, {last}] (steps taken, of T = "
                             f"{self.max_episode_steps})")
        try:
            np.broadcast_shapes(arr.shape, batch)
        except ValueError:
            raise ValueError(f"t has shape {arr.shape}; it must broadcast with the states' "
                             f"batch shape {batch}") from None
        return jnp.asarray(arr)

    def exact_value(self, K, b, sigma, gamma, t, x):
        """V_t(x), the expected discounted return of the T - t steps left from state x under
        a ~ N(K x + b, diag(sigma^2)) (module docstring). x: (..., n); t: integers in [0, T]
        broadcasting with x's batch shape (V_T = 0). Shape (...); jittable and vmappable."""
        self._check_x("x", x, self.observation_size)
        t = self._check_t(t, jnp.shape(x)[:-1], self.max_episode_steps)
        P, p, c = self.value_coefficients(K, b, sigma, gamma)
        x = jnp.asarray(x, self._dtype(K, b, sigma, x))
        return _quadratic(x, P[t], p[t], c[t])

    def exact_q(self, K, b, sigma, gamma, t, x, a):
        """Q_t(x, a) = r(x, a) + gamma E_w V_{t+1}(A x + B a + w): action a at state x with
        T - t steps left, the policy after it. x: (..., n), a: (..., m), t: integers in
        [0, T - 1] (at T - 1, r itself). Shape (...); jittable and vmappable."""
        self._check_x("x", x, self.observation_size)
        self._check_x("a", a, self.action_size)
        batch = jnp.broadcast_shapes(jnp.shape(x)[:-1], jnp.shape(a)[:-1])
        t = self._check_t(t, batch, self.max_episode_steps - 1)
        P, p, c = self.value_coefficients(K, b, sigma, gamma)
        dtype = self._dtype(K, b, sigma, x, a)
        A, B, Q, R, W = self._mats(dtype)
        x, a = jnp.asarray(x, dtype), jnp.asarray(a, dtype)
        reward = -(_form(x, Q) + _form(a, R))
        y = x @ A.T + a @ B.T
        gamma = jnp.asarray(gamma, dtype)
        noise = jnp.einsum("...ij,ji->...", P[t + 1], W)
        return reward + gamma * (_quadratic(y, P[t + 1], p[t + 1], c[t + 1]) + noise)

    def optimal_gains(self, gamma) -> np.ndarray:
        """(T, m, n) float64: the gains K_t of the finite-horizon discounted Riccati recursion,
        a_t = K_t x_t (b = 0, sigma = 0): the best of all policies, time-varying."""
        return _riccati(self, _gamma(gamma))[0].copy()

    def optimal_return(self, gamma) -> float:
        """J of `optimal_gains` (float64): the finite-horizon optimum over all policies (with
        time-varying gains; the constant-gain optimum is `best_constant_gain`)."""
        return _riccati(self, _gamma(gamma))[1]

    def best_constant_gain(self, gamma):
        """(K, J): the best constant gain of the linear policy's class (one K, b = 0, sigma = 0;
        b = 0 and sigma = 0 are optimal for any K: J is a concave quadratic in b maximal at 0,
        and decreasing in sigma^2), found by L-BFGS on `exact_return` (float64, exact gradient)
        from the Riccati recursion's first and average gain and from K = 0, the best of the
        three. K: (m, n) float64 NumPy, J: float."""
        K, J = _best_constant(self, _gamma(gamma))
        return K.copy(), J

    # --- identity: equal matrices and T are the same env (the trainer's compile cache) ----
    def _value_key(self):
        mats = (self.A, self.B, self.Q, self.R, self.S0) + (() if self.W is None else (self.W,))
        return (type(self), self.max_episode_steps, self.W is None,
                tuple((x.shape, x.tobytes()) for x in mats))

    def __eq__(self, other) -> bool:
        return isinstance(other, LQR) and self._value_key() == other._value_key()

    def __hash__(self) -> int:
        return hash(self._value_key())

    def __repr__(self) -> str:
        return (f"LQR({self.name}: n={self.observation_size}, m={self.action_size}, "
                f"T={self.max_episode_steps}, noise={'off' if self.W is None else 'on'})")


def _arrays(*xs):
    """JAX values as they are, anything else as a NumPy array (its dtype then decides)."""
    return [x if isinstance(x, (jax.Array, jax.core.Tracer)) else np.asarray(x) for x in xs]


@functools.partial(jax.jit, static_argnums=(10,))
def _exact_return(K, b, sigma, gamma, A, B, Q, R, S0, W, T):
    m = B.shape[1]
    var = jnp.broadcast_to(sigma**2, (m,))
    F = A + B @ K
    drive = B @ b
    action_noise = (B * var) @ B.T + W              # B diag(sigma^2) B' + W

    def body(carry, _):
        mean, cov, discount, total = carry
        u = K @ mean + b
        expected_reward = -(jnp.trace(Q @ cov) + mean @ Q @ mean
                            + jnp.trace(R @ (K @ cov @ K.T)) + jnp.sum(jnp.diag(R) * var)
                            + u @ R @ u)
        total = total + discount * expected_reward
        mean = F @ mean + drive
        cov = F @ cov @ F.T + action_noise
        return (mean, cov, discount * gamma, total), None

    zero = jnp.zeros((), K.dtype)
    init = (jnp.zeros(A.shape[0], K.dtype), S0, zero + 1.0, zero)
    (_, _, _, total), _ = jax.lax.scan(body, init, None, length=T)
    return total


def _gamma(gamma) -> float:
    if isinstance(gamma, bool) or not np.isfinite(float(gamma)) or not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma={gamma!r} must be in [0, 1]")
    return float(gamma)


def _form(x, M):
    """x' M x over the last axis of x (M broadcasting over x's batch)."""
    return jnp.sum(x[..., :, None] * M * x[..., None, :], axis=(-2, -1))


def _quadratic(x, P, p, c):
    return _form(x, P) + jnp.sum(p * x, axis=-1) + c


@jax.jit
def _value_coefficients(Ks, b, sigma, gamma, A, B, Q, R, W):
    """The module docstring's backward recursion; Ks: (T, m, n), one gain per step."""
    m, n = B.shape[1], A.shape[0]
    var = jnp.broadcast_to(sigma**2, (m,))
    action_noise = (B * var) @ B.T + W
    u_cost = b @ R @ b + jnp.sum(jnp.diag(R) * var)
    drive = B @ b

    def body(carry, K):
        P, p, c = carry
        F = A + B @ K
        P_new = -(Q + K.T @ R @ K) + gamma * F.T @ P @ F
        P_new = 0.5 * (P_new + P_new.T)
        p_new = -2.0 * K.T @ R @ b + gamma * F.T @ (2.0 * P @ drive + p)
        c_new = -u_cost + gamma * (drive @ P @ drive + p @ drive
                                   + jnp.sum(P * action_noise) + c)
        return (P_new, p_new, c_new), (P_new, p_new, c_new)

    zero = (jnp.zeros((n, n), A.dtype), jnp.zeros((n,), A.dtype), jnp.zeros((), A.dtype))
    _, (P, p, c) = jax.lax.scan(body, zero, Ks, reverse=True)
    return (jnp.concatenate([P, zero[0][None]]), jnp.concatenate([p, zero[1][None]]),
            jnp.concatenate([c, zero[2][None]]))


@functools.lru_cache(maxsize=64)
def _riccati(env: "LQR", gamma: float):
    """(gains (T, m, n), J) of the discounted finite-horizon LQR at sigma = 0, float64.
    S_t is the cost-to-go (V_t = -x'S_t x - s_t)."""
    A, B, Q, R, S0 = env.A, env.B, env.Q, env.R, env.S0
    W = np.zeros_like(A) if env.W is None else env.W
    S, s = np.zeros_like(A), 0.0
    gains = []
    for _ in range(env.max_episode_steps):
        K = -gamma * np.linalg.solve(R + gamma * B.T @ S @ B, B.T @ S @ A)
        F = A + B @ K
        S, s = Q + K.T @ R @ K + gamma * F.T @ S @ F, gamma * (s + float(np.sum(S * W)))
        S = 0.5 * (S + S.T)
        gains.append(K)
    return np.array(gains[::-1]), -(float(np.sum(S * S0)) + s)


@functools.lru_cache(maxsize=64)
def _best_constant(env: "LQR", gamma: float):
    import scipy.optimize

    m, n = env.action_size, env.observation_size
    gains = _riccati(env, gamma)[0]
    with jax.enable_x64(True):
        zero_b = jnp.zeros(m, jnp.float64)
        fun = jax.jit(jax.value_and_grad(
            lambda k: -env.exact_return(k.reshape(m, n), zero_b, jnp.float64(0.0), gamma)))

        def objective(k):
            value, grad = fun(jnp.asarray(k, jnp.float64))
            return float(value), np.asarray(grad, np.float64)

        best = None
        for start in (gains[0], gains.mean(axis=0), np.zeros((m, n))):
            res = scipy.optimize.minimize(objective, start.ravel(), jac=True, method="L-BFGS-B",
                                          options=dict(maxiter=2000, gtol=1e-10, ftol=1e-15))
            if best is None or res.fun < best.fun:
                best = res
    return best.x.reshape(m, n), -float(best.fun)
