"""The benchmark's NumPy + gymnasium baseline (`benchmarks/reference_numpy.py`).

Its times are only worth comparing if it does the paper's updates and the same per-epoch work as
the trainer (probe, training episode, evaluation episode). Checked here: the first step's actor
and critic updates by hand against gymnasium and Appendix A's features, the parts of an epoch,
the switches that turn parts off, and one-line errors for bad arguments.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import reference_numpy as ref  # noqa: E402

PENDULUM_LOW = np.array([-1.0, -1.0, -8.0])
PENDULUM_HIGH = np.array([1.0, 1.0, 8.0])


def appendix_a(obs):
    """phi(s) for Pendulum: 15^3 normalised Gaussians on the full grid, float64."""
    z = 2.0 * (np.asarray(obs, np.float64) - PENDULUM_LOW) / (PENDULUM_HIGH - PENDULUM_LOW) - 1.0
    centres = ref.rbf_centres(3)
    sq = np.sum((centres - z) ** 2, axis=1)
    return np.exp(-sq / (2 * 0.1**2)) / (0.1 * math.sqrt(2 * math.pi))


@pytest.mark.parametrize("estimator", ["sf", "mvd"])
def test_first_step_updates_by_hand(estimator):
    """One epoch of one step from zero weights: the critic's TD(0) step and the actor's SF or MVD
    step (critic first, authors' code), redone here with gymnasium and the same random draws."""
    seed = 3
    out = ref.run("pendulum", estimator, epochs=1, episode_length=1, seed=seed,
                  evaluate=False, probe_samples=0)
    sigma = ref.SIGMA_START
    rng = np.random.default_rng(seed)
    eps = rng.standard_normal(1)[0]
    w = math.sqrt(2.0) * rng.weibull(2.0, 1)[0] if estimator == "mvd" else None
    env = gymnasium.make("Pendulum-v1").unwrapped
    obs0, _ = env.reset(seed=seed)
    s0 = env.state.copy()
    phi0 = appendix_a(obs0)
    a = sigma * eps                                   # mu = 0 with theta = 0
    _, r, _, _, _ = env.step(np.array([a]))
    delta = r                                         # V = 0; the last step bootstraps 0
    eta = ref.CRITIC_LR * delta * phi0
    if estimator == "sf":
        theta = ref.ACTOR_LR * delta * a / sigma**2 * phi0
    else:
        q = []
        for a_b in (sigma * w, -sigma * w):
            env.state = s0.copy()
            obs_b, r_b, _, _, _ = env.step(np.array([a_b]))
            q.append(r_b + ref.GAMMA * eta @ appendix_a(obs_b))
        theta = ref.ACTOR_LR * (q[0] - q[1]) * phi0
    np.testing.assert_allclose(out["eta"], eta, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(out["theta"], theta, rtol=1e-5, atol=1e-12)
    assert np.abs(out["theta"]).max() > 0


@pytest.mark.parametrize("env_name,estimator", [("pendulum", "mvd"), ("mountaincar", "sf")])
def test_epoch_has_probe_training_and_evaluation(env_name, estimator):
    out = ref.run(env_name, estimator, epochs=3, episode_length=15, seed=1)
    assert np.all(np.isfinite(out["returns"])) and np.all(np.isfinite(out["eval_returns"]))
    assert np.all(np.isfinite(out["grad_variance"])) and np.all(out["grad_variance"] >= 0)
    parts = out["part_wall_s"]
    assert all(parts[k] > 0 for k in ("probe", "train", "eval"))
    assert sum(parts.values()) <= out["wall_s"] + 1e-6
    assert out["train_s_per_epoch"] == pytest.approx(parts["train"] / 3)
    assert np.all(out["steps"] <= 15)


def test_parts_can_be_switched_off():
    out = ref.run("pendulum", "sf", epochs=2, episode_length=10, evaluate=False, probe_samples=0)
    assert np.all(np.isnan(out["eval_returns"])) and np.all(np.isnan(out["grad_variance"]))
    assert np.all(np.isfinite(out["returns"]))


def test_probe_does_not_change_training():
    """The probe steps the env from the episode's first state and must put it back there: the
    training episode's first step (same random draws, drawn before the probe's) is unchanged."""
    a = ref.run("pendulum", "mvd", epochs=1, episode_length=1, seed=5, evaluate=False,
                probe_samples=0)
    b = ref.run("pendulum", "mvd", epochs=1, episode_length=1, seed=5, evaluate=False,
                probe_samples=4)
    assert a["returns"][0] == pytest.approx(b["returns"][0], rel=1e-12)


@pytest.mark.parametrize("kwargs,match", [
    (dict(env_name="cartpole"), "env_name"),
    (dict(estimator="pathwise"), "estimator"),
    (dict(epochs=0), "epochs"),
    (dict(episode_length=0), "episode_length"),
    (dict(probe_samples=1), "probe_samples"),
    (dict(probe_samples=-2), "probe_samples"),
])
def test_bad_arguments(kwargs, match):
    args = dict(env_name="pendulum", estimator="sf", epochs=1) | kwargs
    with pytest.raises(ValueError, match=match):
        ref.run(**args)
