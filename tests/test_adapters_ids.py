"""The gymnax ids an unknown `gymnax:` name lists (issue 27, item 8): only those the adapter
runs, continuous (Box) actions and vector observations; CartPole, MinAtar and the other
discrete ones, which `envs.make` then refuses, are left out."""
import contextlib
import io

import pytest

import envs
from envs import adapters

gymnax = pytest.importorskip("gymnax")


def test_listed_ids_are_exactly_the_ones_the_adapter_accepts():
    from gymnax.environments import spaces
    listed = adapters.gymnax_ids()
    expected = []
    for ident in gymnax.registered_envs:
        if ident == "MNISTBandit-bsuite":   # it downloads MNIST when built; discrete anyway
            continue
        with contextlib.redirect_stdout(io.StringIO()):
            env, params = gymnax.make(ident)
        obs = env.observation_space(params)
        if (isinstance(env.action_space(params), spaces.Box) and isinstance(obs, spaces.Box)
                and len(obs.shape) == 1):
            expected.append(ident)
    assert listed == expected
    assert {"Pendulum-v1", "MountainCarContinuous-v0", "Reacher-misc"} <= set(listed)
    for ident in listed:                           # each one builds
        assert envs.make(f"gymnax:{ident}").action_size >= 1


def test_unknown_id_lists_only_runnable_ids():
    with pytest.raises(ValueError) as err:
        envs.make("gymnax:Nope")
    text = str(err.value)
    assert "\n" not in text and "Reacher-misc" in text and "Pendulum-v1" in text
    for discrete in ("CartPole-v1", "Breakout-MinAtar", "MountainCar-v0,", "FrozenLake-misc"):
        assert discrete not in text, discrete
    # the listed ones are the ones make accepts; a discrete one is refused in one line
    with pytest.raises(ValueError, match="Discrete action space"):
        envs.make("gymnax:CartPole-v1")


def test_the_list_is_cached(monkeypatch):
    first = adapters.gymnax_ids()

    def no_build(*args, **kwargs):
        raise AssertionError("gymnax.make called again")

    monkeypatch.setattr(gymnax, "make", no_build)
    assert adapters.gymnax_ids() == first
