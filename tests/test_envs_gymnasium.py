"""The JAX environments against gymnasium itself (and, for Pendulum-v0, gym's v0 equations).

Our environments compute in float32, gymnasium's Pendulum in float64 (its MountainCarContinuous
stores float32 states and mixes float32 and float64 within a step), so single steps are compared
with float32 tolerances. Whole Pendulum episodes are chaotic: a one-ulp float32 perturbation of the
initial angle makes gymnasium disagree with itself by up to ~0.04 in a step's reward within 200
steps. So the 200-step Pendulum comparison is made twice: exactly (to float32 output rounding) with
our env run in float64 under `jax.enable_x64`, which shows the dynamics are the same equations,
and for the float32 env used in training, tightly over the first steps and loosely (rounding
amplified by chaos, measured below) for the rest.
"""
from __future__ import annotations

import itertools
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import envs  # noqa: E402

gym = pytest.importorskip("gymnasium")

PENDULUM_ID = "Pendulum-v1"
MOUNTAINCAR_ID = "MountainCarContinuous-v0"


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _batched_one_step(env):
    """jit(vmap) of one step from an exact state q with action a: (obs, reward, done, q')."""
    def one(q, a):
        s = env.step(env.reset_to(q), a[None])
        return s.obs, s.reward, s.done, s.pipeline_state
    return jax.jit(jax.vmap(one))


def _gym_one_step(env_id, qs, actions, state_dtype, action_dtype=np.float32, **make_kw):
    """Set gymnasium's state to each q, step once; returns obs, reward, terminated, next state."""
    env = gym.make(env_id, **make_kw).unwrapped
    env.reset(seed=0)
    obs, rew, term, nxt = [], [], [], []
    for q, a in zip(qs, actions):
        env.state = np.array(q, dtype=state_dtype)
        o, r, t, tr, _ = env.step(np.array([a], dtype=action_dtype))
        assert tr is False
        obs.append(o), rew.append(r), term.append(t), nxt.append(np.array(env.state, np.float64))
    return np.array(obs, np.float64), np.array(rew, np.float64), np.array(term), np.array(nxt)


def _grid(*axes):
    cols = np.array(list(itertools.product(*axes)), dtype=np.float32)
    return cols


def _angle_normalize(x):
    return ((x + np.pi) % (2 * np.pi)) - np.pi


# Pendulum cases: angles well beyond +-pi, velocities at and beyond the +-8 clip, torques beyond +-2.
_TH = np.concatenate([np.linspace(-10, 10, 81),
                      [np.pi, -np.pi, 2 * np.pi, -2 * np.pi, 3 * np.pi, np.pi - 1e-3, -np.pi + 1e-3]])
_THDOT = [-12, -9, -8.5, -8, -7.95, -7.5, -3, -1, 0, 0.5, 1, 3, 7.5, 7.95, 8, 8.5, 9, 12]
_U = [-10, -3, -2.0001, -2, -1.5, -0.3, 0, 0.3, 1.5, 2, 2.0001, 3, 10]
PENDULUM_CASES = _grid(_TH, _THDOT, _U)  # columns th, thdot, u (float32 values)

# MountainCar cases: the left wall, the flag, velocities at the clip, actions beyond +-1.
_POS = [-1.2, -1.19999, -1.1999, -1.19, -1.15, -1.0, -0.8, -0.5236, -0.5, -0.3, 0.0, 0.3, 0.4,
        0.44, 0.449, 0.4499, 0.45, 0.4501, 0.451, 0.46, 0.5, 0.55, 0.599, 0.6]
_VEL = [-0.07, -0.0699, -0.05, -0.02, -0.005, -0.001, -1e-5, 0.0, 1e-5, 0.001, 0.005, 0.02, 0.05,
        0.0699, 0.07]
_A = [-5, -1.5, -1.0001, -1, -0.7, -0.2, 0, 0.2, 0.7, 1, 1.0001, 1.5, 5]
MOUNTAINCAR_CASES = _grid(_POS, _VEL, _A)  # columns position, velocity, action


# --------------------------------------------------------------------------------------------
# one step
# --------------------------------------------------------------------------------------------
def test_pendulum_v1_one_step_matches_gymnasium():
    env = envs.make(PENDULUM_ID)
    c = PENDULUM_CASES
    obs, rew, done, q_next = map(np.asarray, _batched_one_step(env)(jnp.asarray(c[:, :2]),
                                                                     jnp.asarray(c[:, 2])))
    g_obs, g_rew, g_term, g_next = _gym_one_step(PENDULUM_ID, c[:, :2].astype(np.float64), c[:, 2],
                                                 np.float64)
    # the cases do exercise the velocity clip and torque clip
    assert np.mean(np.abs(g_next[:, 1]) == 8.0) > 0.1
    assert np.mean(np.abs(c[:, 2]) > 2) > 0.2
    np.testing.assert_allclose(obs, g_obs, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(rew, g_rew, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(q_next, g_next, rtol=1e-5, atol=1e-5)
    assert not g_term.any() and np.all(done == 0.0)


def test_mountaincar_one_step_matches_gymnasium():
    env = envs.make(MOUNTAINCAR_ID)
    c = MOUNTAINCAR_CASES
    obs, rew, done, q_next = map(np.asarray, _batched_one_step(env)(jnp.asarray(c[:, :2]),
                                                                     jnp.asarray(c[:, 2])))
    # gymnasium itself stores its state as float32 after every step
    g_obs, g_rew, g_term, g_next = _gym_one_step(MOUNTAINCAR_ID, c[:, :2], c[:, 2], np.float32)

    # coverage: the left wall hit with negative velocity, the flag reached, the flag passed while
    # moving left (not terminated), and actions beyond +-1 (penalty on the unclipped action)
    wall = (c[:, 0] + c[:, 1] < -1.2) & (g_next[:, 1] == 0.0)
    assert wall.sum() > 20
    assert g_term.sum() > 100
    assert ((g_next[:, 0] >= 0.45) & (g_next[:, 1] < 0) & ~g_term).sum() > 20
    big = np.abs(c[:, 2]) > 1
    assert big.sum() > 1000

    np.testing.assert_array_equal(done, g_term.astype(np.float32))
    np.testing.assert_allclose(obs, g_obs, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(q_next, g_next, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(rew, g_rew, rtol=1e-5, atol=1e-5)
    # at the wall our velocity is exactly zero too, as gymnasium's
    assert np.all(q_next[wall, 1] == 0.0) and np.all(q_next[wall, 0] == np.float32(-1.2))
    # the penalty is on the unclipped action: -0.1 a^2 (+100 on termination)
    np.testing.assert_allclose(rew[big], 100.0 * g_term[big] - 0.1 * c[big, 2].astype(np.float64) ** 2,
                               rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("env_id, overrides, gym_attrs", [
    (PENDULUM_ID, dict(g=9.81, m=1.3, l=0.7, dt=0.04, max_speed=6.0, max_torque=1.5),
     dict(g=9.81, m=1.3, l=0.7, dt=0.04, max_speed=6.0, max_torque=1.5)),
    (MOUNTAINCAR_ID, dict(power=0.002, max_speed=0.05, goal_position=0.3),
     dict(power=0.002, max_speed=0.05, goal_position=0.3)),
    # a goal at the left wall: the wall zeroes the velocity exactly, so `velocity >= 0` decides
    (MOUNTAINCAR_ID, dict(goal_position=-1.2), dict(goal_position=-1.2)),
    (MOUNTAINCAR_ID, dict(goal_velocity=0.01, min_action=-0.5, max_action=0.8),
     dict(goal_velocity=0.01, min_action=-0.5, max_action=0.8)),
])
def test_overridden_params_match_gymnasium_with_same_constants(env_id, overrides, gym_attrs):
    env = envs.make(env_id, **overrides)
    c = PENDULUM_CASES[::7] if env_id == PENDULUM_ID else MOUNTAINCAR_CASES
    obs, rew, done, _ = map(np.asarray, _batched_one_step(env)(jnp.asarray(c[:, :2]),
                                                               jnp.asarray(c[:, 2])))
    genv = gym.make(env_id).unwrapped
    genv.reset(seed=0)
    for k, v in gym_attrs.items():
        setattr(genv, k, v)
    g_obs, g_rew, g_term = [], [], []
    dtype = np.float64 if env_id == PENDULUM_ID else np.float32
    for q, a in zip(c[:, :2], c[:, 2]):
        genv.state = np.array(q, dtype)
        o, r, t, _, _ = genv.step(np.array([a], np.float32))
        g_obs.append(o), g_rew.append(r), g_term.append(t)
    np.testing.assert_allclose(obs, np.array(g_obs), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(rew, np.array(g_rew), rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(done, np.array(g_term, np.float32))
    # and the defaults differ from these, so the override is what made them agree
    d_obs, d_rew, d_done, _ = map(np.asarray, _batched_one_step(envs.make(env_id))(
        jnp.asarray(c[:, :2]), jnp.asarray(c[:, 2])))
    assert (np.abs(d_obs - np.array(g_obs)).max() > 1e-3 or np.abs(d_rew - np.array(g_rew)).max() > 1
            or np.any(d_done != np.array(g_term)))
    if overrides.get("goal_position") == -1.2:
        assert np.sum(np.array(g_term) & (c[:, 0] + c[:, 1] < -1.2)) > 20  # terminated at the wall


def test_spaces_and_time_limits_match_gymnasium():
    for name, env_id in [("pendulum", PENDULUM_ID), ("pendulum-v0", PENDULUM_ID),
                         ("mountaincar", MOUNTAINCAR_ID)]:
        env, genv = envs.make(name), gym.make(env_id)
        np.testing.assert_array_equal(env.observation_low, genv.observation_space.low)
        np.testing.assert_array_equal(env.observation_high, genv.observation_space.high)
        assert env.action_low == float(genv.action_space.low[0])
        assert env.action_high == float(genv.action_space.high[0])
        assert env.max_episode_steps == genv.spec.max_episode_steps
        assert env.observation_size == genv.observation_space.shape[0]
        assert env.action_size == genv.action_space.shape[0]


# --------------------------------------------------------------------------------------------
# Pendulum-v0 (no gymnasium version): gym <= 0.20's equations, in numpy float64
# --------------------------------------------------------------------------------------------
def _pendulum_v0_numpy(th, thdot, u, g=10.0, m=1.0, l=1.0, dt=0.05, max_speed=8.0, max_torque=2.0):
    """gym 0.17's PendulumEnv.step, vectorised: returns obs, reward and the unclipped velocity."""
    u = np.clip(u, -max_torque, max_torque)
    costs = _angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
    newthdot = thdot + (-3 * g / (2 * l) * np.sin(th + np.pi) + 3.0 / (m * l**2) * u) * dt
    newth = th + newthdot * dt
    clipped = np.clip(newthdot, -max_speed, max_speed)
    obs = np.stack([np.cos(newth), np.sin(newth), clipped], axis=1)
    return obs, -costs, newthdot


def test_pendulum_v0_matches_gym_v0_equations_and_differs_from_v1_only_where_clip_binds():
    c = PENDULUM_CASES
    q, u = jnp.asarray(c[:, :2]), jnp.asarray(c[:, 2])
    obs0, rew0, done0, _ = map(np.asarray, _batched_one_step(envs.make("pendulum-v0"))(q, u))
    obs1, rew1, _, _ = map(np.asarray, _batched_one_step(envs.make("pendulum"))(q, u))
    c64 = c.astype(np.float64)
    n_obs, n_rew, unclipped = _pendulum_v0_numpy(c64[:, 0], c64[:, 1], c64[:, 2])

    np.testing.assert_allclose(obs0, n_obs, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(rew0, n_rew, rtol=1e-5, atol=1e-5)
    assert np.all(done0 == 0.0)

    # the reward is a function of the current state and action only: the same in v0 and v1
    np.testing.assert_allclose(rew0, rew1, rtol=1e-6, atol=1e-6)
    # where the clip binds clearly, the angle moved by the unclipped velocity in v0
    binds = np.abs(unclipped) > 8.05
    free = np.abs(unclipped) < 7.99
    assert binds.sum() > 1000 and free.sum() > 1000
    angle_gap = np.abs(np.arctan2(obs0[:, 1], obs0[:, 0]) - np.arctan2(obs1[:, 1], obs1[:, 0]))
    angle_gap = np.minimum(angle_gap, 2 * np.pi - angle_gap)
    expected_gap = (np.abs(unclipped) - 8.0) * 0.05  # |unclipped - clipped| dt
    np.testing.assert_allclose(angle_gap[binds], expected_gap[binds], rtol=1e-3, atol=1e-4)
    assert np.all(angle_gap[binds] > 2e-3)
    # the clipped velocity is the same in both; elsewhere the two versions agree to tolerance
    np.testing.assert_allclose(obs0[:, 2], obs1[:, 2], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(obs0[free], obs1[free], rtol=1e-5, atol=1e-5)


# --------------------------------------------------------------------------------------------
# whole episodes
# --------------------------------------------------------------------------------------------
def _pendulum_rollout(env):
    def run(q0, actions):
        def f(s, a):
            s = env.step(s, a[None])
            return s, (s.obs, s.reward, s.done)
        return jax.lax.scan(f, env.reset_to(q0), actions)[1]
    return jax.jit(jax.vmap(run))


def _gym_pendulum_episodes(q0s, actions, action_dtype):
    env = gym.make(PENDULUM_ID, disable_env_checker=True)
    obs = np.zeros(actions.shape + (3,))
    rew = np.zeros(actions.shape)
    for i, (q0, acts) in enumerate(zip(q0s, actions)):
        env.reset(seed=i)
        env.unwrapped.state = np.array(q0, np.float64)
        for k, a in enumerate(acts):
            obs[i, k], rew[i, k], term, trunc, _ = env.step(np.array([a], action_dtype))
            assert not term
            assert trunc == (k == 199)  # gymnasium's TimeLimit: 200 steps
    return obs, rew


N_EPISODES = 48


@pytest.fixture(scope="module")
def pendulum_episode_inputs():
    rng = np.random.default_rng(1)
    q0 = np.stack([rng.uniform(-np.pi, np.pi, N_EPISODES), rng.uniform(-1, 1, N_EPISODES)], 1)
    q0 = q0.astype(np.float32)
    random_actions = rng.uniform(-3, 3, (N_EPISODES, 200)).astype(np.float32)  # beyond +-2 too
    constants = np.array([-3.0, -2.0, -1.0, 0.0, 0.5, 1.0, 2.0, 3.0], np.float32)
    const_actions = np.repeat(constants, N_EPISODES // len(constants))[:, None] * np.ones(200, np.float32)
    return q0, np.concatenate([random_actions, const_actions.astype(np.float32)])


def test_pendulum_episodes_match_gymnasium_exactly_in_float64(pendulum_episode_inputs):
    """Same equations: 200 steps in float64 agree to float32 output rounding, chaos or not.

    gymnasium is given float64 actions here: with float32 actions its `3/(m l^2) u` and
    `0.001 u^2` are evaluated in float32 (NumPy 2 promotion), an 1e-7 relative difference
    that the chaotic dynamics amplify.
    """
    q0, actions = pendulum_episode_inputs
    q0_all = np.concatenate([q0, q0])
    with jax.enable_x64(True):
        obs, rew, done = map(np.asarray, _pendulum_rollout(envs.make(PENDULUM_ID))(
            jnp.asarray(q0_all, jnp.float64), jnp.asarray(actions, jnp.float64)))
    assert obs.dtype == np.float64
    g_obs, g_rew = _gym_pendulum_episodes(q0_all, actions, np.float64)
    np.testing.assert_allclose(rew, g_rew, rtol=1e-6, atol=1e-5)  # our reward is float32
    np.testing.assert_allclose(obs, g_obs, rtol=1e-6, atol=1e-5)  # gymnasium's obs is float32
    assert np.all(done == 0.0)


def test_pendulum_episodes_float32_vs_gymnasium(pendulum_episode_inputs):
    """Our float32 env (the one training uses) against gymnasium's float64, 200 steps.

    Measured on these 96 episodes: per-step rewards agree to 1e-4 over the first 60 steps (median
    episode: to 1e-4 throughout); then float32 rounding is amplified by the chaotic dynamics, up
    to ~0.06 in one step's reward; episode returns stay within ~3.3e-4 relative. gymnasium started
    one float32 ulp away from itself diverges by up to ~0.015 on the same inputs, so this is
    round-off, not a model difference (the float64 test above is the exact check).
    """
    q0, actions = pendulum_episode_inputs
    q0_all = np.concatenate([q0, q0])
    obs, rew, done = map(np.asarray, _pendulum_rollout(envs.make(PENDULUM_ID))(
        jnp.asarray(q0_all), jnp.asarray(actions)))
    g_obs, g_rew = _gym_pendulum_episodes(q0_all, actions, np.float32)
    head = 30
    np.testing.assert_allclose(rew[:, :head], g_rew[:, :head], rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(obs[:, :head], g_obs[:, :head], rtol=1e-5, atol=1e-4)
    returns, g_returns = rew.astype(np.float64).sum(1), g_rew.sum(1)
    np.testing.assert_allclose(returns, g_returns, rtol=2e-3)
    # the bulk of whole episodes agrees to float32 accuracy; only a few chaotic ones drift
    per_episode = np.abs(rew - g_rew).max(1)
    assert np.median(per_episode) < 1e-3
    assert np.all(done == 0.0)

    # gymnasium against itself, started one float32 ulp away: a divergence of the same order
    env = gym.make(PENDULUM_ID, disable_env_checker=True).unwrapped
    env.reset(seed=0)
    worst_self = 0.0
    for q, acts, r_ref in zip(q0_all, actions, g_rew):
        env.state = np.array([np.nextafter(q[0], np.float32(np.inf)), q[1]], np.float64)
        r = np.array([env.step(np.array([a], np.float32))[1] for a in acts])
        worst_self = max(worst_self, np.abs(r - r_ref).max())
    assert worst_self > 1e-3  # the system itself is this sensitive
    assert per_episode.max() < 30 * worst_self


def _mountaincar_episode_fn(env, horizon=999):
    """Bang-bang policy (push with the velocity, magnitude `mag`) plus an open-loop perturbation;
    returns (return up to termination, steps to termination or horizon, terminated?)."""
    def run(q0, mag, noise):
        def f(carry, n):
            s, alive = carry
            a = jnp.where(s.obs[1] >= 0, mag, -mag) + n
            s = env.step(s, a[None])
            return (s, alive * (1 - s.done)), (s.reward * alive, alive, s.done * alive)
        _, (r, alive, term) = jax.lax.scan(f, (env.reset_to(q0), jnp.float32(1)), noise)
        return r.astype(jnp.float32).sum(), alive.sum(), term.sum()
    return jax.jit(jax.vmap(run, in_axes=(0, 0, 0)))


def test_mountaincar_episodes_match_gymnasium():
    rng = np.random.default_rng(2)
    n = 16
    q0 = np.stack([rng.uniform(-0.6, -0.4, n), np.zeros(n)], 1).astype(np.float32)
    q0[0] = [-1.2, 0.0]     # from the left wall
    q0[1] = [0.44, 0.0]     # just below the flag
    q0[2] = [-0.5, 0.0]
    cases = []  # (q0, magnitude, noise)
    for mag, noise_scale in [(1.0, 0.0), (1.5, 0.0), (0.6, 0.0), (1.0, 0.5), (0.0, 0.8), (0.3, 0.0)]:
        noise = (rng.normal(size=(n, 999)) * noise_scale).astype(np.float32)
        for i in range(n):
            cases.append((q0[i], mag, noise[i]))
    Q = np.array([c[0] for c in cases])
    M = np.array([c[1] for c in cases], np.float32)
    Nz = np.array([c[2] for c in cases])
    R, L, T = map(np.asarray, _mountaincar_episode_fn(envs.make(MOUNTAINCAR_ID))(
        jnp.asarray(Q), jnp.asarray(M), jnp.asarray(Nz)))

    env = gym.make(MOUNTAINCAR_ID, disable_env_checker=True)  # with its TimeLimit(999)
    g_ret, g_len, g_term = [], [], []
    for i, (q, mag, noise) in enumerate(cases):
        env.reset(seed=i)
        env.unwrapped.state = q.copy()
        obs, ret, k = q, 0.0, 0
        while True:
            a = (mag if obs[1] >= 0 else -mag) + noise[k]
            obs, r, term, trunc, _ = env.step(np.array([a], np.float32))
            ret, k = ret + r, k + 1
            if term or trunc:
                break
        g_ret.append(ret), g_len.append(k), g_term.append(term)
    g_ret, g_len, g_term = np.array(g_ret), np.array(g_len), np.array(g_term)

    # the bang-bang policies of magnitude >= 0.6 reach the flag; pure noise / weak pushes do not
    assert g_term[: 4 * n].all() and not g_term[4 * n:].all()
    np.testing.assert_array_equal(T, g_term.astype(np.float32))
    np.testing.assert_array_equal(L, g_len.astype(np.float32))
    np.testing.assert_allclose(R, g_ret, rtol=1e-5, atol=1e-3)


# --------------------------------------------------------------------------------------------
# reset distributions
# --------------------------------------------------------------------------------------------
N_RESETS = 20000


def _reset_batch(env, seed):
    keys = jax.random.split(jax.random.key(seed), N_RESETS)
    s = jax.jit(jax.vmap(env.reset))(keys)
    return np.asarray(s.pipeline_state, np.float64), np.asarray(s.obs, np.float64)


def _check_uniform(x, lo, hi, n_se=4.0):
    """Bounds, mean and variance of x against U[lo, hi], within n_se standard errors."""
    n = len(x)
    assert x.min() >= lo and x.max() <= hi
    mean, var = (lo + hi) / 2, (hi - lo) ** 2 / 12
    mu4 = (hi - lo) ** 4 / 80  # fourth central moment of a uniform
    assert abs(x.mean() - mean) < n_se * np.sqrt(var / n), (x.mean(), mean)
    assert abs(x.var() - var) < n_se * np.sqrt((mu4 - var**2) / n), (x.var(), var)
    # and it fills the range (not, e.g., a narrower uniform with a matching mean)
    assert x.min() < lo + 0.001 * (hi - lo) and x.max() > hi - 0.001 * (hi - lo)


@pytest.mark.parametrize("name", ["pendulum", "pendulum-v0"])
def test_pendulum_reset_distribution(name):
    from scipy import stats
    q, obs = _reset_batch(envs.make(name), 0)
    _check_uniform(q[:, 0], -np.pi, np.pi)
    _check_uniform(q[:, 1], -1.0, 1.0)
    assert abs(np.corrcoef(q[:, 0], q[:, 1])[0, 1]) < 4 / np.sqrt(N_RESETS)
    np.testing.assert_allclose(obs, np.stack([np.cos(q[:, 0]), np.sin(q[:, 0]), q[:, 1]], 1),
                               atol=1e-6)
    # gymnasium's own reset draws: the same distribution (two-sample KS)
    env = gym.make(PENDULUM_ID).unwrapped
    env.reset(seed=123)
    g = np.array([(env.reset(), env.state.copy())[1] for _ in range(4000)])
    assert stats.ks_2samp(q[:, 0], g[:, 0]).pvalue > 1e-3
    assert stats.ks_2samp(q[:, 1], g[:, 1]).pvalue > 1e-3
    assert stats.kstest(q[:, 0], stats.uniform(loc=-np.pi, scale=2 * np.pi).cdf).pvalue > 1e-3
    assert stats.kstest(q[:, 1], stats.uniform(loc=-1.0, scale=2.0).cdf).pvalue > 1e-3


def test_mountaincar_reset_distribution():
    from scipy import stats
    q, obs = _reset_batch(envs.make("mountaincar"), 1)
    _check_uniform(q[:, 0], -0.6, -0.4)
    assert np.all(q[:, 1] == 0.0)
    np.testing.assert_array_equal(obs, q)
    env = gym.make(MOUNTAINCAR_ID).unwrapped
    env.reset(seed=123)
    g = np.array([env.reset()[0] for _ in range(4000)])
    assert np.all(g[:, 1] == 0.0)
    assert stats.ks_2samp(q[:, 0], g[:, 0]).pvalue > 1e-3
    # and a uniform, in a one-sample KS test
    assert stats.kstest(q[:, 0], stats.uniform(loc=-0.6, scale=0.2).cdf).pvalue > 1e-3
