"""The environments' interface: make/params validation, brax's Env contract and wrappers, jit,
vmap (over states and over params), gradients, and silent imports.

Expected values come from the equations written out here in numpy (or from brax's wrapper
semantics re-derived by hand), not from the code under test.
"""
from __future__ import annotations

import dataclasses
import math
import subprocess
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
from brax.envs.wrappers import training as brax_training  # noqa: E402

ALL_NAMES = ["pendulum", "Pendulum-v1", "pendulum-v0", "Pendulum-v0", "mountaincar",
             "MountainCarContinuous-v0"]
CANONICAL = ["pendulum", "pendulum-v0", "mountaincar"]


def _numpy_pendulum_v1(th, thdot, u, g=10.0, m=1.0, l=1.0, dt=0.05, max_speed=8.0, max_torque=2.0):
    u = np.clip(u, -max_torque, max_torque)
    cost = (((th + np.pi) % (2 * np.pi)) - np.pi) ** 2 + 0.1 * thdot**2 + 0.001 * u**2
    newthdot = np.clip(thdot + (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * u) * dt,
                       -max_speed, max_speed)
    newth = th + newthdot * dt
    return np.stack([newth, newthdot], -1), -cost


# --------------------------------------------------------------------------------------------
# make and params
# --------------------------------------------------------------------------------------------
def test_make_every_registered_name():
    assert set(ALL_NAMES) <= set(envs.NAMES)
    for name in ALL_NAMES:
        env = envs.make(name)
        assert isinstance(env, envs.Env)
    assert type(envs.make("Pendulum-v1")) is envs.Pendulum
    assert type(envs.make("Pendulum-v0")) is envs.PendulumV0
    assert type(envs.make("MountainCarContinuous-v0")) is envs.MountainCar


def test_make_unknown_name_lists_valid_names():
    with pytest.raises(ValueError) as err:
        envs.make("CartPole-v1")
    msg = str(err.value)
    assert "CartPole-v1" in msg
    for name in ALL_NAMES:
        assert name in msg


@pytest.mark.parametrize("name, overrides, words", [
    ("pendulum", {"gravity": 9.8}, ["gravity", "g", "max_speed"]),
    ("mountaincar", {"g": 9.8}, ["'g'", "power"]),
    ("pendulum", {"dt": -0.05}, ["dt", "> 0"]),
    ("pendulum", {"dt": 0.0}, ["dt"]),
    ("pendulum", {"m": -1.0}, ["m"]),
    ("pendulum-v0", {"max_torque": -2.0}, ["max_torque"]),
    ("mountaincar", {"power": -0.0015}, ["power"]),
    ("mountaincar", {"max_speed": 0.0}, ["max_speed"]),
    ("pendulum", {"g": float("nan")}, ["g", "finite"]),
    ("pendulum", {"dt": float("nan")}, ["dt"]),
    ("pendulum", {"l": float("inf")}, ["l", "finite"]),
    ("mountaincar", {"goal_position": float("nan")}, ["goal_position"]),
    ("pendulum", {"g": "ten"}, ["g", "number"]),
    ("pendulum", {"g": True}, ["g", "number"]),
])
def test_make_rejects_bad_params(name, overrides, words):
    with pytest.raises(ValueError) as err:
        envs.make(name, **overrides)
    for w in words:
        assert w in str(err.value), (w, str(err.value))


def test_params_object_and_overrides_together_rejected():
    with pytest.raises(ValueError):
        envs.Pendulum(envs.PendulumParams(), g=3.0)


def test_params_defaults_and_override():
    p = envs.make("pendulum").params
    assert (p.max_speed, p.max_torque, p.dt, p.g, p.m, p.l) == (8.0, 2.0, 0.05, 10.0, 1.0, 1.0)
    mc = envs.make("mountaincar").params
    assert (mc.min_position, mc.max_position, mc.max_speed, mc.goal_position, mc.power) == \
        (-1.2, 0.6, 0.07, 0.45, 0.0015)
    assert envs.make("pendulum", g=0.0).params.g == 0.0
    assert envs.Pendulum(envs.PendulumParams(g=3.0)).params.g == 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.g = 1.0  # immutable


def test_params_override_changes_dynamics():
    q = jnp.array([1.0, 0.5])
    zero_g = envs.make("pendulum", g=0.0)
    s = zero_g.step(zero_g.reset_to(q), jnp.array([0.0]))
    # no gravity, no torque: the velocity is unchanged and the angle moves by thdot dt
    np.testing.assert_allclose(np.asarray(s.pipeline_state), [1.0 + 0.5 * 0.05, 0.5], rtol=1e-6)
    default = envs.make("pendulum")
    s1 = default.step(default.reset_to(q), jnp.array([0.0]))
    np.testing.assert_allclose(np.asarray(s1.pipeline_state[1]), 0.5 + 15 * math.sin(1.0) * 0.05,
                               rtol=1e-6)
    # MountainCar with more power
    mc = envs.make("mountaincar", power=0.003)
    s2 = mc.step(mc.reset_to(jnp.array([-0.5, 0.0])), jnp.array([1.0]))
    np.testing.assert_allclose(np.asarray(s2.pipeline_state[1]), 0.003 - 0.0025 * math.cos(-1.5),
                               rtol=1e-5)


# --------------------------------------------------------------------------------------------
# the brax Env contract
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CANONICAL)
def test_step_keeps_info_and_metrics_and_scalar_float32_fields(name):
    env = envs.make(name)
    s = env.reset(jax.random.PRNGKey(0))
    s = s.replace(info={"tag": jnp.int32(7), "nested": {"x": jnp.ones(3)}},
                  metrics={"m": jnp.float32(2.5)})
    for step in (env.step, jax.jit(env.step)):
        for action in (jnp.array([0.3]), jnp.float32(0.3), 0.3, np.array([0.3], np.float64)):
            n = step(s, action)
            assert n.info["tag"] == 7 and np.all(np.asarray(n.info["nested"]["x"]) == 1.0)
            assert n.metrics == {"m": 2.5}
            for field in (n.reward, n.done):
                assert field.shape == () and field.dtype == jnp.float32
            assert n.obs.shape == (env.observation_size,) and n.obs.dtype == jnp.float32
            assert n.pipeline_state.shape == (2,) and n.pipeline_state.dtype == jnp.float32
    r = env.reset(jax.random.PRNGKey(1))
    assert r.reward.shape == () and r.reward.dtype == jnp.float32 and float(r.reward) == 0.0
    assert r.done.shape == () and r.done.dtype == jnp.float32 and float(r.done) == 0.0


def _rollout_done(env, q0, actions):
    def f(s, a):
        s = env.step(s, a[None])
        return s, s.done
    return jax.lax.scan(f, env.reset_to(q0), actions)[1]


def test_done_only_at_mountaincar_flag_never_at_time_limit():
    key = jax.random.PRNGKey(0)
    # Pendulum: 1000 steps (5x its time limit) with random torques, from random states
    pend = envs.make("pendulum")
    q0 = jax.vmap(pend.initial_q, (None, 0))(pend.params, jax.random.split(key, 8))
    acts = jax.random.uniform(key, (8, 1000), minval=-3, maxval=3)
    done = jax.jit(jax.vmap(lambda q, a: _rollout_done(pend, q, a)))(q0, acts)
    assert np.all(np.asarray(done) == 0.0)
    # MountainCar with no push never reaches the flag: no done, even past its 999 steps
    mc = envs.make("mountaincar")
    done = jax.jit(lambda q, a: _rollout_done(mc, q, a))(jnp.array([-0.5, 0.0]), jnp.zeros(1500))
    assert np.all(np.asarray(done) == 0.0)
    # ...and done is 1.0 exactly on the step that reaches the flag with velocity >= 0
    s = mc.reset_to(jnp.array([0.44, 0.02]))
    n = mc.step(s, jnp.array([1.0]))
    assert float(n.pipeline_state[0]) >= 0.45 and float(n.done) == 1.0
    np.testing.assert_allclose(float(n.reward), 100.0 - 0.1, rtol=1e-6)
    # past the flag but moving left: not done
    n = mc.step(mc.reset_to(jnp.array([0.5, -0.01])), jnp.array([0.0]))
    assert float(n.pipeline_state[0]) >= 0.45 and float(n.done) == 0.0


@pytest.mark.parametrize("name", CANONICAL)
def test_reset_to_round_trip(name):
    env = envs.make(name)
    qs = np.array([[0.3, -0.2], [-7.5, 8.0], [0.0, 0.0], [-1.2, 0.0], [0.45, 0.07]], np.float32)
    s = jax.vmap(env.reset_to)(jnp.asarray(qs))
    np.testing.assert_array_equal(np.asarray(s.pipeline_state), qs)
    if name.startswith("pendulum"):
        expect = np.stack([np.cos(qs[:, 0]), np.sin(qs[:, 0]), qs[:, 1]], 1)
        np.testing.assert_allclose(np.asarray(s.obs), expect, atol=1e-6)
    else:
        np.testing.assert_array_equal(np.asarray(s.obs), qs)
    assert np.all(np.asarray(s.reward) == 0) and np.all(np.asarray(s.done) == 0)
    # python lists and integer arrays become float32 states
    for q in ([1, 0], np.array([1, 0], np.int32)):
        one = env.reset_to(q)
        assert one.pipeline_state.dtype == jnp.float32
        np.testing.assert_array_equal(np.asarray(one.pipeline_state), [1.0, 0.0])
    # reset's state is reproduced by reset_to of its pipeline_state
    r = env.reset(jax.random.PRNGKey(5))
    again = env.reset_to(r.pipeline_state)
    np.testing.assert_array_equal(np.asarray(again.obs), np.asarray(r.obs))


@pytest.mark.parametrize("name", CANONICAL)
def test_reset_accepts_typed_and_legacy_keys(name):
    env = envs.make(name)
    typed = env.reset(jax.random.key(3))
    legacy = env.reset(jax.random.PRNGKey(3))
    # the default threefry implementation: the same key data, the same draw
    np.testing.assert_array_equal(np.asarray(typed.pipeline_state), np.asarray(legacy.pipeline_state))
    other = env.reset(jax.random.key(4))
    assert not np.array_equal(np.asarray(other.pipeline_state[0]), np.asarray(typed.pipeline_state[0]))
    # vmapped batches of both kinds, under jit
    reset = jax.jit(jax.vmap(env.reset))
    b_typed = reset(jax.random.split(jax.random.key(0), 64))
    b_legacy = reset(jax.random.split(jax.random.PRNGKey(0), 64))
    assert b_legacy.obs.shape == (64, env.observation_size)
    np.testing.assert_array_equal(np.asarray(b_typed.obs), np.asarray(b_legacy.obs))
    assert len(np.unique(np.asarray(b_typed.pipeline_state[:, 0]))) == 64


def test_registered_with_brax():
    import brax.envs
    envs.make(CANONICAL[0])   # loading the envs (at the first make or class) registers them
    for name in CANONICAL:
        env = brax.envs.get_environment(f"jaxmvd/{name}")
        assert type(env) is type(envs.make(name))


# --------------------------------------------------------------------------------------------
# brax's training wrappers
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CANONICAL)
def test_brax_training_wrap_truncates_counts_and_auto_resets(name):
    env = envs.make(name)
    L, B, T = 7, 16, 3 * 7 + 2
    wrapped = brax_training.wrap(env, episode_length=L)
    keys = jax.random.split(jax.random.PRNGKey(0), B)  # legacy (B, 2) uint32 keys
    actions = jax.random.uniform(jax.random.PRNGKey(1), (T, B, 1), minval=-1.5, maxval=1.5)

    def rollout(keys, actions):
        s0 = wrapped.reset(keys)

        def f(s, a):
            s = wrapped.step(s, a)
            return s, (s.info["steps"], s.info["truncation"], s.done, s.obs, s.reward)
        return s0, jax.lax.scan(f, s0, actions)[1]

    s0, (steps, trunc, done, obs, reward) = jax.jit(rollout)(keys, actions)
    steps, trunc, done, obs = map(np.asarray, (steps, trunc, done, obs))
    t = np.arange(1, T + 1)
    expect_steps = (t - 1) % L + 1
    np.testing.assert_array_equal(steps, np.broadcast_to(expect_steps[:, None], (T, B)))
    at_limit = (expect_steps == L)[:, None]
    np.testing.assert_array_equal(trunc, np.broadcast_to(at_limit, (T, B)).astype(np.float32))
    np.testing.assert_array_equal(done, trunc)  # nothing terminates within 7 steps here
    # auto reset: the step that truncates returns the episode's first observation
    first_obs = np.asarray(s0.obs)
    for k in np.nonzero(at_limit[:, 0])[0]:
        np.testing.assert_array_equal(obs[k], first_obs)

    # the same batch by hand: step from the first states, back to them every L steps
    def by_hand(q0, actions):
        def f(carry, a):
            q, k = carry
            n = jax.vmap(env.step)(jax.vmap(env.reset_to)(q), a)
            k = k + 1
            q_next = jnp.where(k % L == 0, q0, n.pipeline_state)
            return (q_next, k), (jax.vmap(env.reset_to)(q_next).obs, n.reward)
        return jax.lax.scan(f, (q0, 0), actions)[1]

    hand_obs, hand_reward = jax.jit(by_hand)(s0.pipeline_state, actions)
    np.testing.assert_allclose(obs, np.asarray(hand_obs), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(reward), np.asarray(hand_reward), rtol=1e-6, atol=1e-6)


def test_brax_training_wrap_mountaincar_termination_is_not_truncation():
    env = envs.make("mountaincar")
    wrapped = brax_training.wrap(env, episode_length=50)
    B = 8
    s0 = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), B))
    near_flag = jnp.tile(jnp.array([0.449, 0.05]), (B, 1))
    at_flag = jnp.arange(B) % 2 == 0
    s = s0.replace(pipeline_state=jnp.where(at_flag[:, None], near_flag, s0.pipeline_state))
    step = jax.jit(wrapped.step)
    s1 = step(s, jnp.ones((B, 1)))
    np.testing.assert_array_equal(np.asarray(s1.done), np.asarray(at_flag, np.float32))
    np.testing.assert_array_equal(np.asarray(s1.info["truncation"]), np.zeros(B))
    np.testing.assert_allclose(np.asarray(s1.reward)[np.asarray(at_flag)], 100.0 - 0.1, rtol=1e-6)
    # the terminated ones were reset to their first state; the others moved on
    np.testing.assert_array_equal(np.asarray(s1.obs)[np.asarray(at_flag)],
                                  np.asarray(s0.obs)[np.asarray(at_flag)])
    s2 = step(s1, jnp.zeros((B, 1)))
    np.testing.assert_array_equal(np.asarray(s2.info["steps"]), np.where(np.asarray(at_flag), 1, 2))
    np.testing.assert_array_equal(np.asarray(s2.done), np.zeros(B))


# --------------------------------------------------------------------------------------------
# jit, vmap (states and params), grad
# --------------------------------------------------------------------------------------------
def test_vmap_over_states_matches_sequential_and_numpy():
    env = envs.make("pendulum")
    rng = np.random.default_rng(0)
    n = 256
    q = np.stack([rng.uniform(-6, 6, n), rng.uniform(-9, 9, n)], 1).astype(np.float32)
    u = rng.uniform(-3, 3, n).astype(np.float32)

    def one(q, u):
        s = env.step(env.reset_to(q), u[None])
        return s.pipeline_state, s.reward

    vq, vr = jax.jit(jax.vmap(one))(jnp.asarray(q), jnp.asarray(u))
    sq, sr = jax.jit(lambda q, u: jax.lax.map(lambda x: one(*x), (q, u)))(jnp.asarray(q), jnp.asarray(u))
    np.testing.assert_allclose(np.asarray(vq), np.asarray(sq), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.asarray(vr), np.asarray(sr), rtol=1e-6, atol=1e-6)
    nq, nr = _numpy_pendulum_v1(q[:, 0].astype(np.float64), q[:, 1].astype(np.float64), u.astype(np.float64))
    np.testing.assert_allclose(np.asarray(vq), nq, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(vr), nr, rtol=1e-5, atol=1e-5)


def test_vmap_over_params():
    gs = np.array([0.0, 5.0, 9.81, 10.0, 20.0, 10.0], np.float32)
    ls = np.array([1.0, 0.5, 1.0, 2.0, 1.0, 1.0], np.float32)
    ms = np.array([1.0, 1.0, 0.3, 1.0, 2.0, 1.0], np.float32)
    max_torque = np.array([2.0, 2.0, 2.0, 2.0, 2.0, 0.5], np.float32)
    n = len(gs)
    params = envs.PendulumParams(max_speed=jnp.full(n, 8.0), max_torque=jnp.asarray(max_torque),
                                 dt=jnp.full(n, 0.05), g=jnp.asarray(gs), m=jnp.asarray(ms),
                                 l=jnp.asarray(ls))
    q = np.tile(np.array([[1.0, 0.5]], np.float32), (n, 1))
    u = np.full(n, 1.5, np.float32)
    states = jax.vmap(envs.make("pendulum").reset_to)(jnp.asarray(q))
    out = jax.jit(jax.vmap(lambda p, s, a: envs.Pendulum(p).step(s, a)))(params, states,
                                                                         jnp.asarray(u)[:, None])
    for i in range(n):
        nq, nr = _numpy_pendulum_v1(1.0, 0.5, 1.5, g=float(gs[i]), m=float(ms[i]), l=float(ls[i]),
                                    max_torque=float(max_torque[i]))
        np.testing.assert_allclose(np.asarray(out.pipeline_state[i]), nq, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(float(out.reward[i]), nr, rtol=1e-5, atol=1e-6)
    assert len(np.unique(np.asarray(out.pipeline_state[:, 1]))) == n

    # MountainCar over a batch of powers
    powers = jnp.array([0.0005, 0.0015, 0.003])
    default = envs.MountainCarParams()
    mp = envs.MountainCarParams(**{f.name: jnp.full(3, getattr(default, f.name))
                                   for f in dataclasses.fields(default)} | {"power": powers})
    mc = envs.make("mountaincar")
    s = jax.vmap(mc.reset_to)(jnp.tile(jnp.array([-0.5, 0.0]), (3, 1)))
    out = jax.vmap(lambda p, s, a: envs.MountainCar(p).step(s, a))(mp, s, jnp.ones((3, 1)))
    np.testing.assert_allclose(np.asarray(out.pipeline_state[:, 1]),
                               np.asarray(powers) - 0.0025 * np.cos(-1.5), rtol=1e-5)


def _grad_cases():
    rng = np.random.default_rng(3)
    n = 64
    q = np.stack([rng.uniform(-4, 4, n), rng.uniform(-8.5, 8.5, n)], 1).astype(np.float32)
    u = rng.uniform(-4, 4, n).astype(np.float32)
    u[:4] = [2.0, -2.0, 0.0, 2.5]  # at and beyond the clip
    q[:4, 1] = [7.99, -7.99, 8.0, 3.0]
    return q, u


def _action_derivatives(env, q, a):
    """d reward / d a and d obs' / d a of one step from each state q[i] with action a[i]."""
    def reward(q, a):
        return env.step(env.reset_to(q), a[None]).reward

    def next_obs(q, a):
        return env.step(env.reset_to(q), a[None]).obs

    q, a = jnp.asarray(q), jnp.asarray(a)
    dr = np.asarray(jax.jit(jax.vmap(jax.grad(reward, argnums=1)))(q, a))
    do = np.asarray(jax.jit(jax.vmap(jax.jacfwd(next_obs, argnums=1)))(q, a))
    return dr, do


@pytest.mark.parametrize("name", ["pendulum", "pendulum-v0"])
def test_pendulum_gradients_wrt_action(name):
    env = envs.make(name)
    q, u = _grad_cases()
    dr, do = _action_derivatives(env, q, u)
    assert np.all(np.isfinite(dr)) and np.all(np.isfinite(do))
    assert do.shape == (len(u), 3)

    # analytic derivatives away from the kinks (|u| = 2, |thdot'| = 8)
    q64, u64 = q.astype(np.float64), u.astype(np.float64)
    inside = np.abs(u64) < 2 - 1e-3
    unclipped = q64[:, 1] + (15 * np.sin(q64[:, 0]) + 3 * np.clip(u64, -2, 2)) * 0.05
    free = np.abs(unclipped) < 8 - 1e-3
    away = (np.abs(np.abs(u64) - 2) > 1e-3) & (np.abs(np.abs(unclipped) - 8) > 1e-3)
    np.testing.assert_allclose(dr[away], np.where(inside, -0.002 * u64, 0.0)[away], atol=1e-6)
    dthdot = np.where(inside & free, 0.15, 0.0)
    # v1 integrates the clipped velocity, v0 the unclipped one
    dth = 0.05 * (dthdot if name == "pendulum" else np.where(inside, 0.15, 0.0))
    newth = q64[:, 0] + 0.05 * (np.clip(unclipped, -8, 8) if name == "pendulum" else unclipped)
    expect = np.stack([-np.sin(newth) * dth, np.cos(newth) * dth, dthdot], 1)
    assert away.sum() > 40 and (away & ~free).sum() > 0 and (away & ~inside).sum() > 10
    np.testing.assert_allclose(do[away], expect[away], atol=1e-5)


def test_mountaincar_gradients_wrt_action():
    env = envs.make("mountaincar")
    rng = np.random.default_rng(4)
    n = 64
    q = np.stack([rng.uniform(-1.2, 0.6, n), rng.uniform(-0.07, 0.07, n)], 1).astype(np.float32)
    a = rng.uniform(-3, 3, n).astype(np.float32)
    q[0] = [-1.2, -0.05]  # the wall
    q[1] = [0.449, 0.01]  # the flag
    dr, do = _action_derivatives(env, q, a)
    assert np.all(np.isfinite(dr)) and np.all(np.isfinite(do))
    # the penalty is on the unclipped action: d/da (-0.1 a^2) = -0.2 a everywhere
    np.testing.assert_allclose(dr, -0.2 * a, rtol=1e-5, atol=1e-7)
    # d velocity'/da = power inside the action clip where no velocity/position clip binds
    v_next = q[:, 1] + np.clip(a, -1, 1) * 0.0015 - 0.0025 * np.cos(3 * q[:, 0])
    p_next = q[:, 0] + v_next
    interior = (np.abs(a) < 0.999) & (np.abs(v_next) < 0.0699) & (p_next > -1.199) & (p_next < 0.599)
    outside = np.abs(a) > 1.001
    assert interior.sum() > 10 and outside.sum() > 10
    np.testing.assert_allclose(do[interior], np.full((interior.sum(), 2), 0.0015), rtol=1e-5)
    np.testing.assert_array_equal(do[outside], 0.0)


# --------------------------------------------------------------------------------------------
# imports are silent
# --------------------------------------------------------------------------------------------
def test_imports_print_nothing_on_stdout():
    procs = {mod: subprocess.Popen([sys.executable, "-c", f"import {mod}"], cwd=ROOT,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for mod in ("envs", "jaxmvd")}
    for mod, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, f"import {mod} failed:\n{err}"
        assert out == "", f"import {mod} printed on stdout: {out!r}"
