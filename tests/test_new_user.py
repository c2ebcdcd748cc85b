"""Sweeps and plots as a new user meets them (issue 20): comma lists of every flag, one CSV
header for points with different fields, every grid point checked on its own, one preset = one
config on every command, the memory error in the flags' words (and --max-memory), the sweep's
progress and env= argument, and figures that do not mislead (the per-epoch mean with its band,
log axes from the bulk, legends off the curves, readable ticks, no line joining unrelated
configurations)."""
from __future__ import annotations

import csv
import dataclasses
import io
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import envs  # noqa: E402,F401  (first: it silences the line mujoco prints when brax is imported)
from jaxmvd import Config, Result, plots  # noqa: E402
from jaxmvd import sweeps  # noqa: E402

TINY = ["--seeds", "2", "--repeats", "1", "--epochs", "3", "--rbf-per-dim", "3",
        "--episode-length", "10", "--no-compile-cache"]


def _main(module, argv, capsys):
    """(exit status, stdout, stderr) of `python -m jaxmvd.<module> argv`, called in-process."""
    from tests.test_cli import _main_in_process
    return _main_in_process(__import__(f"jaxmvd.{module}", fromlist=["main"]).main, argv, capsys)


def _one_line_usage(code, out, err, flag):
    lines = err.strip().splitlines()
    assert code == 2 and out == "", (code, out, err)
    assert len(lines) == 1 and f"argument {flag}:" in lines[0], err
    return lines[0]


def _fake(env="pendulum", estimator="mvd", *, seeds=4, repeats=2, epochs=500, returns=None,
          log_variance=None, seed=0, **overrides):
    rng = np.random.default_rng(seed)
    cfg = Config.paper(env, estimator, num_seeds=seeds, num_repeats=repeats, epochs=epochs,
                       rbf_per_dim=5, **overrides)
    shape = (seeds, repeats, epochs)
    if returns is None:
        returns = np.linspace(-1000, -200, epochs) + 20 * rng.standard_normal(shape)
    returns = np.broadcast_to(returns, shape).astype(float)
    if log_variance is None:
        log_variance = 0.3 * rng.standard_normal(shape)
    variance = 10.0 ** np.broadcast_to(log_variance, shape)
    sigma = np.broadcast_to(np.linspace(0.5, 0.1, epochs), shape)
    return Result(config=cfg, returns=returns, eval_returns=returns, grad_variance=variance,
                  actor_weights=np.zeros((seeds, repeats, 125)),
                  critic_weights=np.zeros((seeds, repeats, 125)),
                  diverged_epoch=-np.ones((seeds, repeats), int), sigma=sigma,
                  timings=dict(compile_seconds=1.0, run_seconds=2.0, cpu_seconds=3.0 + seed),
                  env_info=dict(name="PendulumV0", episode_length=200))


@pytest.fixture
def figure(monkeypatch):
    """The figure a plots function saved (plots.save is made to keep it open)."""
    kept = {}

    def keep(fig, path):
        fig.tight_layout()
        fig.canvas.draw()
        kept["fig"] = fig

    for module in (plots, plots.curves, plots.variance, plots.sensitivity):  # where it is called
        monkeypatch.setattr(module, "save", keep)
    yield kept
    if "fig" in kept:
        plots.plt.close(kept["fig"])


# ----------------------------------------------------------------------------------------------
# 1-3. python -m jaxmvd.grid with non-numeric comma lists, points with different fields, every
# point checked on its own
# ----------------------------------------------------------------------------------------------
def test_sweep_takes_comma_lists_of_every_flag_and_writes_one_csv(tmp_path, capsys, monkeypatch):
    """--switch-estimator none,mvd and --sigma-schedule std,learn: the points have different
    summary fields (a learned sigma's sigma_*), which share one CSV header; the point with no
    switch keeps the --switch-epoch of the other (an axis wins, every point is valid)."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "grid"
    code, stdout, err = _main("grid", ["--estimator", "sf", "--switch-estimator", "none,mvd",
                                        "--switch-epoch", "2", "--sigma-schedule", "std,learn",
                                        *TINY, "--out", out], capsys)
    assert code == 0, err
    assert "Traceback" not in err
    assert "sweep: 4 points (sigma_schedule 2 x switch_estimator 2)" in err   # Config's order
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert [(r["sigma_schedule"], r["switch_estimator"]) for r in rows] == [
        ("std", ""), ("std", "mvd"), ("learn", ""), ("learn", "mvd")]
    assert [r["estimator"] for r in rows] == ["sf", "sf>mvd@2", "sf", "sf>mvd@2"]
    learned = [r for r in rows if r["sigma_schedule"] == "learn"]
    assert all(float(r["sigma_last_epoch_ci95"]) >= 0 for r in learned)
    assert all(r["sigma_last_epoch_ci95"] == "" for r in rows if r["sigma_schedule"] == "std")
    assert len(stdout.splitlines()) == 6, stdout


@pytest.mark.parametrize("argv", [
    ["--estimator", "mvd", "--probe", "frozen,mixed"],
    ["--estimator", "mvd", "--mvd-branch-state", "current,next"],
    ["--estimator", "mvd", "--mvd-branch-state", "next"],
    ["--estimator", "sf", "--switch-estimator", "mvd", "--switch-epoch", "2"],
    ["--estimator", "sf,mvd", "--sigma-schedule", "variance,learn"],
], ids=lambda a: " ".join(a))
def test_sweep_parses_non_numeric_comma_lists(argv, tmp_path, capsys, monkeypatch):
    """The flags parse and every point passes the checks: the only error left is --out, which
    exists (checked last, before anything compiles)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "taken").mkdir()
    line = _one_line_usage(*_main("grid", [*argv, *TINY, "--out", tmp_path / "taken"], capsys),
                           "--out")
    assert "already exists" in line


def test_sweep_names_the_first_invalid_point(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = _one_line_usage(*_main("grid", ["--estimator", "sf,mvd", "--mvd-branch-state",
                                            "current,next", *TINY], capsys),
                           "--mvd-branch-state")
    assert "sweep point env='pendulum-v0', estimator='sf', mvd_branch_state='next'" in line


def test_library_sweep_checks_each_point_not_each_axis_against_the_base():
    cfg = Config.paper("pendulum", "sf", epochs=4)
    assert sweeps.check_sweep(cfg, switch_estimator=[None, "mvd"], switch_epoch=[2]) == dict(
        switch_estimator=(None, "mvd"), switch_epoch=(2,))
    assert sweeps.check_sweep(Config.paper("pendulum", "sf"), estimator=["mvd"],
                              mvd_branch_state=["current", "next"])["mvd_branch_state"] == (
        "current", "next")
    configs = sweeps.grid_configs(cfg, switch_estimator=[None, "mvd"], switch_epoch=[2])
    assert [c.cell_name for _, c in configs] == ["sf", "sf>mvd@2"]
    with pytest.raises(ValueError) as info:
        sweeps.check_sweep(cfg, estimator=["mvd", "sf"], mvd_branch_state=["current", "next"])
    assert str(info.value).endswith("(sweep point estimator='sf', mvd_branch_state='next')")
    assert "\n" not in str(info.value)


def test_library_sweep_csv_progress_env_and_best_by_a_constant_field(tmp_path, monkeypatch):
    """sweep(..., sigma_schedule=["std", "learn"]).to_csv: one header. In a terminal the default
    progress prints one line at a time; env= takes the Env object as train's does. best(by=)
    groups by a field that is not an axis (the estimator)."""
    import jax

    cfg = Config(env="pendulum", estimator="mvd", num_seeds=2, num_repeats=1, epochs=2,
                 episode_length=10, rbf_per_dim=3)
    terminal = io.StringIO()
    terminal.isatty = lambda: True
    monkeypatch.setattr(sys, "stderr", terminal)
    grid = sweeps.sweep(cfg, jax.random.key(0), env=envs.make("pendulum"),
                        sigma_schedule=["std", "learn"])
    monkeypatch.undo()
    assert list(grid.axes) == ["sigma_schedule"]
    shown = terminal.getvalue()
    assert "\rsweep: computation 1/2 (pendulum mvd, 1 point): epoch 2/2" in shown
    assert "\rsweep: computation 2/2" in shown and shown.endswith("\n")
    assert shown.count("\n") == 2  # one line per computation, each rewritten in place

    grid.to_csv(tmp_path / "grid.csv")
    rows = list(csv.DictReader(open(tmp_path / "grid.csv")))
    assert [r["sigma_last_epoch_ci95"] != "" for r in rows] == [False, True]

    best = grid.best(by="estimator")
    assert list(best) == ["mvd"] and best["mvd"]["sigma_schedule"] in ("std", "learn")
    with pytest.raises(ValueError, match="neither an axis of this sweep"):
        grid.best(by="colour")


def test_terminal_progress_is_quiet_when_not_a_terminal():
    pipe = io.StringIO()
    progress = sweeps.TerminalProgress(pipe)
    progress(dict(computation=1, computations=1, label="pendulum mvd", points=2,
                  epochs_done=1, epochs=1, mean_return=-1.0))
    assert pipe.getvalue() == ""


def test_sweep_env_object_and_the_deprecated_brax_env():
    cfg = Config(num_seeds=2, num_repeats=1, epochs=2, rbf_per_dim=3)
    env = envs.make("pendulum")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert sweeps.check_sweep(cfg, env=env, actor_lr=[1e-3, 1e-2]) == dict(
            actor_lr=(1e-3, 1e-2))
    with pytest.warns(DeprecationWarning, match=r"brax_env=\) is deprecated"):
        assert sweeps.check_sweep(cfg, brax_env=env, actor_lr=[1e-3]) == dict(actor_lr=(1e-3,))
    assert sweeps.check_sweep(cfg, env=["pendulum", "mountaincar"])["env"] == (
        "pendulum", "mountaincar")
    with pytest.raises(ValueError, match="env axis, not both"):
        with pytest.warns(DeprecationWarning):
            sweeps.check_sweep(cfg, brax_env=env, env=["pendulum"])


# ----------------------------------------------------------------------------------------------
# 4. One preset, one config, on every command
# ----------------------------------------------------------------------------------------------
class _Trained(Exception):
    pass


# written out here, not read from jaxmvd.config.PRESETS: the registry is what is checked
PRESET_BUILDERS = {"paper": Config.paper, "authors": Config.authors_code,
                   "none": lambda env, estimator, **kw: Config(env=env, estimator=estimator,
                                                               **kw)}
SIZES = dict(num_seeds=2, num_repeats=1, epochs=3, rbf_per_dim=3, episode_length=10)


def _expected(preset, env, kind):
    return PRESET_BUILDERS[preset](env, kind, **SIZES)


@pytest.mark.parametrize("preset", ["paper", "authors", "none"])
def test_every_preset_means_one_config_on_every_command(preset, tmp_path, capsys, monkeypatch):
    """What `sweep`, `reproduce` and `study` would train for each (env, estimator) under
    --preset P is P's Config of that cell (the trainings are stopped before compiling)."""
    import jaxmvd.reproduce as reproduce
    import jaxmvd.grid as sweep_cli

    monkeypatch.chdir(tmp_path)

    def cells(cfgs, *args, **kwargs):
        raise KeyboardInterrupt

    flags = ["--preset", preset, "--seeds", 2, "--repeats", 1, "--epochs", 3, "--rbf-per-dim",
             3, "--episode-length", 10, "--no-compile-cache"]
    for env in ("pendulum", "mountaincar"):
        # sweep: the Config of every grid point (run: test_run_trains_the_presets_config)
        planned = {}

        def sweep_train(cfg, axes, seed, chunk_epochs=None, point_config=None, **kw):
            for _, c in sweeps.grid_configs(cfg, point_config, **axes):
                planned[(c.env, c.estimator)] = c
            raise KeyboardInterrupt

        monkeypatch.setattr(sweep_cli, "train_sweep", sweep_train)
        code, _, err = _main("grid", ["--env", env, "--estimator", "sf,mvd", *flags], capsys)
        assert code == 130, err
        for kind in ("sf", "mvd"):
            want = _expected(preset, env, kind)
            assert planned[(want.env, kind)] == want, (preset, env, kind)
    # reproduce: its Table-2 cells (both envs, both estimators)
    jobs = {}
    real_plan = reproduce.plan

    def plan(args, cells_):
        out = real_plan(args, cells_)
        for cell in cells_:
            jobs[cell] = out[1][("table", cell)][0]
        return out

    monkeypatch.setattr(reproduce, "plan", plan)
    monkeypatch.setattr(reproduce, "train_cells", cells)
    code, _, err = _main("reproduce", flags, capsys)
    assert code == 130, err
    assert len(jobs) == 4
    for (env, kind), cfg in jobs.items():
        assert cfg == _expected(preset, env, kind), (preset, env, kind)
    # study: its pilot is the first training, every estimator on both envs with a learned sigma
    import jaxmvd.study as study
    pilot = []

    def study_cells(cfgs, *args, **kwargs):
        pilot.extend(cfgs)
        raise KeyboardInterrupt

    monkeypatch.setattr(study, "train_cells", study_cells)
    code, _, err = _main("study", [*flags, "--pilot-lrs", "1e-4"], capsys)
    assert code == 130, err
    assert pilot == [_expected(preset, env, kind).replace(
        sigma_schedule="learn", sigma_lr=1e-4, num_seeds=study.PILOT_SEEDS, num_repeats=1)
        for env in study.ENVS for kind in study.LEARN_ESTIMATORS]


@pytest.mark.parametrize("preset", ["paper", "authors", "none"])
@pytest.mark.parametrize("env", ["pendulum", "mountaincar"])
def test_run_trains_the_presets_config(preset, env, tmp_path, capsys, monkeypatch):
    import jaxmvd.run as run

    monkeypatch.chdir(tmp_path)
    seen = []

    def cells(cfgs, *args, **kwargs):
        seen.extend(cfgs)
        raise KeyboardInterrupt

    monkeypatch.setattr(run, "train_cells", cells)
    code, _, err = _main("run", ["--preset", preset, "--env", env, "--estimator", "sf,mvd",
                                 "--seeds", 2, "--repeats", 1, "--epochs", 3, "--rbf-per-dim",
                                 3, "--episode-length", 10], capsys)
    assert code == 130, err
    assert seen == [_expected(preset, env, k) for k in ("sf", "mvd")]


def test_docs_list_every_preset_for_the_sweep():
    text = (ROOT / "docs" / "cli.md").read_text()
    section = text.split("## `python -m jaxmvd.grid`")[1].split("\n## ")[0]
    assert "`--preset paper|authors|a2c|none`" in section


# ----------------------------------------------------------------------------------------------
# 5. The memory error names the flags that set the size; --max-memory raises the limit
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("module", ["grid", "run"])
def test_memory_error_names_the_size_flags(module, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = _one_line_usage(*_main(module, ["--seeds", "100000000"], capsys), "--seeds")
    for text in ("--seeds 100000000 x --repeats 3 = 300000000 runs", "--rbf-per-dim 15",
                 "7543.7 GiB", "--max-memory 8 GiB"):
        assert text in line, line
    assert "argument --rbf-per-dim" not in line
    # the limit is the flag's: raised, the same config passes every check (--out is left)
    (tmp_path / "taken").mkdir()
    line = _one_line_usage(*_main(module, ["--seeds", "100000000", "--max-memory", "8000",
                                           "--out", "taken"], capsys), "--out")
    assert "already exists" in line
    # lowered, the paper's cell does not fit
    line = _one_line_usage(*_main(module, ["--rbf-per-dim", "15", "--max-memory", "0.0001"],
                                  capsys), "--rbf-per-dim")
    assert "more than --max-memory 0.0001 GiB" in line


def test_sweep_memory_error_says_the_points_run_in_groups(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = _one_line_usage(*_main("grid", ["--actor-lr", "1e-4,3e-4", "--seeds", "100000000"],
                                  capsys), "--seeds")
    assert "for one point (the sweep's 2 points run in groups that fit)" in line


def test_max_memory_must_be_a_positive_number(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = _one_line_usage(*_main("grid", ["--max-memory", "0"], capsys), "--max-memory")
    assert "must be a number of GiB > 0" in line


def test_library_limit_is_max_weight_bytes():
    from jaxmvd.spec import WeightMemoryError
    from jaxmvd.trainer import check
    big = Config.paper(num_seeds=100_000_000)
    with pytest.raises(WeightMemoryError, match=r"num_seeds=100000000 x num_repeats=3"):
        check(big)
    check(big, max_weight_bytes=2**43)
    assert sweeps.check_sweep(big, actor_lr=[1e-4], max_weight_bytes=2**43) == dict(
        actor_lr=(1e-4,))


# ----------------------------------------------------------------------------------------------
# Also: study --pilot-lrs duplicates, --seeds 1 without a CI, REPRODUCTION.md's wording
# ----------------------------------------------------------------------------------------------
def test_study_rejects_a_pilot_lr_listed_twice(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s").mkdir()   # checked after the flags: the duplicate is what is reported
    line = _one_line_usage(*_main("study", ["--pilot-lrs", "1e-4,1e-4", "--out", "s"], capsys),
                           "--pilot-lrs")
    assert "lists the value 0.0001 twice" in line
    assert [p.name for p in tmp_path.iterdir()] == ["s"]


def test_one_seed_says_why_there_is_no_interval(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = _main("run", ["--estimator", "sf", "--seeds", 1, "--repeats", 1,
                                   "--epochs", 2, "--rbf-per-dim", 3, "--episode-length", 10,
                                   "--no-compile-cache", "--out", "r"], capsys)
    assert code == 0, err
    assert "nan" not in out.lower(), out
    assert "± n/a" in out and "needs at least 2 seeds" in out, out


def test_sweep_table_says_why_there_is_no_interval():
    from jaxmvd.cli import NO_CI_NOTE, sweep_table
    from jaxmvd.sweeps import assemble
    r = _fake(seeds=1, repeats=1, epochs=5)
    grid = assemble(r.config, {"actor_lr": (1e-4,)}, (1,), {(0,): r},
                     dict(compile_seconds=0, run_seconds=0, cpu_seconds=0))
    lines = sweep_table(grid)
    assert "± n/a" in lines[1] and "nan" not in " ".join(lines).lower()
    assert lines[-1] == NO_CI_NOTE


def test_reproduction_says_the_interval_is_widened_and_writes_folds_plainly():
    from jaxmvd import reproduce
    cells = {(env, kind): _fake(env, kind, returns=level, epochs=120)
             for (env, kind), level in {("pendulum", "sf"): -210.4, ("pendulum", "mvd"): -150.0,
                                        ("mountaincar", "sf"): 86.0,
                                        ("mountaincar", "mvd"): 87.0}.items()}
    variances = {("mountaincar", "sf"): {"frozen": [1.2e-2, 11.0, 12.3],
                                         "mixed": [3.7e4, 7.7e4, 3.5e5]}}
    lines = reproduce.explain(cells, variances, None, 500)
    sf = next(line for line in lines if line.startswith("- **Pendulum SF**"))
    assert "inside the paper's interval (-194 ± 16 widened by 0.5 for its rounding" in sf
    assert "-210.5 to -177.5" in sf
    mvd = next(line for line in lines if line.startswith("- **Pendulum MVD**"))
    assert "outside the paper's interval" in mvd
    variance = next(line for line in lines if "gradient variance" in line)
    assert "rises 1000-fold under the frozen probe" in variance and "e+" not in variance
    assert [reproduce._fold(x) for x in (4.46, 11.2, 1025.0, 6213.0)] == [
        "4.5", "11", "1000", "6200"]


# ----------------------------------------------------------------------------------------------
# The figures
# ----------------------------------------------------------------------------------------------
def test_returns_line_is_the_per_epoch_mean_without_lag(figure):
    """The bold line at each epoch is the mean over runs at that epoch (a centred 5-epoch
    average, said in the legend): a curve that rises from epoch 30 reads high at epoch 40, not
    90 epochs later as a trailing 100-epoch mean does."""
    epochs = np.arange(500)
    level = np.where(epochs < 30, -25.0, np.minimum(-25 + 11 * (epochs - 30), 85.0))
    fast, slow = _fake("mountaincar", "mvd", returns=level), _fake("mountaincar", "sf",
                                                                   returns=level - 10)
    plots.plot_returns([slow, fast], "unused.png")
    ax = figure["fig"].axes[0]
    line = next(ln for ln in ax.get_lines() if ln.get_label() == "MVD")
    y = np.asarray(line.get_ydata())
    assert y.shape == (500,)
    np.testing.assert_allclose(y[60:], level[60:], atol=1e-9)     # flat: exactly the mean
    np.testing.assert_allclose(y[32:39], level[32:39], atol=1e-9)  # a straight rise: no lag
    assert y[40] > 60
    assert "centred 5-epoch average" in ax.get_legend().get_title().get_text()
    assert plots.centred_mean(np.array([0.0, 1, 2, 3, 10]), 3).tolist() == [0, 1, 2, 5, 10]


def test_overlapping_bands_keep_their_outlines(figure):
    plots.plot_returns([_fake(estimator="sf"), _fake(seed=1)], "unused.png")
    ax = figure["fig"].axes[0]
    bands = ax.collections
    assert len(bands) == 2
    for band in bands:
        face, edge = band.get_facecolor()[0], band.get_edgecolor()[0]
        assert band.get_linewidth()[0] > 0 and edge[3] > 2 * face[3]
    assert not np.allclose(bands[0].get_edgecolor()[0][:3], bands[1].get_edgecolor()[0][:3])


def test_variance_axis_comes_from_the_bulk_and_says_what_is_clipped(figure):
    log_var = np.zeros(500)
    log_var[:5] = -6.0                     # MVD's first epochs, theta still near 0
    sf = _fake(estimator="sf", log_variance=np.full(500, 2.0))
    mvd = _fake(log_variance=log_var)
    plots.plot_grad_variance([sf, mvd], "unused.png")
    ax = figure["fig"].axes[0]
    lo, hi = ax.get_ylim()
    assert 1e-2 < lo < 1.0 and 100 < hi < 1e3, (lo, hi)
    caption = ax.get_legend().get_title().get_text()
    assert "MVD: epochs 1-5 below" in caption and "SF" not in caption.split("outside it")[1]
    mvd_line = next(ln for ln in ax.get_lines() if ln.get_label() == "MVD")
    assert np.asarray(mvd_line.get_ydata())[0] < 1e-5      # the data is all there


def test_variance_legend_is_below_the_axes(figure):
    pairs = [_fake(estimator=k, probe=p, seed=i, log_variance=np.linspace(-6, 0, 500) + i)
             for i, (k, p) in enumerate([("sf", "frozen"), ("sf", "mixed"), ("mvd", "frozen"),
                                         ("mvd", "mixed")])]
    plots.plot_grad_variance(pairs, "unused.png", labels=["a", "b", "c", "d"])
    fig = figure["fig"]
    ax = fig.axes[0]
    renderer = fig.canvas.get_renderer()
    legend = ax.get_legend().get_window_extent(renderer)
    assert legend.y1 <= ax.get_window_extent(renderer).y0      # it covers no curve
    assert legend.y0 >= 0                                       # and is inside the figure


def test_sensitivity_ticks_are_the_swept_values(figure):
    from jaxmvd.sweeps import assemble
    lrs = (3e-5, 1e-4, 3e-4)
    results = {(0, i): _fake(estimator="sf", actor_lr=lr, seed=i, epochs=120)
               for i, lr in enumerate(lrs)}
    cfg = results[(0, 0)].config
    grid = assemble(cfg, {"estimator": ("sf",), "actor_lr": lrs}, (1, 3), results,
                     dict(compile_seconds=0, run_seconds=0, cpu_seconds=0))
    plots.plot_sensitivity(grid, "unused.png")
    ax = figure["fig"].axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["3e-05", "0.0001", "0.0003"]
    assert all(t.get_text() == "" for t in ax.get_xticklabels(minor=True))


def test_sigma_panel_draws_one_schedule_line_for_all_estimators(figure):
    fixed = [_fake(estimator=k, seed=i) for i, k in enumerate(("sf", "mvd", "pathwise"))]
    learned = dataclasses.replace(fixed[1], config=fixed[1].config.replace(
        sigma_schedule="learn"), sigma_grad_variance=fixed[1].grad_variance)
    fig, ax = plots.plt.subplots()
    plots.draw_sigma([*fixed, learned], ax)
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert sum("schedule" in label for label in labels) == 1, labels
    assert "std schedule (SF, MVD, pathwise)" in labels
    plots.plt.close(fig)


def test_reward_against_cpu_joins_no_configurations(figure):
    from jaxmvd import study
    sf, mvd = _fake(estimator="sf"), _fake(seed=1)
    switches = [dataclasses.replace(sf, config=sf.config.replace(switch_estimator="mvd",
                                                                  switch_epoch=e))
                for e in (100, 250, 400)]
    study.plot_reward_vs_cpu({"pendulum": [sf, *switches, mvd]}, "unused.png")
    ax = figure["fig"].axes[0]
    assert all(len(ln.get_xdata()) <= 1 for ln in ax.get_lines())


def test_switch_returns_draw_each_switch_from_its_epoch(figure):
    """Five overlapping bands hid one another (SF and every switch are the same runs before
    the switch): only pure SF and MVD have bands; a switch's line starts at its epoch."""
    from jaxmvd import study
    sf, mvd = _fake(estimator="sf"), _fake(seed=1)
    switches = [dataclasses.replace(sf, config=sf.config.replace(switch_estimator="mvd",
                                                                  switch_epoch=e))
                for e in (100, 250, 400)]
    study.plot_switch_returns("pendulum", [sf, *switches, mvd], "unused.png")
    ax = figure["fig"].axes[0]
    assert len(ax.collections) == 2
    starts = {ln.get_label(): np.asarray(ln.get_xdata())[0] for ln in ax.get_lines()
              if "→" in ln.get_label()}
    assert starts == {f"SF → MVD at epoch {e}": e + 1 for e in (100, 250, 400)}
