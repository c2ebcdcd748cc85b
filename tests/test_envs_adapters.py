"""The gymnax and brax adapters (envs/adapters.py): their step is the library's own step, with
no auto-reset, and what they say of themselves (bounds, sizes, time limit) is the library's.

gymnax is an optional extra (`pip install 'jaxmvd[envs]'`): its tests are skipped without it.
brax is a core dependency; its physics test compiles an MJX step (about 20 s on 2 cores)."""
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import Config, train

STEPS = 300


def random_actions(env, key, steps=STEPS):
    return jax.random.uniform(key, (steps, env.action_size), jnp.float32,
                              jnp.asarray(env.action_low), jnp.asarray(env.action_high))


def tree_equal(a, b):
    return all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


# ----------------------------------------------------------------------------------------------
# gymnax
# ----------------------------------------------------------------------------------------------
GYMNAX_IDS = ["Reacher-misc", "Pendulum-v1", "MountainCarContinuous-v0"]


@pytest.mark.parametrize("ident", GYMNAX_IDS)
def test_gymnax_step_is_gymnax_step_without_its_reset(ident):
    gymnax = pytest.importorskip("gymnax")
    env = envs.make(f"gymnax:{ident}")
    lib, params = env.env, env.params
    actions = random_actions(env, jax.random.key(1)).reshape((STEPS,) + env.action_shape)

    @jax.jit
    def run(key):
        def body(carry, a):
            state, (lib_state, lib_key) = carry
            # gymnax's own step from the adapter's state, with the key the adapter carries
            env_state, key_now = state.pipeline_state
            obs, _, reward, terminated, _, info = lib.step(key_now, env_state, a, params)
            nxt = env.step(state, a)
            # gymnax's auto-resetting loop on its own, from the same reset
            lib_obs_own, lib_state, *_ = lib.step(lib_key, lib_state, a, params)
            lib_key = jax.random.split(lib_key)[1]
            return (nxt, (lib_state, lib_key)), dict(own_obs=lib_obs_own,
                obs=nxt.obs, lib_obs=info["final_observation"], reward=nxt.reward,
                lib_reward=reward, done=nxt.done, lib_done=terminated,
                time=nxt.pipeline_state[0].time, lib_time=lib_state.time)
        state = env.reset(key)
        k_reset = jax.random.split(key)[0] if env.step_uses_key else key
        _, lib_state0 = lib.reset_env(k_reset, params)
        # the independent loop's keys: the adapter's stream (split(key)[1], then split each step)
        first = state.pipeline_state[1]
        _, out = jax.lax.scan(body, (state, (state.pipeline_state[0], first)), actions)
        return state.pipeline_state[0], lib_state0, out

    state0, lib_state0, out = run(jax.random.key(0))
    assert tree_equal(state0, lib_state0)   # the adapter's reset is gymnax's reset_env
    out = jax.tree.map(np.asarray, out)
    np.testing.assert_array_equal(out["obs"], out["lib_obs"])
    np.testing.assert_array_equal(out["reward"],
                                  out["lib_reward"].reshape(STEPS).astype(np.float32))
    np.testing.assert_array_equal(out["done"], out["lib_done"].reshape(STEPS).astype(np.float32))
    # no auto-reset: the adapter's clock runs on past the time limit, gymnax's own loop resets
    limit = env.max_episode_steps
    assert limit == params.max_steps_in_episode
    np.testing.assert_array_equal(out["time"], np.arange(1, STEPS + 1))
    if limit < STEPS:
        np.testing.assert_array_equal(out["lib_time"][:limit - 1], np.arange(1, limit))
        np.testing.assert_array_equal(out["own_obs"][:limit - 1], out["obs"][:limit - 1])
        assert out["lib_time"][limit - 1] == 0
        assert not np.array_equal(out["own_obs"][limit - 1], out["obs"][limit - 1])


@pytest.mark.parametrize("ident, reads_key, terminates", [
    ("Pendulum-v1", False, False), ("MountainCarContinuous-v0", False, True),
    ("PointRobot-misc", True, False)])
def test_gymnax_step_splits_its_key_where_step_env_reads_it(ident, reads_key, terminates):
    pytest.importorskip("gymnax")
    env = envs.make(f"gymnax:{ident}")
    assert env.step_uses_key is reads_key
    assert env.terminates_early is terminates   # step_env can report `terminated` at all
    state = env.reset(jax.random.key(0))
    key = state.pipeline_state[1]
    k_reset, k_first = jax.random.split(jax.random.key(0)) if reads_key else (
        jax.random.key(0),) * 2     # the reset's key: rng itself where no step reads one
    np.testing.assert_array_equal(jax.random.key_data(key), jax.random.key_data(k_first))
    np.testing.assert_array_equal(state.obs, env.env.reset_env(k_reset, env.params)[0])
    a = jnp.full(env.action_shape, 0.3, jnp.float32)
    nxt = jax.jit(env.step)(state, a)
    k_step, k_next = jax.random.split(key) if reads_key else (key, key)
    np.testing.assert_array_equal(jax.random.key_data(nxt.pipeline_state[1]),
                                  jax.random.key_data(k_next))
    obs, *_ = env.env.step_env(k_step, state.pipeline_state[0], a, env.params)
    np.testing.assert_array_equal(nxt.obs, obs)
    if not reads_key:  # another key: the same step (PointRobot reads it at its goal only)
        other = env.env.step_env(jax.random.PRNGKey(7), state.pipeline_state[0], a, env.params)
        assert tree_equal(other[:4], (obs,) + tuple(env.env.step_env(
            k_step, state.pipeline_state[0], a, env.params)[1:4]))


def test_gymnax_bounds_sizes_and_limits():
    gymnax = pytest.importorskip("gymnax")
    reacher = envs.make("gymnax:Reacher-misc")
    assert (reacher.observation_size, reacher.action_size, reacher.max_episode_steps) == (8, 2, 100)
    assert reacher.observation_low is None and reacher.observation_high is None  # unbounded
    np.testing.assert_array_equal(reacher.action_low, [-1, -1])
    pendulum = envs.make("gymnax:Pendulum-v1")
    lib, params = gymnax.make("Pendulum-v1")
    space = lib.observation_space(params)
    np.testing.assert_array_equal(pendulum.observation_low, np.broadcast_to(space.low, (3,)))
    np.testing.assert_array_equal(pendulum.observation_high, np.broadcast_to(space.high, (3,)))
    assert pendulum.max_episode_steps == 200
    assert envs.make("gymnax:Reacher-misc", max_steps_in_episode=50).max_episode_steps == 50
    assert envs.make("gymnax:Reacher-misc") == reacher
    assert hash(envs.make("gymnax:Reacher-misc")) == hash(reacher)


@pytest.mark.parametrize("name, params, message", [
    ("gymnax:Nope-v0", {}, "unknown gymnax env 'Nope-v0'; the gymnax envs with continuous "
                            "actions and vector observations: "),
    ("gymnax:CartPole-v1", {}, "gymnax:CartPole-v1 has a Discrete action space"),
    ("gymnax:Reacher-misc", dict(gravity=1.0), "unknown parameter 'gravity' for "
                                               "gymnax:Reacher-misc"),
])
def test_gymnax_bad_ids_are_one_line_errors(name, params, message):
    pytest.importorskip("gymnax")
    with pytest.raises(ValueError) as err:
        envs.make(name, **params)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_gymnax_missing_names_the_extra(monkeypatch):
    """With gymnax not importable (None in sys.modules makes `import gymnax` fail), a gymnax id
    is a one-line error naming the extra."""
    monkeypatch.setitem(sys.modules, "gymnax", None)
    with pytest.raises(ValueError) as err:
        envs.make("gymnax:Reacher-misc")
    assert str(err.value) == ("env 'gymnax:Reacher-misc' needs gymnax, an optional extra: "
                              "pip install 'jaxmvd[envs]'")


def test_gymnax_env_reaches_the_trainer():
    """gymnax's Pendulum-v1 declares finite bounds and one action: the RBF trainer trains it.
    Reacher has two actions and no bounds: it takes the general path, where the default rbf
    policy's one-line error says to use "linear" or "mlp", not a traceback."""
    pytest.importorskip("gymnax")
    # the run `test_cli_trains_a_gymnax_env` asks for (the CLI trains in chunks of one epoch
    # here): that test reuses this one's compiled program
    cfg = Config.paper("gymnax:Pendulum-v1", "sf", num_seeds=2, num_repeats=1, epochs=2,
                       rbf_per_dim=5)
    result = train(cfg, jax.random.key(0), chunk_epochs=1)
    assert result.returns.shape == (2, 1, 2) and np.all(np.isfinite(result.returns))
    assert result.env_info["episode_length"] == 200
    with pytest.raises(ValueError) as err:
        train(cfg.replace(env="gymnax:Reacher-misc"), jax.random.key(0))
    assert "needs finite observation bounds" in str(err.value) and "'linear' or 'mlp'" in \
        str(err.value) and "\n" not in str(err.value)


# ----------------------------------------------------------------------------------------------
# brax
# ----------------------------------------------------------------------------------------------
def test_brax_step_is_brax_step_without_reset():
    """300 steps of brax:inverted_pendulum against brax's own env as `brax.envs.create` builds
    it without auto-reset (its EpisodeWrapper): the same obs, reward and done at every step,
    through and past the pole's fall (done), which resets nothing."""
    from brax import envs as brax_envs
    env = envs.make("brax:inverted_pendulum")
    assert (env.observation_size, env.action_size, env.max_episode_steps) == (4, 1, 1000)
    assert env.observation_low is None and env.observation_high is None
    lib = brax_envs.create("inverted_pendulum", backend="mjx", episode_length=1000,
                           auto_reset=False)
    actions = random_actions(env, jax.random.key(1))

    @jax.jit
    def run(key):
        def body(carry, a):
            state, lib_state = carry
            nxt, lib_nxt = env.step(state, a), lib.step(lib_state, a)
            return (nxt, lib_nxt), (nxt.obs, lib_nxt.obs, nxt.reward, lib_nxt.reward,
                                    nxt.done, lib_nxt.done)
        state = env.reset(key)
        lib_state = lib.reset(jax.random.key_data(key))
        _, out = jax.lax.scan(body, (state, lib_state), actions)
        return state.obs, lib_state.obs, out

    obs0, lib_obs0, (obs, lib_obs, r, lib_r, done, lib_done) = jax.tree.map(
        np.asarray, run(jax.random.key(0)))
    np.testing.assert_array_equal(obs0, lib_obs0)
    np.testing.assert_array_equal(obs, lib_obs)
    np.testing.assert_array_equal(r, np.broadcast_to(lib_r, r.shape).astype(np.float32))
    np.testing.assert_array_equal(done, lib_done.astype(np.float32))
    assert done.any()                      # random torques drop the pole ...
    first = int(np.argmax(done))
    assert np.abs(obs[first + 1:, 1]).max() > 0.2   # ... and it stays where it fell: no reset


@pytest.mark.parametrize("name, params, message", [
    ("brax:nope", {}, "unknown brax env 'nope'; brax.envs registers: "),
    ("brax:inverted_pendulum", dict(backend="nope"), "backend should be in"),
    ("brax:inverted_pendulum", dict(max_episode_steps=0), "max_episode_steps=0 must be"),
])
def test_brax_bad_ids_are_one_line_errors(name, params, message):
    with pytest.raises(ValueError) as err:
        envs.make(name, **params)
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("name", ["cartpole", "gymnax:", "brax:", "gym:Pendulum-v1"])
def test_unknown_ids_fail_validation(name):
    with pytest.raises(ValueError) as err:
        Config(env=name).validate()
    text = str(err.value)
    assert f"unknown env {name!r}" in text and "gymnax:ID / brax:ID" in text
    assert "jaxmvd[envs]" in text and "\n" not in text


def test_adapter_ids_pass_validation():
    for name in ("gymnax:Reacher-misc", "brax:inverted_pendulum", "lqr-4x2"):
        Config(env=name).validate()


# ----------------------------------------------------------------------------------------------
# The command line: --env takes the new ids and hands them to the trainer
# ----------------------------------------------------------------------------------------------
def cli(module, *args, capsys):
    """(exit status, stdout, stderr) of `python -m module args`, its main called in-process."""
    from tests.test_cli import _main_in_process
    main = __import__(module, fromlist=["main"]).main
    return _main_in_process(main, args, capsys)


@pytest.mark.parametrize("args, message", [
    (("jaxmvd.run", "--env", "brax:inverted_pendulum", "--estimator", "sf"),
     "env BraxEnv has no observation_low/observation_high"),
    (("jaxmvd.grid", "--env", "lqr-4x2,pendulum", "--estimator", "mvd"),
     "policy='rbf' needs finite observation bounds (observation_low/observation_high), which "
     "this env has not: use 'linear' or 'mlp' (sweep point env='lqr-4x2'"),
    (("jaxmvd.run", "--env", "gym:Pendulum-v1"), "unknown env 'gym:Pendulum-v1'; allowed: "),
])
def test_cli_env_ids_reach_the_trainer(args, message, tmp_path, capsys, monkeypatch):
    """The id is parsed, the env made and the trainer's own check reached: its one-line usage
    error (exit 2) names what the rbf policy lacks, not a traceback."""
    monkeypatch.chdir(tmp_path)
    code, out, err = cli(*args, "--no-compile-cache", capsys=capsys)
    assert code == 2 and out == "", (code, out, err)
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in err, err
    assert list(tmp_path.iterdir()) == []


def test_cli_trains_a_gymnax_env(tmp_path, capsys, monkeypatch):
    pytest.importorskip("gymnax")
    monkeypatch.chdir(tmp_path)
    code, out, err = cli("jaxmvd.run", "--env", "gymnax:Pendulum-v1", "--estimator", "sf",
                         "--seeds", "2", "--repeats", "1", "--epochs", "2", "--rbf-per-dim", "5",
                         "--no-compile-cache",
                         "--out", str(tmp_path / "run"), capsys=capsys)
    assert code == 0, err
    assert "gymnax:Pendulum-v1" in out
    assert (tmp_path / "run" / "results.npz").exists()
