"""grad_variance_samples=0 turns the per-epoch variance probe off (issue 26): on the fast path,
the general path and a2c its Result arrays are None and left out of the folder, the summary
and the figures say so, training is what it is with the probe on (the probe updates nothing
and draws from its own key), the compiled epoch is smaller, and 1 or a negative count is
refused in one line."""
from __future__ import annotations

import json
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxmvd import algorithms, train
from jaxmvd.config import Config
from jaxmvd.output import write_run
from jaxmvd.result import PROBE_OFF_NOTE, VARIANCE_FIELDS

CONFIGS = {
    # the factorised fast path, sigma learned (so sigma_grad_variance would be given)
    "fast": Config(num_seeds=2, num_repeats=1, epochs=2, episode_length=5, rbf_per_dim=3,
                   sigma_schedule="learn"),
    # the general path on an env with an exact gradient: the truth probe stays
    "general": Config.lqr("lqr-1d", "mvd", num_seeds=2, epochs=2, truth_samples=2),
    "a2c": Config.a2c("pendulum", "mvd", num_seeds=2, epochs=2, num_envs=2, rollout_length=4,
                      episode_length=8, hidden=(4,)),
}
# where the probe-on run is trained too (each compile costs; the cheapest path's)
COMPARED = ("a2c",)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_probe_off_gives_none_arrays_the_same_training_and_a_folder_without_them(name, tmp_path):
    on_cfg = CONFIGS[name]
    off_cfg = on_cfg.replace(grad_variance_samples=0)
    assert algorithms.runner_class(on_cfg, envs.make(on_cfg.env)).__name__ == {
        "fast": "FastAC", "general": "GeneralAC", "a2c": "A2C"}[name]
    off = train(off_cfg, 0)
    for field in VARIANCE_FIELDS:
        assert getattr(off, field) is None, field
    assert np.all(np.isfinite(off.returns))
    if name == "general":   # the truth probe is another, and stays
        assert off.probe_cosine is not None and off.probe_cosine.shape == off.returns.shape
    if name in COMPARED:
        on = train(on_cfg, 0)
        assert on.grad_variance is not None and on.grad_snr is not None
        assert "variance_probe" not in on.summary()
        # the probe draws from its own key and updates nothing: training is the same without
        # it (up to float rounding: XLA fuses the smaller program differently)
        for field in ("returns", "eval_returns", "sigma", "actor_weights", "critic_weights"):
            np.testing.assert_allclose(getattr(off, field), getattr(on, field), rtol=1e-5,
                                       atol=1e-6, err_msg=field)

    summary = off.summary()
    assert summary["variance_probe"] == "off" and PROBE_OFF_NOTE in summary["notes"]
    assert "grad_variance_median" not in summary and "grad_snr_median" not in summary
    if off_cfg.sigma_schedule == "learn":   # the learned sigma is still summarised
        assert np.isfinite(summary["sigma_last_epoch_mean"])

    write_run(tmp_path / "run", [off], seed=0)
    with np.load(tmp_path / "run" / "results.npz") as data:
        assert not set(VARIANCE_FIELDS) & set(data.files), data.files
        np.testing.assert_array_equal(data["returns"], off.returns)
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["variance_probe"] == "off"
    drawn = {p.name for p in (tmp_path / "run").iterdir()}
    assert "returns.png" in drawn and not {"grad_variance.png", "grad_snr.png",
                                           "sigma_grad_variance.png"} & drawn, drawn


def test_variance_figure_of_a_probe_off_result_says_so(tmp_path):
    from jaxmvd import plots
    import matplotlib.pyplot as plt

    off = train(CONFIGS["fast"].replace(grad_variance_samples=0), 0)   # compiled above
    fig, ax = plt.subplots()
    with warnings.catch_warnings():   # no legend of no lines (matplotlib's "No artists")
        warnings.simplefilter("error")
        plots.draw_log_variance([off], ax, "grad_variance")
    assert ax.get_legend() is None
    texts = [t.get_text() for t in ax.texts]
    assert any("grad_variance_samples=0" in t for t in texts), texts
    assert any("not drawn" in t for t in texts), texts
    plt.close(fig)


def _epoch_hlo_lines(cfg) -> int:
    """Lines of the lowered HLO of one jitted epoch of one run."""
    env = envs.make(cfg.env)
    runner = algorithms.make_runner(cfg, env)
    keys = jax.random.split(jax.random.key(0), 1)
    log_sigma = jnp.full((1,), jnp.log(cfg.sigma_init), jnp.float32)
    carry = jax.tree.map(lambda x: x[0], runner.initial_carry(cfg, log_sigma, keys))
    lowered = jax.jit(lambda c: runner.epoch(cfg, keys[0], c, 0)).lower(carry)
    return len(lowered.as_text().splitlines())


@pytest.mark.parametrize("name", list(CONFIGS))
def test_probe_off_compiles_a_smaller_epoch(name):
    cfg = CONFIGS[name]
    assert _epoch_hlo_lines(cfg.replace(grad_variance_samples=0)) < _epoch_hlo_lines(cfg)


@pytest.mark.parametrize("n", [1, -1, True])
def test_one_or_a_negative_count_is_refused_in_one_line(n):
    with pytest.raises(ValueError) as info:
        Config(grad_variance_samples=n).validate()
    message = str(info.value)
    assert "\n" not in message and f"grad_variance_samples={n!r}" in message
    assert "0 (no variance probe)" in message and ">= 2" in message
