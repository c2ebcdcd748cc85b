"""An algorithm defined outside jaxmvd/ (tests/reinforce_algorithm.py: REINFORCE with the
estimator slot), registered through the public registry, trains through `jaxmvd.train` and
`jaxmvd.sweep` like the built-in ones."""
from __future__ import annotations

import os
import sys

import chex
import jax
import numpy as np
import pytest

import jaxmvd
from jaxmvd import Config, algorithms, sweep, train

sys.path.insert(0, os.path.dirname(__file__))
import reinforce_algorithm  # noqa: E402

reinforce_algorithm.register()
CFG = Config(env="pendulum", algorithm="reinforce", estimator="sf", policy="linear",
             critic="linear", num_seeds=2, num_repeats=1, epochs=3, episode_length=20,
             grad_variance_samples=4, actor_lr=1e-3, critic_lr=0.1)


def test_registered_by_its_public_name():
    assert "reinforce" in algorithms.names()
    assert algorithms.names()[:2] == ("ac", "a2c")
    assert algorithms.get("reinforce") is reinforce_algorithm.Reinforce
    assert jaxmvd.register_algorithm is algorithms.register
    assert issubclass(reinforce_algorithm.Reinforce, jaxmvd.Runner)


def test_train_shapes_finite_and_deterministic():
    a = train(CFG, jax.random.key(0))
    b = train(CFG, jax.random.key(0))
    chex.assert_shape([a.returns, a.eval_returns, a.grad_variance, a.sigma], (2, 1, 3))
    chex.assert_shape(a.actor_weights, (2, 1, 4))       # linear policy: 3 obs weights + bias
    chex.assert_shape(a.critic_weights, (2, 1, 1))      # the running-mean baseline
    chex.assert_tree_all_finite([a.returns, a.eval_returns, a.grad_variance, a.actor_weights])
    assert not a.diverged and a.env_steps is None and a.grad_variance_per_action is None
    assert a.env_info["num_features"] == 4
    for name in ("returns", "eval_returns", "grad_variance", "actor_weights", "critic_weights"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    # the two seeds are different runs, and learning moved the weights off their zero start
    assert not np.array_equal(a.returns[0], a.returns[1])
    assert np.any(a.actor_weights != 0)
    # the baseline is the running mean b <- b + critic_lr (G - b) of the episode returns
    b_ref = np.zeros(2)
    for i in range(3):
        b_ref = b_ref + 0.1 * (a.returns[:, 0, i].astype(np.float64) - b_ref)
    np.testing.assert_allclose(a.critic_weights[:, 0, 0], b_ref, rtol=1e-5)


def test_zero_learning_rate_keeps_the_policy_at_zero():
    r = train(CFG.replace(actor_lr=0.0), jax.random.key(1))
    np.testing.assert_array_equal(r.actor_weights, 0.0)
    # the mean action of a zero linear policy is 0: every epoch's evaluation is the same episode
    # up to the reset's key, which differs per epoch; the sampled episodes differ from it
    assert np.all(np.isfinite(r.eval_returns))


def test_sweep_over_a_leaf_is_one_computation_and_equals_train():
    g = sweep(CFG, jax.random.key(0), actor_lr=[1e-3, 3e-3])
    assert g.timings["computations"] == 1
    chex.assert_shape(g.returns, (2, 2, 1, 3))
    for lr in (1e-3, 3e-3):
        one = train(CFG.replace(actor_lr=lr), jax.random.key(0))
        point = g.point(actor_lr=lr)
        np.testing.assert_array_equal(point.returns, one.returns)
        np.testing.assert_array_equal(point.actor_weights, one.actor_weights)


def test_its_own_validation_and_the_other_algorithms_fields():
    with pytest.raises(ValueError, match="estimator='mvd' values other actions"):
        CFG.replace(estimator="mvd").validate()
    with pytest.raises(ValueError, match="num_envs=4 applies to algorithm='a2c' only"):
        CFG.replace(num_envs=4).validate()
    with pytest.raises(ValueError, match="algorithm='nope' is unknown; allowed: ac, a2c"):
        CFG.replace(algorithm="nope").validate()


def test_the_command_line_trains_it(tmp_path, capsys):
    """The CLI leg: `python -m jaxmvd.run --algorithm reinforce` (in-process, since the
    registration lives in this process) offers and trains it, and writes the whole folder."""
    from jaxmvd import run
    from jaxmvd.output import load_results
    out = tmp_path / "out"
    status = run.main(["--preset", "none", "--algorithm", "reinforce", "--env", "pendulum",
                       "--estimator", "sf", "--policy", "linear", "--critic", "linear",
                       "--seeds", "2", "--repeats", "1", "--epochs", "3",
                       "--episode-length", "20", "--grad-variance-samples", "4",
                       "--actor-lr", "1e-3", "--critic-lr", "0.1", "--no-compile-cache",
                       "--out", str(out)])
    printed = capsys.readouterr().out
    assert status == 0 and "pendulum" in printed and str(out) in printed
    written = load_results(out)["sf"]
    np.testing.assert_array_equal(written["returns"], train(CFG, jax.random.key(0)).returns)
