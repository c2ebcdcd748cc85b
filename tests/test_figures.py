"""The figures' honesty (issue 27, items 3, 5 and 6): an interval wider than the axis is cut at
it with a triangle and its value, not drawn as a full-height line; runs left out of a mean are
said; the gradient-truth figure has integer epoch ticks and says why a line starts late."""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import envs  # noqa: E402,F401
from jaxmvd import Config, Result, plots  # noqa: E402


def _fake(env="pendulum", estimator="mvd", *, seeds=3, repeats=2, epochs=60, returns=None,
          seed=0, diverged=None, **overrides):
    rng = np.random.default_rng(seed)
    cfg = Config.paper(env, estimator, num_seeds=seeds, num_repeats=repeats, epochs=epochs,
                       rbf_per_dim=5, **overrides)
    shape = (seeds, repeats, epochs)
    if returns is None:
        returns = np.linspace(-1000, -200, epochs) + 20 * rng.standard_normal(shape)
    returns = np.broadcast_to(returns, shape).astype(float).copy()
    div = -np.ones((seeds, repeats), int) if diverged is None else np.asarray(diverged)
    return Result(config=cfg, returns=returns, eval_returns=returns,
                  grad_variance=10.0 ** (0.3 * rng.standard_normal(shape)),
                  actor_weights=np.zeros((seeds, repeats, 125)),
                  critic_weights=np.zeros((seeds, repeats, 125)), diverged_epoch=div,
                  sigma=np.broadcast_to(np.linspace(0.5, 0.1, epochs), shape),
                  timings=dict(compile_seconds=1.0, run_seconds=2.0, cpu_seconds=3.0),
                  env_info=dict(name="PendulumV0", episode_length=200))


@pytest.fixture
def figure(monkeypatch):
    """The figure a plots function saved (`save` is made to keep it open, where each drawing
    module of jaxmvd.plots calls it)."""
    kept = {}

    def keep(fig, path):
        fig.tight_layout()
        fig.canvas.draw()
        kept["fig"] = fig

    for module in (plots, plots.curves, plots.variance, plots.sensitivity):
        monkeypatch.setattr(module, "save", keep)
    yield kept
    if "fig" in kept:
        plots.plt.close(kept["fig"])


def _drawn_y(ax):
    """Every y value of the axes' data-coordinate lines, line collections and fills."""
    from matplotlib.collections import LineCollection, PolyCollection
    ys = []
    for line in ax.get_lines():
        if line.get_transform() == ax.transData:
            ys.append(np.asarray(line.get_ydata(), float))
    for coll in ax.collections:
        if isinstance(coll, LineCollection):
            ys += [np.asarray(seg)[:, 1] for seg in coll.get_segments()]
        elif isinstance(coll, PolyCollection):
            ys += [np.asarray(p.vertices)[:, 1] for p in coll.get_paths()]
    ys = np.concatenate(ys) if ys else np.array([])
    return ys[np.isfinite(ys)]


def _texts(ax):
    return [t.get_text() for t in ax.texts]


def _triangles(ax):
    return [ln for ln in ax.get_lines() if ln.get_marker() in ("^", "v")]


def test_clipped_errorbar_stays_inside_and_marks_what_it_cut():
    fig, ax = plots.plt.subplots()
    # a bar far wider than the axis, a bar cut above only, a point below the axis, a normal bar
    # and a point below the axis whose bar reaches past the top
    inside = plots.draw_clipped_errorbar(ax, [0, 1, 2, 3, 4], [0.0, 0.5, -40.0, 0.2, -5.0],
                                         [2980.0, 1.0, 0.1, 0.1, 10.0], -1.0, 1.0, color="C0")
    assert inside.tolist() == [True, True, False, True, False]
    assert ax.get_ylim() == (-1.0, 1.0)
    ys = _drawn_y(ax)
    assert ys.size and ys.min() >= -1.0 and ys.max() <= 1.0, ys
    texts = _texts(ax)
    assert texts.count("±2.98e+03") == 2 and "±1" in texts and "-40" in texts, texts
    assert "-5" in texts and "±10" in texts, texts
    ups = [ln for ln in _triangles(ax) if ln.get_marker() == "^"]
    downs = [ln for ln in _triangles(ax) if ln.get_marker() == "v"]
    assert sorted(float(ln.get_xdata()[0]) for ln in ups) == [0, 1, 4]
    assert sorted(float(ln.get_xdata()[0]) for ln in downs) == [0, 2, 4]
    assert all(ln.get_ydata()[0] == 1.0 for ln in ups)
    assert all(ln.get_ydata()[0] == -1.0 for ln in downs)
    plots.plt.close(fig)


def test_returns_band_wider_than_the_axis_is_cut_and_marked(figure):
    """Two seeds far apart at epochs 20-25 of otherwise agreeing ones: the t band there leaves
    the axis (set from the lines and the typical band) and is cut at it with its value."""
    epochs = 60
    base = np.broadcast_to(np.linspace(-1000, -200, epochs), (2, 1, epochs)).copy()
    base[0, 0, 20:26] += 500.0
    base[1, 0, 20:26] -= 500.0
    res = _fake(seeds=2, repeats=1, returns=base)
    plots.plot_returns([res], "unused.png", window=1)
    ax = figure["fig"].axes[0]
    lo, hi = ax.get_ylim()
    ys = _drawn_y(ax)
    assert ys.min() >= lo - 1e-9 and ys.max() <= hi + 1e-9
    mean, half = plots.mean_ci_per_epoch(res.returns, res.diverged_epoch < 0)
    assert np.nanmax(mean + half) > hi     # the band does leave the axis
    assert f"{np.nanmax(mean + half):.3g}" in _texts(ax)
    assert {ln.get_marker() for ln in _triangles(ax)} == {"^", "v"}
    assert "band beyond every run's return" in ax.get_legend().get_title().get_text()


def test_sensitivity_bars_stay_inside_the_axis(figure):
    from jaxmvd.sweeps import assemble
    lrs = (3e-5, 1e-4, 3e-4, 1e-3)
    results = {}
    for i, lr in enumerate(lrs):
        r = _fake(estimator="sf", actor_lr=lr, seed=i, seeds=2, repeats=1, epochs=120)
        if i == 1:   # two seeds far apart: a CI of thousands on a reward range of hundreds
            r.returns[0] += 3000.0
        results[(0, i)] = r
    cfg = results[(0, 0)].config
    grid = assemble(cfg, {"estimator": ("sf",), "actor_lr": lrs}, (1, 4), results,
                     dict(compile_seconds=0, run_seconds=0, cpu_seconds=0))
    plots.plot_sensitivity(grid, "unused.png")
    ax = figure["fig"].axes[0]
    lo, hi = ax.get_ylim()
    ys = _drawn_y(ax)
    assert ys.min() >= lo - 1e-9 and ys.max() <= hi + 1e-9, (ys.min(), ys.max(), lo, hi)
    assert _triangles(ax) and any(t.startswith("±") or t[0].isdigit() or t[0] == "-"
                                  for t in _texts(ax))


def test_diverged_runs_are_said_on_the_figures(figure):
    healthy = _fake(estimator="sf", seed=1)
    div = -np.ones((3, 2), int)
    div[1, 0] = 17
    broken = _fake(estimator="mvd", diverged=div)
    plots.plot_returns([healthy, broken], "unused.png")
    caption = figure["fig"].axes[0].get_legend().get_title().get_text()
    assert "MVD: 1 of 6 runs left out (diverged)" in caption
    assert "SF:" not in caption
    plots.plot_grad_variance([healthy, broken], "unused.png")
    assert "MVD: 1 of 6 runs left out (diverged)" in \
        figure["fig"].axes[0].get_legend().get_title().get_text()


def test_no_note_without_diverged_runs(figure):
    plots.plot_returns([_fake(estimator="sf")], "unused.png")
    assert "left out" not in figure["fig"].axes[0].get_legend().get_title().get_text()


def _truth(res, cosine):
    e = res.config.epochs
    shape = res.returns.shape
    return dataclasses.replace(res, probe_cosine=np.broadcast_to(cosine, shape).copy(),
                               grad_cosine=np.broadcast_to(cosine, shape).copy(),
                               grad_snr_norm=np.broadcast_to(np.linspace(0.5, 2, e), shape))


def test_gradient_truth_has_integer_ticks_subtitle_and_says_why_a_line_starts_late(figure):
    epochs = 10
    cos = np.linspace(0.2, 0.9, epochs)
    mvd_cos = cos.copy()
    mvd_cos[0] = np.nan   # MVD's epoch 1: V = 0 and mu = 0 give Q+ - Q- = 0 exactly
    sf = _truth(_fake("lqr-1d", "sf", epochs=epochs, policy="linear"), cos)
    mvd = _truth(_fake("lqr-1d", "mvd", epochs=epochs, policy="linear", seed=1), mvd_cos)
    plots.plot_gradient_truth([sf, mvd], "unused.png")
    fig = figure["fig"]
    left, right = fig.axes[:2]
    for ax in (left, right):
        ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
        assert ticks and all(float(t).is_integer() for t in ticks), ticks
    assert plots.runs_text(sf.config) in left.get_title()
    caption = left.get_legend().get_title().get_text()
    assert "band: its 95% CI over seeds" in caption
    assert "zero direction" in caption and "MVD probe mean: epoch 1" in caption
    assert "SF probe mean" not in caption
    renderer = fig.canvas.get_renderer()
    assert left.get_legend().get_window_extent(renderer).y1 <= \
        left.get_window_extent(renderer).y0       # the legend covers no data


def test_reward_against_cpu_cuts_a_bar_wider_than_the_axis(figure):
    """The study's reward-vs-CPU points: one cell's two seeds thousands apart; its bar stops at
    the axis under a triangle with its half-width, the others keep their caps."""
    from jaxmvd import study
    sf, mvd = _fake(estimator="sf", seeds=2, repeats=1), _fake(seed=1, seeds=2, repeats=1)
    switch = dataclasses.replace(sf, config=sf.config.replace(switch_estimator="mvd",
                                                              switch_epoch=30))
    wild = dataclasses.replace(mvd, returns=mvd.returns.copy())
    wild.returns[0] += 5000.0
    study.plot_reward_vs_cpu({"pendulum": [sf, switch, wild, mvd]}, "unused.png")
    ax = figure["fig"].axes[0]
    lo, hi = ax.get_ylim()
    ys = _drawn_y(ax)
    assert ys.min() >= lo - 1e-9 and ys.max() <= hi + 1e-9
    assert any(t.startswith("±") for t in _texts(ax)) and _triangles(ax)
    assert len(ax.get_legend().get_texts()) == 4
    assert all(len(ln.get_xdata()) <= 1 for ln in ax.get_lines())   # no configurations joined


def test_snr_figure_draws_the_zero_mean_level(figure):
    """grad_snr.png: a dotted line at what a zero-mean estimator reads with N draws (the
    geometric mean over runs of |mean| / std, ~0.18 at N = 10), checked against an independent
    draw of that statistic, so that an SNR at the noise floor is not read as a signal."""
    res = _fake(grad_variance_samples=10)
    res = dataclasses.replace(res, grad_snr=np.full(res.returns.shape, 0.3))
    plots.plot_grad_snr([res], "unused.png")
    ax = figure["fig"].axes[0]
    floors = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"]
    assert len(floors) == 1
    rng = np.random.default_rng(123)
    x = rng.standard_normal((40000, 10))
    expected = np.exp(np.mean(np.log(np.abs(x.mean(1)) / x.std(1, ddof=1))))
    assert abs(floors[0].get_ydata()[0] - expected) < 0.04 * expected   # two Monte Carlo draws
    labels = ax.get_legend_handles_labels()[1]
    assert any("zero-mean" in t and "N = 10" in t for t in labels), labels
