"""The value source's flags (--q-source, --branch-horizon, --critic-time, --truth-samples) on
`python -m jaxmvd.run` and `python -m jaxmvd.grid`: parsed into the Config fields, swept as
axes, and a combination that does not apply is one line and exit status 2 before anything
compiles."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from jaxmvd import grid, run  # noqa: E402
from jaxmvd.cli import make_config, sweep_plan  # noqa: E402


def test_run_flags_reach_the_config():
    args = run.build_parser().parse_args(
        ["--env", "lqr-1d", "--preset", "none", "--policy", "linear", "--critic", "quadratic",
         "--q-source", "rollout", "--branch-horizon", "3", "--critic-time",
         "--truth-samples", "50"])
    cfg = make_config(args, estimator="mvd")
    assert (cfg.q_source, cfg.branch_horizon, cfg.critic_time, cfg.truth_samples) == (
        "rollout", 3, True, 50)
    none = make_config(run.build_parser().parse_args(["--branch-horizon", "none",
                                                      "--q-source", "rollout"]),
                       estimator="mvd")
    assert none.branch_horizon is None and none.q_source == "rollout"


def test_grid_sweeps_the_value_source():
    args = grid.build_parser().parse_args(
        ["--env", "lqr-1d", "--preset", "none", "--policy", "linear", "--critic", "linear",
         "--estimator", "sf,mvd", "--q-source", "critic,oracle", "--truth-samples", "20"])
    cfg, axes, point_config = sweep_plan(args)
    assert axes["q_source"] == ("critic", "oracle") and cfg.truth_samples == 20
    assert point_config(dict(q_source="oracle", estimator="mvd")).q_source == "oracle"


@pytest.mark.parametrize("command", [run, grid])
@pytest.mark.parametrize("argv, message", [
    (["--q-source", "nope"], "--q-source"),
    (["--branch-horizon", "3"], "branch_horizon=3 applies to q_source='rollout' only"),
    (["--q-source", "rollout", "--branch-horizon", "0"], "branch_horizon=0 must be"),
    (["--truth-samples", "1"], "truth_samples=1 must be an integer >= 2"),
    (["--q-source", "rollout", "--branch-horizon", "2", "--estimator", "sf"],
     "needs MVD's branches"),
])
def test_value_source_usage_errors(command, argv, message, tmp_path, capsys):
    try:
        status = command.main(argv + ["--env", "lqr-1d", "--epochs", "2",
                                      "--out", str(tmp_path / "out")])
    except SystemExit as stop:  # argparse's own errors (a bad choice) exit from parse_args
        status = stop.code
    err = capsys.readouterr().err
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()
