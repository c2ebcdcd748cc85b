"""Issue 17's tasks train from the library and the CLI: SF and MVD on lqr-1d and lqr-4x2 with
the linear policy, gymnax:Reacher-misc (2 actions) and brax:inverted_pendulum with MLPs. The
gymnax test is skipped without the 'envs' extra (gymnax); the brax one is marked slow (MJX
compiles for minutes on CPU) and skipped unless JAXMVD_SLOW=1."""
import json
import os

import jax
import numpy as np
import pytest

from jaxmvd import Config, train
from jaxmvd.run import main

MLP = dict(policy="mlp", critic="mlp", hidden=(16,), actor_optimizer="adam",
           critic_optimizer="adam", actor_lr=1e-3, critic_lr=1e-3)


def _run_cli(argv, capsys):
    from tests.test_cli import _main_in_process
    return _main_in_process(main, argv, capsys)


@pytest.mark.parametrize("env_name", ["lqr-1d", "lqr-4x2"])
def test_sf_and_mvd_train_on_the_lqrs_from_the_cli(env_name, tmp_path, capsys):
    folder = tmp_path / "out"
    code, out, err = _run_cli(["--env", env_name, "--estimator", "sf,mvd", "--policy", "linear",
                               "--critic", "linear", "--epochs", 3, "--seeds", 2, "--repeats", 1,
                               "--no-compile-cache", "--out", folder], capsys)
    assert code in (0, None), err
    summary = json.loads((folder / "summary.json").read_text())
    for kind in ("sf", "mvd"):
        assert summary[kind]["diverged_runs"] == []
        assert np.isfinite(summary[kind]["probe_cosine_median"])
    with np.load(folder / "results.npz") as z:
        assert z["mvd/grad_cosine"].shape == (2, 1, 3)
        assert np.all(np.isfinite(z["sf/returns"]))
    assert (folder / "gradient_truth.png").exists()


def test_rbf_on_an_lqr_is_a_one_line_usage_error(tmp_path, capsys):
    code, out, err = _run_cli(["--env", "lqr-1d", "--epochs", 2, "--out", tmp_path / "x"],
                              capsys)
    assert code == 2 and "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert "linear" in line and "mlp" in line, err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("kind", ["sf", "mvd"])
def test_gymnax_reacher_trains_with_mlps(kind):
    pytest.importorskip("gymnax")
    cfg = Config(env="gymnax:Reacher-misc", estimator=kind, epochs=2, num_seeds=1,
                 num_repeats=2, episode_length=20, **MLP)
    r = train(cfg, jax.random.key(0))
    assert not r.diverged and r.sigma.shape == (1, 2, 2, 2)      # 2 actions
    assert r.env_info["observation_low"] is None
    assert r.grad_variance_per_action.shape == (1, 2, 2, 2)
    assert r.probe_cosine is None and np.all(np.isfinite(r.grad_snr))


@pytest.mark.skipif(os.environ.get("JAXMVD_SLOW") != "1",
                    reason="brax/MJX compiles for minutes on CPU; JAXMVD_SLOW=1 runs it")
def test_brax_inverted_pendulum_trains_with_mlps():
    for kind in ("sf", "mvd"):
        cfg = Config(env="brax:inverted_pendulum", estimator=kind, epochs=2, num_seeds=1,
                     num_repeats=2, episode_length=20, **MLP)
        r = train(cfg, jax.random.key(0))
        assert not r.diverged and np.all(np.isfinite(r.returns))
