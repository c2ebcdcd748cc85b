"""The command-line package's parts on their own, in-process: every Result array reaches
results.npz, the run table's columns fit long env ids, a field's help is written once (Config's
metadata) and shown by both the docstring and --help, the flags' choices and the preset that an
--algorithm implies come from the registries when the parser is built, and the command line
imports no matplotlib."""
from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import chex
import jax
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from jaxmvd import Config, Result, algorithms, config, train  # noqa: E402
from jaxmvd.cli import (Parser, add_config_flags, command_parser, flag_of,  # noqa: E402
                        resolve_preset, run_table)
from jaxmvd.output import load_results, write_run  # noqa: E402


def test_results_npz_holds_every_array_of_a_two_action_run(tmp_path):
    """lqr-4x2 has 2 actions: its Result has grad_variance_per_action (seed, repeat, epoch, 2),
    which the hand-written list of output.py left out; every non-None array is written as
    it is."""
    cfg = Config(env="lqr-4x2", estimator="mvd", policy="linear", critic="linear",
                 num_seeds=2, num_repeats=1, epochs=2, episode_length=5,
                 grad_variance_samples=2)
    result = train(cfg, jax.random.key(0))
    arrays = {f.name: getattr(result, f.name) for f in dataclasses.fields(Result)
              if isinstance(getattr(result, f.name), np.ndarray)}
    assert arrays["grad_variance_per_action"].shape == (2, 1, 2, 2)
    write_run(tmp_path / "out", [result], seed=0, command=["test"])
    written = load_results(tmp_path / "out")["mvd"]
    assert set(written) == set(arrays)
    for name, value in arrays.items():
        chex.assert_trees_all_equal(written[name], value)


def _result(env: str, estimator: str) -> Result:
    seeds, repeats, epochs = 3, 1, 4
    cfg = Config(env=env, estimator=estimator, num_seeds=seeds, num_repeats=repeats,
                 epochs=epochs, rbf_per_dim=2)
    returns = np.arange(seeds * epochs, dtype=float).reshape(seeds, repeats, epochs)
    return Result(config=cfg, returns=returns, eval_returns=returns,
                  grad_variance=np.ones_like(returns),
                  actor_weights=np.zeros((seeds, repeats, 4)),
                  critic_weights=np.zeros((seeds, repeats, 4)),
                  diverged_epoch=-np.ones((seeds, repeats), int),
                  timings=dict(compile_seconds=1.0, run_seconds=2.0, cpu_seconds=3.0),
                  env_info={})


@pytest.mark.parametrize("env, estimator", [("gymnax:Reacher-misc", "sf"),
                                            ("pendulum", "mvd-uncoupled>sf-nobaseline@2")])
def test_run_table_columns_fit_long_names(env, estimator):
    """Issue 27 item 7: a long env id (or a switch's cell name) moved the columns after it; now
    every line has its columns where the header has them."""
    lines = run_table([_result(env, estimator), _result("pendulum", "mvd")])
    header, rows = lines[0], lines[1:3]
    assert rows[0].startswith(f"{env} ") and rows[0].split()[1] == estimator
    # the reward, CPU, compile and diverged columns end where their headings end
    for heading in ("95% CI", "CPU s/epoch", "compile s"):
        end = header.index(heading) + len(heading)
        for row in rows:
            assert row[end - 1] != " " and row[end:end + 2] == "  ", (heading, row)
    assert len({len(row) for row in rows}) == 1, rows


def _normal(text: str) -> str:
    return " ".join(text.split())


def test_each_field_help_is_written_once_and_shown_by_docstring_and_help(capsys):
    parser = Parser(prog="p")
    add_config_flags(parser)
    shown = _normal(parser.format_help())
    doc = _normal(Config.__doc__)
    for f in dataclasses.fields(Config):
        text = f.metadata.get("help")
        assert text, f"{f.name} has no help text"
        assert _normal(f"{f.name}: {text}") in doc, f.name
        assert _normal(text) in shown, f.name     # argparse's %% escaping undone
    assert "95% CI" in shown and "95%% CI" not in shown


def test_choices_and_implied_preset_come_from_the_registries_at_parser_build(monkeypatch):
    """An algorithm registered after import is a choice of --algorithm, and a preset of its
    name is what --algorithm implies when --preset is not given."""
    names = tuple(algorithms.names()) if hasattr(algorithms, "names") else ("ac", "a2c")
    monkeypatch.setattr(algorithms, "names", lambda: names + ("toy",), raising=False)
    monkeypatch.setitem(config.PRESETS, "toy", lambda **kw: Config(**kw).replace(gamma=0.5))
    parser = command_parser("p", "", "", "out")
    args = parser.parse_args(["--algorithm", "toy"])
    assert resolve_preset(args) == "toy"
    assert parser.parse_args(["--algorithm", "a2c"]).algorithm == "a2c"
    assert resolve_preset(parser.parse_args(["--algorithm", "a2c"])) == "a2c"
    assert resolve_preset(parser.parse_args(["--algorithm", "ac"])) == "paper"
    assert resolve_preset(parser.parse_args(["--algorithm", "toy", "--preset", "none"])) == "none"
    monkeypatch.setattr(algorithms, "names", lambda: names, raising=False)
    with pytest.raises(SystemExit):
        command_parser("p", "", "", "out").parse_args(["--algorithm", "toy"])
    assert flag_of("num_seeds") == "--seeds"


def test_the_command_line_imports_no_matplotlib():
    code = ("import sys, jaxmvd.cli, jaxmvd.labels, jaxmvd.output, jaxmvd.run, jaxmvd.grid; "
            "assert 'matplotlib' not in sys.modules, 'matplotlib imported'")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    for path in (ROOT / "jaxmvd" / "cli").glob("*.py"):
        assert len(path.read_text().splitlines()) <= 600, path
