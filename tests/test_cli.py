"""The command line (`python -m jaxmvd.run`, `python -m jaxmvd.reproduce`) end to end, in
subprocesses on tiny runs, and the output folder's writer on hand-made Results.

What is checked is what a user sees: the files and their shapes, valid PNGs of the documented
size, stdout free of import noise, one-line usage errors with exit status 2, and no folder left
behind by an interrupted run.
"""
from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from jaxmvd import Config, Result  # noqa: E402
from jaxmvd import config, output, plots  # noqa: E402
from jaxmvd.cli import flag_of  # noqa: E402

TINY = ["--seeds", "2", "--repeats", "1", "--rbf-per-dim", "5"]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_SHAPE = (round(plots.FIGSIZE[1] * plots.DPI), round(plots.FIGSIZE[0] * plots.DPI))
ARRAYS_3D = ("returns", "eval_returns", "grad_variance")


def _command(module, *args):
    return [sys.executable, "-m", module, *map(str, args)]


def _env():
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return dict(os.environ, PYTHONPATH=path)


def cli(module, *args, cwd, timeout=120):
    return subprocess.run(_command(module, *args), capture_output=True, text=True, env=_env(),
                          cwd=cwd, timeout=timeout)


def assert_png(path: Path):
    import matplotlib.image as mpimg

    assert path.read_bytes()[:8] == PNG_SIGNATURE, path
    image = mpimg.imread(path)
    assert image.shape[:2] == PNG_SHAPE, (path, image.shape)
    assert image[..., :3].std() > 0.05, f"{path} looks blank"


def assert_no_traceback(text: str):
    assert "Traceback" not in text, text


# ----------------------------------------------------------------------------------------------
# python -m jaxmvd.run
# ----------------------------------------------------------------------------------------------
def test_run_writes_the_folder_for_two_estimators(tmp_path):
    out = tmp_path / "out"
    proc = cli("jaxmvd.run", "--env", "pendulum", "--estimator", "sf,mvd", *TINY,
               "--epochs", 4, "--out", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert_no_traceback(proc.stderr)

    # stdout: our table and the folder, nothing else (no "Failed to import warp" or the like).
    lines = proc.stdout.splitlines()
    assert len(lines) == 4, proc.stdout
    assert lines[0].split()[:2] == ["env", "estimator"] and "95% CI" in lines[0]
    assert [ln.split()[:2] for ln in lines[1:3]] == [["pendulum-v0", "sf"], ["pendulum-v0", "mvd"]]
    assert "±" in lines[1] and lines[3] == f"results: {out}"
    # stderr: one compile line and progress lines per estimator, ending at 4/4.
    for kind in ("sf", "mvd"):
        assert f"pendulum-v0 {kind}: epoch 4/4" in proc.stderr
        assert "ETA" in proc.stderr

    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary sibling left
    assert sorted(p.name for p in out.iterdir()) == [
        "config.json", "grad_snr.png", "grad_variance.png", "results.npz", "returns.png",
        "summary.json"]

    config = json.loads((out / "config.json").read_text())
    assert config["estimators"] == ["sf", "mvd"]
    for kind in ("sf", "mvd"):
        c = config["configs"][kind]
        assert (c["env"], c["estimator"], c["num_seeds"], c["num_repeats"], c["epochs"],
                c["rbf_per_dim"]) == ("pendulum-v0", kind, 2, 1, 4, 5)
        assert Config(**c) == Config.paper("pendulum", kind, num_seeds=2, num_repeats=1,
                                           epochs=4, rbf_per_dim=5)
    assert set(config["versions"]) >= {"jax", "jaxlib", "jaxmvd"}
    assert config["device"]["platform"] and config["seed"] == 0

    with np.load(out / "results.npz") as data:
        assert list(data["estimators"]) == ["sf", "mvd"]
        for kind in ("sf", "mvd"):
            for name in ARRAYS_3D:
                assert data[f"{kind}/{name}"].shape == (2, 1, 4)
            for name in ("actor_weights", "critic_weights"):
                assert data[f"{kind}/{name}"].shape == (2, 1, 5**3)
            assert data[f"{kind}/diverged_epoch"].shape == (2, 1)
    loaded = output.load_results(out)
    assert list(loaded) == ["sf", "mvd"] and loaded["mvd"]["returns"].shape == (2, 1, 4)

    summary = json.loads((out / "summary.json").read_text())
    for kind in ("sf", "mvd"):
        s = summary[kind]
        for key in ("reward_mean", "reward_ci95", "cpu_seconds_per_epoch", "wall_seconds",
                    "compile_seconds"):
            assert isinstance(s[key], float) and np.isfinite(s[key]), (kind, key)
        assert s["diverged_runs"] == [] and s["num_runs"] == 2
        assert np.isclose(s["reward_mean"], loaded[kind]["returns"].mean(), rtol=1e-5)

    assert_png(out / "returns.png")
    assert_png(out / "grad_variance.png")


def _main_in_process(main, argv, capsys):
    """(exit status, stdout, stderr) of a CLI main called here, as its process would end."""
    try:
        code = main(list(map(str, argv)))
    except SystemExit as exit_:
        code = exit_.code
    out, err = capsys.readouterr()
    return code, out, err


USAGE_ERRORS = [
    # (module, argv, the flag the message must name, text it must contain)
    ("run", ["--estimator", "foo"], "--estimator", "allowed: sf, sf-nobaseline, mvd"),
    ("run", ["--estimator", "sf,foo"], "--estimator", "allowed"),
    ("run", ["--epochs", "0"], "--epochs", "must be an integer >= 1"),
    ("run", ["--actor-lr", "-1"], "--actor-lr", "must be >= 0"),
    ("run", ["--env", "nope"], "--env", "pendulum-v0"),
    ("run", ["--seeds", "two"], "--seeds", "not an integer"),
    ("run", ["--gamma", "1.5"], "--gamma", "must be <= 1"),
    ("run", ["--rbf-per-dim", "5000"], "--rbf-per-dim", "GiB"),
    ("run", ["--chunk-epochs", "0"], "--chunk-epochs", ">= 1"),
    ("run", ["--bogus"], "", "unrecognized arguments: --bogus"),
    ("reproduce", ["--repeats", "0"], "--repeats", "must be an integer >= 1"),
    ("run", ["--estimator", "sf", "--mvd-branch-state", "next"], "--mvd-branch-state",
     "estimator='sf' has none"),
    ("run", ["--estimator", "mvd,sf-nobaseline", "--mvd-branch-state", "next"],
     "--mvd-branch-state", "estimator='sf-nobaseline'"),
    ("run", ["--mvd-branch-state", "later"], "--mvd-branch-state", "choose from 'current', 'next'"),
    ("run", ["--probe", "thawed"], "--probe", "choose from 'frozen', 'mixed'"),
    ("run", ["--preset", "authors", "--estimator", "sf", "--mvd-branch-state", "next"],
     "--mvd-branch-state", "has none"),
]


@pytest.mark.parametrize("module, argv, flag, text", USAGE_ERRORS,
                         ids=[" ".join(c[1]) for c in USAGE_ERRORS])
def test_usage_errors_are_one_line_with_exit_status_2(module, argv, flag, text, tmp_path,
                                                      capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    main = __import__(f"jaxmvd.{module}", fromlist=["main"]).main
    code, out, err = _main_in_process(main, argv, capsys)
    assert code == 2 and out == "", (code, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], err
    assert text in lines[0] and (not flag or f"argument {flag}:" in lines[0]), err
    assert list(tmp_path.iterdir()) == []  # nothing created, not even runs/


def test_out_must_be_new(tmp_path, capsys):
    from jaxmvd.run import main
    (tmp_path / "taken").mkdir()
    code, out, err = _main_in_process(main, ["--out", tmp_path / "taken"], capsys)
    assert code == 2 and "argument --out" in err and "already exists" in err


def test_usage_errors_reach_the_user_without_traceback(tmp_path):
    """In real processes: status 2, one line on stderr, nothing on stdout."""
    cases = [("jaxmvd.run", "--epochs", "0"), ("jaxmvd.reproduce", "--seeds", "0")]
    procs = [subprocess.Popen(_command(*case), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=_env(), cwd=tmp_path) for case in cases]
    for case, proc in zip(cases, procs):
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 2 and out == "", (case, out, err)
        assert_no_traceback(err)
        assert len(err.strip().splitlines()) == 1 and f"argument {case[1]}" in err, (case, err)


def test_help_shows_every_config_flag_with_its_default(capsys):
    from jaxmvd.run import main
    code, out, _ = _main_in_process(main, ["--help"], capsys)
    assert code == 0
    for field in dataclasses.fields(Config):
        assert flag_of(field.name) in out, field.name
    for text in ("--seeds", "--repeats", "--episode-length", "--preset", "--out", "--seed",
                 "(default: 0.0001)", "(default: 500)", "--preset none: true",
                 "--mvd-branch-state {current,next}", "--probe {frozen,mixed}",
                 "(default: current)", "(default: frozen)",
                 "{" + ",".join(config.PRESETS) + "}"):
        assert text in out, text


def test_preset_authors_is_config_authors_code():
    from jaxmvd.cli import command_parser, make_config
    parser = command_parser("prog", "", "", "out")
    args = parser.parse_args(["--preset", "authors", "--epochs", "7"])
    for kind in ("sf", "mvd", "pathwise"):
        cfg = make_config(args, env="pendulum", estimator=kind)
        assert cfg == Config.authors_code("pendulum", kind, epochs=7), kind
    args = parser.parse_args(["--probe", "mixed", "--mvd-branch-state", "next"])
    cfg = make_config(args, env="mountaincar", estimator="mvd")
    assert cfg == Config.paper("mountaincar", "mvd", probe="mixed", mvd_branch_state="next")


def test_ctrl_c_stops_at_the_next_chunk_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        _command("jaxmvd.run", *TINY, "--epochs", 20000, "--chunk-epochs", 10,
                 "--episode-length", 20, "--out", out),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), cwd=tmp_path)
    seen = []
    try:
        for line in proc.stderr:
            seen.append(line)
            if ": epoch " in line:
                break
        assert seen and " 10/20000" in seen[-1], "".join(seen)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert stdout == ""
    assert_no_traceback(stderr)
    assert "stopping after the current chunk" in stderr
    assert "interrupted" in stderr and "no output folder written" in stderr
    assert list(tmp_path.iterdir()) == []  # neither the folder nor a temporary sibling


# ----------------------------------------------------------------------------------------------
# python -m jaxmvd.reproduce
# ----------------------------------------------------------------------------------------------
def test_reproduce_tiny_writes_table_and_four_figures(tmp_path):
    out = tmp_path / "repro"
    proc = cli("jaxmvd.reproduce", *TINY, "--epochs", 3, "--out", out, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert_no_traceback(proc.stderr)
    cells = ["pendulum-v0 sf", "pendulum-v0 mvd", "mountaincar sf", "mountaincar mvd"]
    for i, cell in enumerate(cells):
        assert f"[{i + 1}/8] {cell}: epoch 3/3" in proc.stderr
        assert f"[{i + 5}/8] mixed probe: {cell}: epoch 3/3" in proc.stderr  # the other probe
    assert proc.stdout.startswith("# Reproduction") and f"results: {out}" in proc.stdout

    figures = ["fig1_pendulum_returns.png", "fig2_pendulum_grad_variance.png",
               "fig3_mountaincar_returns.png", "fig4_mountaincar_grad_variance.png",
               "fig2_pendulum_grad_variance_probes.png",
               "fig4_mountaincar_grad_variance_probes.png"]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["REPRODUCTION.md", "summary.json", "pendulum", "mountaincar", *figures])
    for name in figures:
        assert_png(out / name)
    md = (out / "REPRODUCTION.md").read_text()
    sections = {part.split("\n")[0]: part for part in md.split("\n## ")}
    for paper in ("-194 ± 16", "-167 ± 11", "88 ± 1", "92 ± 0"):
        assert paper in sections["Table 2"]
    assert "i7-5600U" in md
    rows = [ln for ln in sections["Table 2"].splitlines() if ln.startswith(("| Pendulum |",
                                                                           "| MountainCar |"))]
    assert len(rows) == 4 and all(ln.count("|") == 10 for ln in rows), rows
    variance_rows = [ln for ln in sections["Gradient variance under both probes"].splitlines()
                     if ln.startswith(("| Pendulum |", "| MountainCar |"))]
    assert len(variance_rows) == 8 and sum("mixed" in ln for ln in variance_rows) == 4
    gaps = sections["What explains each gap"]
    assert gaps.count("- **") == 8 and "--fidelity" in gaps  # 4 rewards, 4 variances
    assert "Fidelity" not in md  # only with --fidelity
    assert "Changed from the preset" in md and "jax " in md
    for name in figures:
        assert f"]({name})" in md

    summary = json.loads((out / "summary.json").read_text())
    assert sorted(summary) == ["mountaincar/mvd", "mountaincar/sf", "pendulum/mvd", "pendulum/sf",
                               "variance_by_range"]
    assert summary["pendulum/mvd"]["paper"]["reward_mean"] == -167
    by_range = summary["variance_by_range"]["pendulum/sf"]
    assert by_range["epochs"] == ["0-1", "1-2", "2-3"] and len(by_range["mixed"]) == 3
    for env, features in (("pendulum", 5**3), ("mountaincar", 5**2)):
        loaded = output.load_results(out / env)
        assert list(loaded) == ["sf", "mvd"]
        assert loaded["sf"]["returns"].shape == (2, 1, 3)
        assert loaded["mvd"]["actor_weights"].shape == (2, 1, features)


def test_fidelity_table_and_gap_section_come_from_the_numbers(tmp_path):
    """write_reproduction on hand-made Results: a preset whose returns are put inside the
    paper's interval is marked and named; the same tables with other numbers say otherwise."""
    from jaxmvd import fidelity, reproduce

    def fake(env, kind, preset, level, seed):
        cfg = fidelity.preset_configs(env, kind, num_seeds=3, num_repeats=2, epochs=120,
                                      rbf_per_dim=5)[preset]
        r = _fake_result(kind, seed=seed)
        returns = level + np.random.default_rng(seed).standard_normal(r.returns.shape)
        return dataclasses.replace(r, config=cfg, returns=returns)

    def tables(good):
        levels = {}
        for cell, (mean, ci, _) in fidelity.PAPER_TABLE2.items():
            for p in fidelity.PRESETS:
                # presets that train alike get the same level: for SF all but Config()
                hit = good == p.name or (good == "paper" and p.name == "paper+c") or (
                    cell[1] == "sf" and "text" not in (good, p.name))
                levels[cell, p.name] = mean if hit else mean - 10 * ci - 20
        fid = {cell: {p.name: [fake(*cell, p.name, levels[cell, p.name], k) for k in range(3)]
                      for p in fidelity.PRESETS} for cell in fidelity.PAPER_TABLE2}
        cells = {cell: by[("paper")][0] for cell, by in fid.items()}
        probes = {cell: {"frozen": r, "mixed": dataclasses.replace(
            r, config=r.config.replace(probe="mixed"), grad_variance=r.grad_variance * 1e3)}
            for cell, r in cells.items()}
        folder = tmp_path / good
        folder.mkdir()
        reproduce.write_reproduction(folder, cells, seed=0, command=["python"], total_wall=1.0,
                                     probes=probes, fid_results=fid)
        return (folder / "REPRODUCTION.md").read_text(), json.loads(
            (folder / "summary.json").read_text())

    md, summary = tables("authors+c")
    fid_md = md.split("## Fidelity")[1].split("\n## ")[0]
    row = next(ln for ln in fid_md.splitlines() if ln.startswith("| `Config.authors_code`, with"))
    assert row.count("**inside**") == 2, row      # MVD only: for SF the row says so instead
    assert row.count("no c in SF") == 2, row
    assert "Pendulum SF and MVD inside at once:** `Config.authors_code`, with c (SF -194" in md
    assert summary["fidelity"]["pendulum/mvd"]["authors+c"]["inside"] is True
    assert summary["fidelity"]["pendulum/mvd"]["paper"]["inside"] is False
    assert md.count("At the end the frozen probe is nearer") == 4  # fake mixed = 1e3 x frozen

    md, summary = tables("paper")
    assert "Pendulum SF and MVD inside at once:** `Config.paper` (SF -194" in md
    assert summary["fidelity"]["mountaincar/sf"]["paper"]["inside"] is True

    md, _ = tables("text")
    assert "Pendulum SF and MVD inside at once:** `Config()`" in md
    assert "MountainCar MVD** (paper 92 ± 0): `Config.paper` gives" in md
    assert "outside the paper's interval" in md and "No preset is inside" not in md


# ----------------------------------------------------------------------------------------------
# The writer and the plots on hand-made Results (no training)
# ----------------------------------------------------------------------------------------------
def _fake_result(estimator="mvd", seeds=3, repeats=2, epochs=120, diverge=None, seed=0):
    rng = np.random.default_rng(seed)
    cfg = Config.paper("pendulum", estimator, num_seeds=seeds, num_repeats=repeats,
                       epochs=epochs, rbf_per_dim=5)
    shape = (seeds, repeats, epochs)
    returns = -1200 + np.linspace(0, 900, epochs) + 50 * rng.standard_normal(shape)
    variance = 10.0 ** (rng.standard_normal(shape) + (0 if estimator == "mvd" else 5))
    diverged = -np.ones((seeds, repeats), int)
    if diverge is not None:
        s, r, e = diverge
        returns[s, r, e:] = np.nan
        variance[s, r, e:] = np.nan
        diverged[s, r] = e
    return Result(config=cfg, returns=returns, eval_returns=returns + 1.0,
                  grad_variance=variance, actor_weights=np.zeros((seeds, repeats, 125)),
                  critic_weights=np.ones((seeds, repeats, 125)), diverged_epoch=diverged,
                  timings=dict(compile_seconds=1.0, run_seconds=2.0, cpu_seconds=3.0),
                  env_info=dict(name="PendulumV0", episode_length=200))


def test_single_estimator_folder_has_plain_keys_and_no_nan_in_summary(tmp_path):
    result = _fake_result(diverge=(1, 0, 30))
    with output.atomic_folder(tmp_path / "run") as tmp:
        output.write_run(tmp, [result], seed=7, command=["test"])
    folder = tmp_path / "run"
    with np.load(folder / "results.npz") as data:
        # the arrays this Result has (no sigma: None fields are not written)
        assert set(data.files) == {"estimators", "returns", "eval_returns", "grad_variance",
                                   "diverged_epoch", "actor_weights", "critic_weights"}
        assert data["returns"].shape == (3, 2, 120)
        assert data["diverged_epoch"][1, 0] == 30
    summary = json.loads((folder / "summary.json").read_text(),
                         parse_constant=lambda c: pytest.fail(f"{c} in summary.json"))
    assert summary["estimator"] == "mvd" and np.isfinite(summary["reward_mean"])
    assert summary["diverged_runs"] == [dict(seed=1, repeat=0, epoch=30)]
    # The diverged run is left out: seed 1's mean comes from its other repeat alone.
    window = result.returns[..., -100:].mean(-1)
    units = [window[0].mean(), window[1, 1], window[2].mean()]
    assert np.isclose(summary["reward_mean"], np.mean(units))
    assert json.loads((folder / "config.json").read_text())["seed"] == 7
    assert_png(folder / "returns.png")
    assert_png(folder / "grad_variance.png")


def test_atomic_folder_leaves_nothing_on_error(tmp_path):
    with pytest.raises(RuntimeError):
        with output.atomic_folder(tmp_path / "run") as tmp:
            (tmp / "config.json").write_text("{}")
            raise RuntimeError("disk full")
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "run").mkdir()
    with pytest.raises(FileExistsError):
        with output.atomic_folder(tmp_path / "run"):
            pass


def test_bands_and_rolling_mean():
    x = np.array([1.0, 2.0, np.nan, 4.0, 5.0])
    np.testing.assert_allclose(plots.rolling_mean(x, 2), [1.0, 1.5, 2.0, 4.0, 4.5])
    values = np.arange(12, dtype=float).reshape(2, 2, 3)      # seeds x repeats x epochs
    mean, half = plots.mean_ci_per_epoch(values, np.ones((2, 2), bool))
    units = values.mean(axis=1)                                 # each seed's repeats averaged
    np.testing.assert_allclose(mean, units.mean(axis=0))
    np.testing.assert_allclose(half, 12.706204736 * units.std(axis=0, ddof=1) / np.sqrt(2))


def test_diverged_runs_are_reported_with_seed_repeat_and_epoch():
    import io

    from jaxmvd.cli import report_diverged
    stream = io.StringIO()
    report_diverged(_fake_result(diverge=(2, 1, 41)), stream)
    (line,) = stream.getvalue().splitlines()
    assert "seed 2 repeat 1" in line and "epoch 42 of 120" in line and "diverged_epoch=41" in line


def test_chunks_divide_the_epochs_where_they_can():
    from jaxmvd.cli import auto_chunk
    assert [auto_chunk(n) for n in (1, 3, 60, 500, 1000)] == [1, 1, 2, 10, 20]
    assert auto_chunk(499) == 10  # prime: one shorter last chunk beats 499 chunks of one


# ----------------------------------------------------------------------------------------------
# python -m jaxmvd.grid
# ----------------------------------------------------------------------------------------------
def test_sweep_writes_the_folder_table_and_figure(tmp_path):
    out, cache = tmp_path / "out", tmp_path / "xdg"
    env = dict(_env(), XDG_CACHE_HOME=str(cache))
    proc = subprocess.run(
        _command("jaxmvd.grid", "--env", "pendulum", "--estimator", "sf,mvd", "--actor-lr",
                 "1e-3,3e-2", "--seeds", 2, "--repeats", 1, "--epochs", 3, "--rbf-per-dim", 4,
                 "--episode-length", 30, "--out", out),
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert_no_traceback(proc.stderr)
    assert "sweep: 4 points (estimator 2 x actor_lr 2)" in proc.stderr
    assert "[1/2] pendulum-v0 sf: epoch 3/3" in proc.stderr
    assert "[2/2] pendulum-v0 mvd: epoch 3/3" in proc.stderr

    lines = proc.stdout.splitlines()
    assert len(lines) == 6 and lines[-1] == f"results: {out}", proc.stdout
    assert lines[0].split()[:3] == ["env", "estimator", "actor_lr"] and "95% CI" in lines[0]
    rows = [ln.split() for ln in lines[1:5]]
    assert [r[:3] for r in rows] == [["pendulum-v0", "sf", "0.001"], ["pendulum-v0", "sf", "0.03"],
                                     ["pendulum-v0", "mvd", "0.001"],
                                     ["pendulum-v0", "mvd", "0.03"]]
    for kind in ("sf", "mvd"):  # exactly one best per estimator, the largest reward
        mine = [(float(r[3]), r[-1] == "*") for r in rows if r[1] == kind]
        assert sum(star for _, star in mine) == 1
        assert max(mine)[1], mine

    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "xdg"]
    assert sorted(p.name for p in out.iterdir()) == [
        "config.json", "results.npz", "sensitivity.png", "summary.json", "sweep.csv"]
    config = json.loads((out / "config.json").read_text())
    assert config["axes"] == {"env": ["pendulum-v0"], "estimator": ["sf", "mvd"],
                              "actor_lr": [1e-3, 3e-2]}
    assert Config(**config["base_config"]) == Config.paper(
        "pendulum", "sf", num_seeds=2, num_repeats=1, epochs=3, rbf_per_dim=4, episode_length=30)
    with np.load(out / "results.npz") as data:
        assert data["returns"].shape == (1, 2, 2, 2, 1, 3)
        assert data["diverged_epoch"].shape == (1, 2, 2, 2, 1)
        assert list(data["axis/estimator"]) == ["sf", "mvd"]
        np.testing.assert_allclose(data["axis/actor_lr"], [1e-3, 3e-2])
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["points"]) == 4 and set(summary["best"]) == {"pendulum-v0/sf",
                                                                     "pendulum-v0/mvd"}
    assert (out / "sweep.csv").read_text().splitlines()[0].startswith("env,estimator,actor_lr,")
    import matplotlib.image as mpimg
    assert (out / "sensitivity.png").read_bytes()[:8] == PNG_SIGNATURE
    assert mpimg.imread(out / "sensitivity.png")[..., :3].std() > 0.05
    # The persistent compilation cache was on, in the per-user folder.
    assert any(p.name.startswith("jit_grouped_chunk") for p in (cache / "jaxmvd").iterdir())


SWEEP_USAGE_ERRORS = [
    (["--actor-lr", "1e-3,x"], "--actor-lr", "not a number"),
    (["--actor-lr", "1e-3,1e-3"], "--actor-lr", "twice"),
    (["--actor-lr", "1e-3,-1"], "--actor-lr", "must be >= 0"),
    (["--gamma", "0.9,"], "--gamma", "empty item"),
    (["--estimator", "sf,foo"], "--estimator", "allowed"),
    (["--env", "pendulum,pendulum-v0"], "--env", "twice"),
    (["--mvd-constant", "maybe"], "--mvd-constant", "true or false"),
    (["--epochs", "3,0"], "--epochs", "must be an integer >= 1"),
    (["--rbf-per-dim", "4,5000"], "--rbf-per-dim", "GiB"),
]


@pytest.mark.parametrize("argv, flag, text", SWEEP_USAGE_ERRORS,
                         ids=[" ".join(c[0]) for c in SWEEP_USAGE_ERRORS])
def test_sweep_usage_errors_are_one_line(argv, flag, text, tmp_path, capsys, monkeypatch):
    from jaxmvd.grid import main
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("JAXMVD_NO_COMPILE_CACHE", "1")
    code, out, err = _main_in_process(main, argv, capsys)
    assert code == 2 and out == "", (code, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"argument {flag}:" in lines[0] and text in lines[0], err
    assert list(tmp_path.iterdir()) == []


def test_the_grid_command_leaves_jaxmvd_sweep_the_function():
    """The command is jaxmvd.grid; importing it leaves `jaxmvd.sweep` the library function."""
    import jaxmvd
    import jaxmvd.grid  # noqa: F401
    from jaxmvd.sweeps import sweep as function
    assert jaxmvd.sweep is function
    with pytest.raises(ValueError, match="unknown sweep axis"):
        jaxmvd.sweep(Config(), 0, bogus=[1])
    with pytest.raises(ModuleNotFoundError):
        __import__("jaxmvd.sweep")


def test_compile_cache_flag_and_variable_turn_it_off(tmp_path):
    from jaxmvd import backend, cli
    args = type("Args", (), {"no_compile_cache": True})()
    before = os.environ.get("XDG_CACHE_HOME")
    try:
        os.environ["XDG_CACHE_HOME"] = str(tmp_path)
        cli.use_compile_cache(args)
        args.no_compile_cache = False
        os.environ[backend.NO_CACHE_VARIABLE] = "1"
        cli.use_compile_cache(args)
        assert not (tmp_path / "jaxmvd").exists()
        assert backend.default_cache_dir() == tmp_path / "jaxmvd"
    finally:
        os.environ.pop(backend.NO_CACHE_VARIABLE, None)
        if before is None:
            os.environ.pop("XDG_CACHE_HOME", None)
        else:
            os.environ["XDG_CACHE_HOME"] = before


def test_run_with_an_mlp_policy_and_adam_writes_the_folder(tmp_path, capsys, monkeypatch):
    from jaxmvd.run import main
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    code, _, err = _main_in_process(main, [
        "--env", "pendulum", "--estimator", "mvd", "--policy", "mlp", "--hidden", "8,8",
        "--actor-optimizer", "adam", "--critic", "linear", "--seeds", 2, "--repeats", 1,
        "--epochs", 2,
        "--episode-length", 50, "--no-compile-cache", "--out", out], capsys)
    assert code == 0, err
    assert_no_traceback(err)
    assert sorted(p.name for p in out.iterdir()) == [   # the general path's probe gives grad_snr
        "config.json", "grad_snr.png", "grad_variance.png", "results.npz", "returns.png",
        "summary.json"]
    c = json.loads((out / "config.json").read_text())["configs"]["mvd"]
    assert (c["policy"], c["hidden"], c["actor_optimizer"], c["critic"]) == (
        "mlp", [8, 8], "adam", "linear")
    assert Config(**c).hidden == (8, 8)
    with np.load(out / "results.npz") as data:
        assert data["actor_weights"].shape == (2, 1, 3 * 8 + 8 + 8 * 8 + 8 + 8 + 1)


@pytest.mark.parametrize("argv, flag", [
    (["--policy", "cnn"], "--policy"),
    (["--hidden", "64,0"], "--hidden"),
    (["--actor-optimizer", "adamw"], "--actor-optimizer"),
    (["--activation", "gelu"], "--activation"),
])
def test_general_flags_usage_errors(tmp_path, argv, flag, capsys, monkeypatch):
    from jaxmvd.run import main
    monkeypatch.chdir(tmp_path)
    code, out, err = _main_in_process(main, [*argv, "--epochs", 2], capsys)
    assert code == 2 and out == "" and f"argument {flag}:" in err, (code, out, err)
    assert_no_traceback(err)
    assert len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_sweep_parses_the_general_axes():
    from jaxmvd.cli import parse_hidden, parse_hidden_list
    assert parse_hidden("64,64") == (64, 64) and parse_hidden("64x32") == (64, 32)
    assert parse_hidden_list("64x64,32") == ((64, 64), (32,))
