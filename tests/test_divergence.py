"""Divergence that stays finite: a return or weight beyond DIVERGENCE_BOUND counts as diverged."""
from __future__ import annotations

import io

import jax.numpy as jnp
import numpy as np

from jaxmvd import Config, train
from jaxmvd.result import DIVERGENCE_BOUND, within_bound
from tests.point_mass import PointMass


def test_within_bound_rejects_nan_inf_and_huge_finite_values():
    assert DIVERGENCE_BOUND == 1e12
    assert bool(within_bound(jnp.float32(3.0), jnp.ones(4) * -1e11))
    for bad in (jnp.nan, jnp.inf, -jnp.inf, 2e12, -1e31):
        assert not bool(within_bound(jnp.float32(0.0), jnp.array([0.0, bad], jnp.float32))), bad


def test_a_finite_return_beyond_the_bound_is_flagged_diverged():
    """Point mass whose reward is scaled by 1e14: the first returns are beyond -1e12, finite; the run is
    flagged diverged in epoch 0 and the summary and the CLI's warning say so."""
    cfg = Config.paper("pendulum", "sf", epochs=2, num_seeds=2, num_repeats=1, episode_length=5,
                       rbf_per_dim=4)
    huge = train(cfg, 0, env=PointMass(dim=1, scale=1e14, length=5))
    assert np.all(np.isfinite(huge.returns)) and np.all(np.abs(huge.returns[..., 0]) > 1e12)
    np.testing.assert_array_equal(huge.diverged_epoch, [[0], [0]])
    s = huge.summary()
    assert len(s["diverged_runs"]) == 2 and s["divergence_bound"] == 1e12
    from jaxmvd.cli import report_diverged
    out = io.StringIO()
    report_diverged(huge, out)
    assert "|x| > 1e+12" in out.getvalue() and "seed 1" in out.getvalue()
    fine = train(cfg, 0, env=PointMass(dim=1, scale=1.0, length=5))
    np.testing.assert_array_equal(fine.diverged_epoch, [[-1], [-1]])
